#pragma once
/// \file camera.hpp
/// The camera concept. A camera model C provides
///   C::Scalar, C::MeasurementDim, C::Measurement, C::ProjectJacobian, C::calibrated,
///   bool valid_point(X), Measurement project(X, ProjectJacobian* J_m_X = nullptr),
///   Vector3 constrain_to_ray(X, u, v).
/// Code written against it (residual models, matching, tracking) works with CentralRay and Pinhole alike;
/// is_camera_model<C> checks a type at compile time.
#include <type_traits>
#include <utility>

#include "rayslam/camera/central_ray.hpp"
#include "rayslam/camera/pinhole.hpp"

namespace rayslam {
namespace camera {

template <class C, class = void>
struct is_camera_model : std::false_type {};

template <class C>
struct is_camera_model<
    C, std::void_t<typename C::Scalar, typename C::Measurement, typename C::ProjectJacobian,
                   decltype(C::MeasurementDim), decltype(C::calibrated),
                   decltype(std::declval<const C&>().valid_point(std::declval<Eigen::Matrix<typename C::Scalar, 3, 1>>())),
                   decltype(std::declval<const C&>().project(std::declval<Eigen::Matrix<typename C::Scalar, 3, 1>>(),
                                                             std::declval<typename C::ProjectJacobian*>())),
                   decltype(std::declval<const C&>().constrain_to_ray(
                       std::declval<Eigen::Matrix<typename C::Scalar, 3, 1>>(), std::declval<typename C::Scalar>(),
                       std::declval<typename C::Scalar>()))>> : std::true_type {};

template <class C>
constexpr bool is_camera_model_v = is_camera_model<C>::value;

static_assert(is_camera_model_v<CentralRay<float>> && is_camera_model_v<Pinhole<double>>,
              "the built-in cameras satisfy the camera concept");

}  // namespace camera
}  // namespace rayslam
