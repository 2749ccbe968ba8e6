#pragma once
/// \file pinhole.hpp
/// The calibrated pinhole camera: u = fx·x/z + cx, v = fy·y/z + cy, for a point X = (x, y, z) in the camera frame
/// (z forward, pixel centres at integer coordinates, u along the image row).
///
/// ∂π/∂X = [[fx/z, 0, −fx·x/z²], [0, fy/z, −fy·y/z²]]. A point is valid when it is finite and z > depth_eps.
/// constrain_to_ray keeps the predicted depth z and replaces the ray by the calibrated one, X' = z·K⁻¹[u, v, 1]ᵀ.
#include <Eigen/Core>

#include "rayslam/core/error.hpp"
#include "rayslam/core/hd.hpp"
#include "rayslam/core/scalar.hpp"

namespace rayslam {
namespace camera {

template <class S>
struct Pinhole {
  using Scalar = S;
  static constexpr int MeasurementDim = 2;
  static constexpr bool calibrated = true;
  using Vector2 = Eigen::Matrix<S, 2, 1>;
  using Vector3 = Eigen::Matrix<S, 3, 1>;
  using Measurement = Eigen::Matrix<S, 2, 1>;
  using ProjectJacobian = Eigen::Matrix<S, 2, 3>;

  S fx = S(1), fy = S(1), cx = S(0), cy = S(0);
  int width = 0, height = 0;
  S depth_eps = S(1e-6);

  /// Validated construction (host): focal lengths finite and positive, principal point finite, size positive.
  static Pinhole make(S fx_, S fy_, S cx_, S cy_, int width_, int height_) {
    RAYSLAM_CHECK(sm::isfinite(fx_) && sm::isfinite(fy_) && fx_ > S(0) && fy_ > S(0),
                  "Pinhole: focal lengths must be finite and positive, got fx=" << fx_ << " fy=" << fy_);
    RAYSLAM_CHECK(sm::isfinite(cx_) && sm::isfinite(cy_),
                  "Pinhole: principal point must be finite, got cx=" << cx_ << " cy=" << cy_);
    RAYSLAM_CHECK(width_ > 0 && height_ > 0, "Pinhole: image size must be positive, got " << width_ << "x" << height_);
    Pinhole c;
    c.fx = fx_;
    c.fy = fy_;
    c.cx = cx_;
    c.cy = cy_;
    c.width = width_;
    c.height = height_;
    return c;
  }

  RAYSLAM_HD Eigen::Matrix<S, 3, 3> K() const {
    Eigen::Matrix<S, 3, 3> k;
    k << fx, S(0), cx, S(0), fy, cy, S(0), S(0), S(1);
    return k;
  }

  RAYSLAM_HD bool valid_point(const Vector3& X) const { return sm::all_finite(X) && X.z() > depth_eps; }

  /// π(X). Call only on valid points (z ≤ 0 gives a meaningless but finite-or-Inf result, never a crash).
  RAYSLAM_HD Measurement project(const Vector3& X, ProjectJacobian* J_m_X = nullptr) const {
    const S iz = S(1) / X.z();
    const S x = X.x() * iz, y = X.y() * iz;
    if (J_m_X) {
      *J_m_X << fx * iz, S(0), -fx * x * iz, S(0), fy * iz, -fy * y * iz;
    }
    return Measurement(fx * x + cx, fy * y + cy);
  }

  /// The calibrated ray through pixel (u, v), K⁻¹[u, v, 1]ᵀ (z component 1, not unit length).
  RAYSLAM_HD Vector3 ray(const S& u, const S& v) const { return Vector3((u - cx) / fx, (v - cy) / fy, S(1)); }

  /// The point at depth z through pixel (u, v).
  RAYSLAM_HD Vector3 unproject(const Measurement& uv, const S& z) const { return z * ray(uv.x(), uv.y()); }

  /// Keep the predicted depth X.z, put the point on pixel (u, v)'s calibrated ray.
  RAYSLAM_HD Vector3 constrain_to_ray(const Vector3& X, const S& u, const S& v) const { return X.z() * ray(u, v); }

  /// Inside [border, W−1−border] × [border, H−1−border]. A negative border accepts projections up to |border| px
  /// outside the image (MASt3R-SLAM uses −10).
  RAYSLAM_HD bool in_image(const Measurement& uv, const S& border = S(0)) const {
    return uv.x() >= border && uv.y() >= border && uv.x() <= S(width - 1) - border &&
           uv.y() <= S(height - 1) - border;
  }
};

using Pinholef = Pinhole<float>;
using Pinholed = Pinhole<double>;

}  // namespace camera
}  // namespace rayslam
