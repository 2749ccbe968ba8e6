#pragma once
/// \file resident_front_end.hpp
/// Whether a policy brings a resident front end for slam::System: a device policy whose namespace declares
/// `make_resident_front_end(const Policy&)` (exec::Cuda: rayslam/cuda/frontend.cuh) keeps a frame's predictions,
/// the current keyframe's map and the matches on the device across match → track → fuse. Other policies (the CPU
/// ones, cuda_host::Policy) get NoResidentFrontEnd and System's host path.
#include <type_traits>
#include <utility>

namespace rayslam {
namespace slam {

struct NoResidentFrontEnd {};

namespace detail {
template <class Policy, class = void>
struct resident_front_end {
  using type = NoResidentFrontEnd;
  static constexpr bool value = false;
};
template <class Policy>
struct resident_front_end<Policy, std::void_t<decltype(make_resident_front_end(std::declval<const Policy&>()))>> {
  using type = decltype(make_resident_front_end(std::declval<const Policy&>()));
  static constexpr bool value = true;
};

template <class Policy>
typename resident_front_end<Policy>::type make_front_end(const Policy& policy) {
  if constexpr (resident_front_end<Policy>::value) return make_resident_front_end(policy);
  else return NoResidentFrontEnd{};
}
}  // namespace detail

}  // namespace slam
}  // namespace rayslam
