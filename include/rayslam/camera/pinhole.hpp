#pragma once
/// \file pinhole.hpp
/// The calibrated pinhole camera: u = fx·x/z + cx, v = fy·y/z + cy, for a point X = (x, y, z) in the camera frame
/// (z forward, pixel centres at integer coordinates, u along the image row).
///
/// ∂π/∂X = [[fx/z, 0, −fx·x/z²], [0, fy/z, −fy·y/z²]]. A point is valid when it is finite and z > depth_eps.
/// constrain_to_ray keeps the predicted depth z and replaces the ray by the calibrated one, X' = z·K⁻¹[u, v, 1]ᵀ.
#include <Eigen/Core>

#include "rayslam/camera/image_bounds.hpp"
#include "rayslam/core/error.hpp"
#include "rayslam/core/hd.hpp"
#include "rayslam/core/scalar.hpp"
#include "rayslam/core/status.hpp"

namespace rayslam {
namespace camera {

template <class S>
struct Pinhole {
  using Scalar = S;
  static constexpr int MeasurementDim = 2;
  static constexpr int ParamDim = 4;
  static constexpr bool calibrated = true;
  using Vector2 = Eigen::Matrix<S, 2, 1>;
  using Vector3 = Eigen::Matrix<S, 3, 1>;
  using Measurement = Eigen::Matrix<S, 2, 1>;
  using ProjectJacobian = Eigen::Matrix<S, 2, 3>;
  using ParamJacobian = Eigen::Matrix<S, 2, ParamDim>;
  using Params = Eigen::Matrix<S, ParamDim, 1>;

  S fx = S(1), fy = S(1), cx = S(0), cy = S(0);
  int width = 0, height = 0;
  S depth_eps = S(1e-6);

  /// Validated construction (host): focal lengths finite and positive, principal point finite, size positive.
  static Pinhole make(S fx_, S fy_, S cx_, S cy_, int width_, int height_) {
    detail::check_intrinsics<Pinhole>("Pinhole", Params(fx_, fy_, cx_, cy_), width_, height_);
    Pinhole c;
    c.fx = fx_;
    c.fy = fy_;
    c.cx = cx_;
    c.cy = cy_;
    c.width = width_;
    c.height = height_;
    return c;
  }

  static Pinhole make(const Params& p, int width_, int height_) { return make(p[0], p[1], p[2], p[3], width_, height_); }

  static const char* param_name(int k) {
    static const char* names[ParamDim] = {"fx", "fy", "cx", "cy"};
    return k >= 0 && k < ParamDim ? names[k] : "?";
  }
  Params params() const { return Params(fx, fy, cx, cy); }
  void set_params(const Params& p) { fx = p[0], fy = p[1], cx = p[2], cy = p[3]; }

  RAYSLAM_HD Eigen::Matrix<S, 3, 3> K() const {
    Eigen::Matrix<S, 3, 3> k;
    k << fx, S(0), cx, S(0), fy, cy, S(0), S(0), S(1);
    return k;
  }

  RAYSLAM_HD bool valid_point(const Vector3& X) const { return sm::all_finite(X) && X.z() > depth_eps; }

  /// π(X), with ∂π/∂X and ∂π/∂(fx, fy, cx, cy). Call only on valid points (z ≤ 0 gives a meaningless but
  /// finite-or-Inf result, never a crash).
  RAYSLAM_HD Measurement project(const Vector3& X, ProjectJacobian* J_m_X = nullptr,
                                 ParamJacobian* J_m_params = nullptr) const {
    const S iz = S(1) / X.z();
    const S x = X.x() * iz, y = X.y() * iz;
    if (J_m_X) {
      *J_m_X << fx * iz, S(0), -fx * x * iz, S(0), fy * iz, -fy * y * iz;
    }
    if (J_m_params) *J_m_params << x, S(0), S(1), S(0), S(0), y, S(0), S(1);
    return Measurement(fx * x + cx, fy * y + cy);
  }

  /// The calibrated ray through pixel (u, v), K⁻¹[u, v, 1]ᵀ (z component 1, not unit length).
  RAYSLAM_HD Vector3 ray(const S& u, const S& v) const { return Vector3((u - cx) / fx, (v - cy) / fy, S(1)); }

  /// The unit bearing of pixel uv (status: ok, or invalid_input for a non-finite uv).
  RAYSLAM_HD Vector3 unproject(const Measurement& uv, Status* status = nullptr) const {
    const Vector3 b = ray(uv.x(), uv.y());
    if (status) *status = sm::all_finite(b) ? Status::ok : Status::invalid_input;
    return b.normalized();
  }

  /// The point at depth z through pixel (u, v).
  RAYSLAM_HD Vector3 unproject(const Measurement& uv, const S& z) const { return z * ray(uv.x(), uv.y()); }

  /// Keep the predicted depth X.z, put the point on pixel (u, v)'s calibrated ray.
  RAYSLAM_HD Vector3 constrain_to_ray(const Vector3& X, const S& u, const S& v) const { return X.z() * ray(u, v); }

  /// Inside [border, W−1−border] × [border, H−1−border] (image_bounds.hpp).
  RAYSLAM_HD bool in_image(const Measurement& uv, const S& border = S(0)) const {
    return in_image_bounds(uv, width, height, border);
  }
};

using Pinholef = Pinhole<float>;
using Pinholed = Pinhole<double>;

}  // namespace camera
}  // namespace rayslam
