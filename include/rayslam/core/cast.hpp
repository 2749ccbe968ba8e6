#pragma once
/// \file cast.hpp
/// Detection of a scalar cast: has_cast<X, T> is true when x.template cast<T>() exists (the Lie groups and the
/// robust losses provide it). Code that can run in a cheaper scalar (the CUDA backend's float sums) uses it where a
/// user type offers it and stays in the type's own scalar otherwise.
#include <type_traits>
#include <utility>

namespace rayslam {

template <class X, class T, class = void>
struct has_cast : std::false_type {};

template <class X, class T>
struct has_cast<X, T, std::void_t<decltype(std::declval<const X&>().template cast<T>())>>
    : std::true_type {};

}  // namespace rayslam
