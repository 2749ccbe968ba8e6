#pragma once
/// \file radial_tangential.hpp
/// The radial–tangential (Brown–Conrady) camera of EuRoC, TUM RGB-D and OpenCV's projectPoints, for a point
/// X = (x, y, z) in the camera frame (z forward, pixel centres at integer coordinates):
///   a = x/z, b = y/z, r² = a² + b², R = 1 + k1·r² + k2·r⁴ + k3·r⁶,
///   a' = a·R + 2·p1·a·b + p2·(r² + 2a²),   b' = b·R + p1·(r² + 2b²) + 2·p2·a·b,
///   u = fx·a' + cx,  v = fy·b' + cy.
/// Parameters in OpenCV's order: (fx, fy, cx, cy, k1, k2, p1, p2, k3).
///
/// Validity: the model is invertible while its radial map ρ(r) = r·R(r) increases, ρ'(r) = 1 + 3k1·r² + 5k2·r⁴ +
/// 7k3·r⁶ > 0; make() finds the first r² where that fails (max_r2, +∞ when it never does) and a point is valid when
/// z > depth_eps and a² + b² ≤ max_r2. unproject inverts the distortion by Newton's method on (a, b) with a
/// backtracking step (its 2×2 Jacobian is exact) and says by its status whether it converged.
/// constrain_to_ray keeps the predicted depth z, as Pinhole does.
#include <limits>

#include <Eigen/Core>

#include "rayslam/camera/validity_limit.hpp"
#include "rayslam/camera/image_bounds.hpp"
#include "rayslam/core/error.hpp"
#include "rayslam/core/hd.hpp"
#include "rayslam/core/scalar.hpp"
#include "rayslam/core/status.hpp"

namespace rayslam {
namespace camera {

template <class S>
struct RadialTangential {
  using Scalar = S;
  static constexpr int MeasurementDim = 2;
  static constexpr int ParamDim = 9;
  static constexpr bool calibrated = true;
  using Vector2 = Eigen::Matrix<S, 2, 1>;
  using Vector3 = Eigen::Matrix<S, 3, 1>;
  using Matrix2 = Eigen::Matrix<S, 2, 2>;
  using Measurement = Vector2;
  using ProjectJacobian = Eigen::Matrix<S, 2, 3>;
  using ParamJacobian = Eigen::Matrix<S, 2, ParamDim>;
  using Params = Eigen::Matrix<S, ParamDim, 1>;

  S fx = S(1), fy = S(1), cx = S(0), cy = S(0);
  S k1 = S(0), k2 = S(0), p1 = S(0), p2 = S(0), k3 = S(0);
  int width = 0, height = 0;
  S depth_eps = S(1e-6);
  S max_r2 = S(std::numeric_limits<double>::infinity());  ///< set by make(): the validity limit on a² + b²
  int max_iterations = 30;                                ///< unproject's Newton iterations

  /// Validated construction (host): focal lengths finite and positive, everything else finite, size positive.
  static RadialTangential make(const Params& p, int width_, int height_) {
    detail::check_intrinsics<RadialTangential>("RadialTangential", p, width_, height_);
    RadialTangential c;
    c.set_params(p);
    c.width = width_;
    c.height = height_;
    return c;
  }
  static RadialTangential make(S fx_, S fy_, S cx_, S cy_, S k1_, S k2_, S p1_, S p2_, S k3_, int width_, int height_) {
    Params p;
    p << fx_, fy_, cx_, cy_, k1_, k2_, p1_, p2_, k3_;
    return make(p, width_, height_);
  }

  static const char* param_name(int k) {
    static const char* names[ParamDim] = {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"};
    return k >= 0 && k < ParamDim ? names[k] : "?";
  }

  Params params() const {
    Params p;
    p << fx, fy, cx, cy, k1, k2, p1, p2, k3;
    return p;
  }

  /// Sets the parameters and recomputes the validity limit (host).
  void set_params(const Params& p) {
    fx = p[0], fy = p[1], cx = p[2], cy = p[3], k1 = p[4], k2 = p[5], p1 = p[6], p2 = p[7], k3 = p[8];
    const double a = double(k1), b = double(k2), c = double(k3);
    // ρ'(r) as a polynomial in s = r², up to s = 1e4 (89.4° from the axis).
    const double g[4] = {1, 3 * a, 5 * b, 7 * c};
    max_r2 = S(detail::first_nonpositive(g, 3, 1e4));
  }

  RAYSLAM_HD bool valid_point(const Vector3& X) const {
    if (!sm::all_finite(X) || !(X.z() > depth_eps)) return false;
    const S a = X.x() / X.z(), b = X.y() / X.z();
    return a * a + b * b <= max_r2;
  }

  /// The distortion of normalised coordinates (a, b) → (a', b'), with J = ∂(a', b')/∂(a, b).
  RAYSLAM_HD Vector2 distort(const Vector2& ab, Matrix2* J = nullptr) const {
    const S a = ab.x(), b = ab.y();
    const S r2 = a * a + b * b;
    const S R = S(1) + r2 * (k1 + r2 * (k2 + r2 * k3));
    if (J) {
      const S dR = k1 + r2 * (S(2) * k2 + r2 * S(3) * k3);  // ∂R/∂(r²)
      (*J)(0, 0) = R + S(2) * a * a * dR + S(2) * p1 * b + S(6) * p2 * a;
      (*J)(0, 1) = S(2) * a * b * dR + S(2) * p1 * a + S(2) * p2 * b;
      (*J)(1, 0) = S(2) * a * b * dR + S(2) * p1 * a + S(2) * p2 * b;
      (*J)(1, 1) = R + S(2) * b * b * dR + S(6) * p1 * b + S(2) * p2 * a;
    }
    return Vector2(a * R + S(2) * p1 * a * b + p2 * (r2 + S(2) * a * a),
                   b * R + p1 * (r2 + S(2) * b * b) + S(2) * p2 * a * b);
  }

  /// π(X), with ∂π/∂X and ∂π/∂(fx, fy, cx, cy, k1, k2, p1, p2, k3). Call on valid points.
  RAYSLAM_HD Measurement project(const Vector3& X, ProjectJacobian* J_m_X = nullptr,
                                 ParamJacobian* J_m_params = nullptr) const {
    const S iz = S(1) / X.z();
    const Vector2 ab(X.x() * iz, X.y() * iz);
    Matrix2 Jd;
    const Vector2 d = distort(ab, J_m_X ? &Jd : nullptr);
    if (J_m_X) {
      Eigen::Matrix<S, 2, 3> Jn;  // ∂(a, b)/∂X
      Jn << iz, S(0), -ab.x() * iz, S(0), iz, -ab.y() * iz;
      const Eigen::Matrix<S, 2, 3> JdJn = Jd * Jn;
      J_m_X->row(0) = fx * JdJn.row(0);
      J_m_X->row(1) = fy * JdJn.row(1);
    }
    if (J_m_params) {
      const S a = ab.x(), b = ab.y(), r2 = a * a + b * b, r4 = r2 * r2;
      *J_m_params << d.x(), S(0), S(1), S(0), fx * a * r2, fx * a * r4, fx * S(2) * a * b, fx * (r2 + S(2) * a * a),
          fx * a * r4 * r2,  //
          S(0), d.y(), S(0), S(1), fy * b * r2, fy * b * r4, fy * (r2 + S(2) * b * b), fy * S(2) * a * b,
          fy * b * r4 * r2;
    }
    return Measurement(fx * d.x() + cx, fy * d.y() + cy);
  }

  /// The normalised coordinates (a, b) of pixel uv: Newton on distort(a, b) = ((u − cx)/fx, (v − cy)/fy).
  /// *status: ok; max_iterations when it did not converge (uv outside the image of the valid region);
  /// invalid_input for a non-finite uv or a solution beyond the validity limit.
  RAYSLAM_HD Vector2 undistort(const Measurement& uv, Status* status = nullptr) const {
    const Vector2 target((uv.x() - cx) / fx, (uv.y() - cy) / fy);
    if (!sm::all_finite(target)) {
      if (status) *status = Status::invalid_input;
      return Vector2(sm::quiet_nan<S>(), sm::quiet_nan<S>());
    }
    const S eps = sm::epsilon<S>();
    Vector2 ab = target;
    Matrix2 J;
    Vector2 f = distort(ab, &J) - target;
    bool converged = false;
    for (int it = 0; it < max_iterations && !converged; ++it) {
      const S det = J(0, 0) * J(1, 1) - J(0, 1) * J(1, 0);
      if (!(sm::abs(det) > S(0))) break;
      Vector2 step((J(1, 1) * f.x() - J(0, 1) * f.y()) / det, (J(0, 0) * f.y() - J(1, 0) * f.x()) / det);
      // Backtracking: halve the step until the residual falls (at most 20 halvings).
      Vector2 next = ab - step;
      Matrix2 Jn;
      Vector2 fn = distort(next, &Jn) - target;
      for (int h = 0; h < 20 && !(fn.squaredNorm() < f.squaredNorm()) && step.squaredNorm() > S(0); ++h) {
        step *= S(0.5);
        next = ab - step;
        fn = distort(next, &Jn) - target;
      }
      const S tol = S(8) * eps * (S(1) + ab.norm());
      converged = step.norm() <= tol || fn.norm() <= tol;
      if (!(fn.squaredNorm() <= f.squaredNorm())) break;  // no progress: not converged
      ab = next, f = fn, J = Jn;
    }
    if (status) {
      const bool inside = sm::all_finite(ab) && ab.squaredNorm() <= max_r2;
      *status = !converged ? Status::max_iterations : inside ? Status::ok : Status::invalid_input;
    }
    return ab;
  }

  /// The unit bearing of pixel uv (its status as undistort's).
  RAYSLAM_HD Vector3 unproject(const Measurement& uv, Status* status = nullptr) const {
    const Vector2 ab = undistort(uv, status);
    return Vector3(ab.x(), ab.y(), S(1)).normalized();
  }

  /// Keep the predicted depth X.z, put the point on pixel (u, v)'s ray.
  RAYSLAM_HD Vector3 constrain_to_ray(const Vector3& X, const S& u, const S& v) const {
    const Vector2 ab = undistort(Measurement(u, v));
    return X.z() * Vector3(ab.x(), ab.y(), S(1));
  }

  /// Inside [border, W−1−border] × [border, H−1−border] (image_bounds.hpp).
  RAYSLAM_HD bool in_image(const Measurement& uv, const S& border = S(0)) const {
    return in_image_bounds(uv, width, height, border);
  }
};

using RadialTangentialf = RadialTangential<float>;
using RadialTangentiald = RadialTangential<double>;

}  // namespace camera
}  // namespace rayslam
