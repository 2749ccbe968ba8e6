#pragma once
/// \file double_sphere.hpp
/// The double-sphere camera (Usenko, Demmel, Cremers 2018, eqs. 40–47) for wide fisheyes, Kalibr's `ds`:
///   d1 = ‖X‖,  w = ξ·d1 + z,  d2 = √(x² + y² + w²),  D = α·d2 + (1 − α)·w,
///   u = fx·x/D + cx,  v = fy·y/D + cy.
/// Parameters: (fx, fy, cx, cy, ξ, α), ξ ∈ (−1, 1), α ∈ [0, 1). α = 0 is the unified camera model with focal
/// lengths in its convention (Mei, Geyer), ξ = 0 and α = 0 the pinhole.
///
/// Validity (eq. 43): z > −w2·d1 with w1 = α/(1 − α) if α ≤ ½ else (1 − α)/α and w2 = (w1 + ξ)/√(2w1ξ + ξ² + 1).
/// The inverse is closed-form (eqs. 45–47): with m = ((u − cx)/fx, (v − cy)/fy), r² = ‖m‖²,
///   mz = (1 − α²r²)/(α·√(1 − (2α − 1)r²) + 1 − α),  defined for α ≤ ½ or r² ≤ 1/(2α − 1),
///   bearing ∝ (mz·ξ + √(mz² + (1 − ξ²)r²))/(mz² + r²)·(mx, my, mz) − (0, 0, ξ).
/// constrain_to_ray keeps the predicted range ‖X‖.
#include <Eigen/Core>

#include "rayslam/camera/image_bounds.hpp"
#include "rayslam/core/error.hpp"
#include "rayslam/core/hd.hpp"
#include "rayslam/core/scalar.hpp"
#include "rayslam/core/status.hpp"

namespace rayslam {
namespace camera {

template <class S>
struct DoubleSphere {
  using Scalar = S;
  static constexpr int MeasurementDim = 2;
  static constexpr int ParamDim = 6;
  static constexpr bool calibrated = true;
  using Vector2 = Eigen::Matrix<S, 2, 1>;
  using Vector3 = Eigen::Matrix<S, 3, 1>;
  using Measurement = Vector2;
  using ProjectJacobian = Eigen::Matrix<S, 2, 3>;
  using ParamJacobian = Eigen::Matrix<S, 2, ParamDim>;
  using Params = Eigen::Matrix<S, ParamDim, 1>;

  S fx = S(1), fy = S(1), cx = S(0), cy = S(0), xi = S(0), alpha = S(0);
  int width = 0, height = 0;
  S min_range = S(1e-6);

  static DoubleSphere make(const Params& p, int width_, int height_) {
    detail::check_intrinsics<DoubleSphere>("DoubleSphere", p, width_, height_);
    RAYSLAM_CHECK(p[4] > S(-1) && p[4] < S(1), "DoubleSphere: xi must lie in (-1, 1), got " << p[4]);
    RAYSLAM_CHECK(p[5] >= S(0) && p[5] < S(1), "DoubleSphere: alpha must lie in [0, 1), got " << p[5]);
    DoubleSphere c;
    c.set_params(p);
    c.width = width_;
    c.height = height_;
    return c;
  }
  static DoubleSphere make(S fx_, S fy_, S cx_, S cy_, S xi_, S alpha_, int width_, int height_) {
    Params p;
    p << fx_, fy_, cx_, cy_, xi_, alpha_;
    return make(p, width_, height_);
  }

  static const char* param_name(int k) {
    static const char* names[ParamDim] = {"fx", "fy", "cx", "cy", "xi", "alpha"};
    return k >= 0 && k < ParamDim ? names[k] : "?";
  }

  Params params() const {
    Params p;
    p << fx, fy, cx, cy, xi, alpha;
    return p;
  }
  void set_params(const Params& p) { fx = p[0], fy = p[1], cx = p[2], cy = p[3], xi = p[4], alpha = p[5]; }

  /// w2 of eq. 43: a point is valid when z > −w2·‖X‖.
  RAYSLAM_HD S w2() const {
    const S w1 = alpha <= S(0.5) ? alpha / (S(1) - alpha) : (S(1) - alpha) / alpha;
    return (w1 + xi) / sm::sqrt(S(2) * w1 * xi + xi * xi + S(1));
  }

  RAYSLAM_HD bool valid_point(const Vector3& X) const {
    if (!sm::all_finite(X)) return false;
    const S d1 = X.norm();
    return d1 > min_range && X.z() > -w2() * d1;
  }

  /// π(X), with ∂π/∂X and ∂π/∂(fx, fy, cx, cy, ξ, α). Call on valid points.
  RAYSLAM_HD Measurement project(const Vector3& X, ProjectJacobian* J_m_X = nullptr,
                                 ParamJacobian* J_m_params = nullptr) const {
    const S x = X.x(), y = X.y(), z = X.z();
    const S d1 = X.norm();
    const S w = xi * d1 + z;
    const S d2 = sm::sqrt(x * x + y * y + w * w);
    const S D = alpha * d2 + (S(1) - alpha) * w;
    const S iD = S(1) / D;
    const Vector2 m(x * iD, y * iD);
    if (J_m_X) {
      const Vector3 dw = xi / d1 * X + Vector3(S(0), S(0), S(1));        // ∂w/∂X
      const Vector3 dd2 = (Vector3(x, y, S(0)) + w * dw) / d2;          // ∂d2/∂X
      const Vector3 dD = alpha * dd2 + (S(1) - alpha) * dw;              // ∂D/∂X
      J_m_X->row(0) = fx * (Eigen::Matrix<S, 1, 3>(iD, S(0), S(0)) - m.x() * iD * dD.transpose());
      J_m_X->row(1) = fy * (Eigen::Matrix<S, 1, 3>(S(0), iD, S(0)) - m.y() * iD * dD.transpose());
    }
    if (J_m_params) {
      const S dD_xi = alpha * w * d1 / d2 + (S(1) - alpha) * d1;
      const S dD_alpha = d2 - w;
      *J_m_params << m.x(), S(0), S(1), S(0), -fx * m.x() * iD * dD_xi, -fx * m.x() * iD * dD_alpha,  //
          S(0), m.y(), S(0), S(1), -fy * m.y() * iD * dD_xi, -fy * m.y() * iD * dD_alpha;
    }
    return Measurement(fx * m.x() + cx, fy * m.y() + cy);
  }

  /// The unit bearing of pixel uv (closed form). *status: ok, or invalid_input for a non-finite uv or one outside
  /// the image of the valid region (r² > 1/(2α − 1) for α > ½, or a bearing beyond the validity limit).
  RAYSLAM_HD Vector3 unproject(const Measurement& uv, Status* status = nullptr) const {
    const S mx = (uv.x() - cx) / fx, my = (uv.y() - cy) / fy;
    const S r2 = mx * mx + my * my;
    const S nan = sm::quiet_nan<S>();
    const S disc = S(1) - (S(2) * alpha - S(1)) * r2;
    if (!sm::isfinite(r2) || disc < S(0)) {
      if (status) *status = Status::invalid_input;
      return Vector3(nan, nan, nan);
    }
    const S mz = (S(1) - alpha * alpha * r2) / (alpha * sm::sqrt(disc) + S(1) - alpha);
    const S q = mz * mz + (S(1) - xi * xi) * r2;
    const S k = (mz * xi + sm::sqrt(q > S(0) ? q : S(0))) / (mz * mz + r2);
    const Vector3 b = Vector3(k * mx, k * my, k * mz - xi).normalized();
    // The formula reaches bearings beyond the validity limit too (their projections are not these pixels).
    if (status) *status = sm::all_finite(b) && q >= S(0) && b.z() > -w2() ? Status::ok : Status::invalid_input;
    return b;
  }

  RAYSLAM_HD Vector3 constrain_to_ray(const Vector3& X, const S& u, const S& v) const {
    return X.norm() * unproject(Measurement(u, v));
  }

  /// Inside [border, W−1−border] × [border, H−1−border] (image_bounds.hpp).
  RAYSLAM_HD bool in_image(const Measurement& uv, const S& border = S(0)) const {
    return in_image_bounds(uv, width, height, border);
  }
};

using DoubleSpheref = DoubleSphere<float>;
using DoubleSphered = DoubleSphere<double>;

}  // namespace camera
}  // namespace rayslam
