#pragma once
/// \file camera.hpp
/// The camera concept. A camera model C provides
///   C::Scalar, C::MeasurementDim, C::Measurement, C::ProjectJacobian, C::calibrated,
///   bool valid_point(X), Measurement project(X, ProjectJacobian* J_m_X = nullptr),
///   Vector3 constrain_to_ray(X, u, v).
/// Code written against it (residual models, matching, tracking) works with CentralRay and Pinhole alike;
/// is_camera_model<C> checks a type at compile time.
///
/// A calibrated image camera (for landmarks: triangulation, PnP, bundle adjustment) adds
///   C::ParamDim, C::Params, C::ParamJacobian, Params params(), void set_params(p),
///   Measurement project(X, J_m_X, J_m_params)   (∂π/∂X and ∂π/∂intrinsics, each optional),
///   Vector3 unproject(uv, Status* status)       (the unit bearing; the status says whether an iterative inverse
///                                                converged and the pixel lies in the model's valid image),
///   bool in_image(uv, border);
/// is_image_camera<C> checks it. Pinhole, RadialTangential, KannalaBrandt and DoubleSphere are image cameras.
#include <type_traits>
#include <utility>

#include "rayslam/camera/central_ray.hpp"
#include "rayslam/camera/double_sphere.hpp"
#include "rayslam/camera/kannala_brandt.hpp"
#include "rayslam/camera/pinhole.hpp"
#include "rayslam/camera/radial_tangential.hpp"
#include "rayslam/core/status.hpp"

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

template <class C, class = void>
struct is_image_camera : std::false_type {};

template <class C>
struct is_image_camera<
    C, std::void_t<typename C::Params, typename C::ParamJacobian, decltype(C::ParamDim),
                   decltype(std::declval<const C&>().params()),
                   decltype(std::declval<C&>().set_params(std::declval<const typename C::Params&>())),
                   decltype(std::declval<const C&>().project(std::declval<Eigen::Matrix<typename C::Scalar, 3, 1>>(),
                                                             std::declval<typename C::ProjectJacobian*>(),
                                                             std::declval<typename C::ParamJacobian*>())),
                   decltype(std::declval<const C&>().unproject(std::declval<typename C::Measurement>(),
                                                               std::declval<Status*>())),
                   decltype(std::declval<const C&>().in_image(std::declval<typename C::Measurement>(),
                                                              std::declval<typename C::Scalar>()))>>
    : std::bool_constant<is_camera_model<C>::value && C::MeasurementDim == 2 && C::calibrated> {};

template <class C>
constexpr bool is_image_camera_v = is_image_camera<C>::value;

static_assert(is_camera_model_v<CentralRay<float>> && is_camera_model_v<Pinhole<double>>,
              "the built-in cameras satisfy the camera concept");
static_assert(is_image_camera_v<Pinhole<float>> && is_image_camera_v<RadialTangential<double>> &&
                  is_image_camera_v<KannalaBrandt<float>> && is_image_camera_v<DoubleSphere<double>> &&
                  !is_image_camera_v<CentralRay<double>>,
              "the calibrated cameras satisfy the image camera concept");

}  // namespace camera
}  // namespace rayslam
