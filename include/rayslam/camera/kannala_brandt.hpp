#pragma once
/// \file kannala_brandt.hpp
/// The equidistant (Kannala–Brandt) fisheye camera of TUM-VI, Kalibr's `equidistant` and OpenCV's fisheye module,
/// for a point X = (x, y, z) in the camera frame, r = √(x² + y²):
///   θ = atan2(r, z)   (the angle from the optical axis: beyond 90° for z < 0),
///   θd = θ·(1 + k1·θ² + k2·θ⁴ + k3·θ⁶ + k4·θ⁸),
///   u = fx·θd·x/r + cx,  v = fy·θd·y/r + cy   (on the axis, r = 0: the principal point).
/// Parameters: (fx, fy, cx, cy, k1, k2, k3, k4).
///
/// Validity: invertible while θd(θ) increases, θd'(θ) = 1 + 3k1·θ² + 5k2·θ⁴ + 7k3·θ⁶ + 9k4·θ⁸ > 0; make() finds the
/// first θ in (0, π] where that fails (max_theta, π when it never does) and a point is valid when ‖X‖ > min_range and
/// θ ≤ max_theta. unproject solves θd(θ) = ‖((u − cx)/fx, (v − cy)/fy)‖ by safeguarded Newton on [0, max_theta].
/// constrain_to_ray keeps the predicted range ‖X‖ (depth has no meaning beyond 90°).
///
/// ∂π/∂X: with m = (θd/r)·(x, y), n² = r² + z², ∂θ/∂(x, y) = z·(x, y)/(r·n²), ∂θ/∂z = −r/n²,
///   ∂m_x/∂x = θd'·z·x²/(r²n²) + θd·y²/r³,  ∂m_x/∂y = (θd'·z/(r²n²) − θd/r³)·x·y,  ∂m_x/∂z = −θd'·x/n²
/// (and m_y alike); near the axis (θ² below the scalar's epsilon) the pinhole limit is exact to rounding.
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
struct KannalaBrandt {
  using Scalar = S;
  static constexpr int MeasurementDim = 2;
  static constexpr int ParamDim = 8;
  static constexpr bool calibrated = true;
  using Vector2 = Eigen::Matrix<S, 2, 1>;
  using Vector3 = Eigen::Matrix<S, 3, 1>;
  using Measurement = Vector2;
  using ProjectJacobian = Eigen::Matrix<S, 2, 3>;
  using ParamJacobian = Eigen::Matrix<S, 2, ParamDim>;
  using Params = Eigen::Matrix<S, ParamDim, 1>;

  S fx = S(1), fy = S(1), cx = S(0), cy = S(0);
  S k1 = S(0), k2 = S(0), k3 = S(0), k4 = S(0);
  int width = 0, height = 0;
  S min_range = S(1e-6);
  S max_theta = sm::pi<S>();  ///< set by make(): the validity limit on θ
  int max_iterations = 30;    ///< unproject's Newton iterations

  static KannalaBrandt make(const Params& p, int width_, int height_) {
    detail::check_intrinsics<KannalaBrandt>("KannalaBrandt", p, width_, height_);
    KannalaBrandt c;
    c.set_params(p);
    RAYSLAM_CHECK(c.max_theta > S(0.1), "KannalaBrandt: the distortion (k1..k4 = " << p[4] << ", " << p[5] << ", "
                                                                                   << p[6] << ", " << p[7]
                                                                                   << ") is invertible only within "
                                                                                   << c.max_theta << " rad of the axis");
    c.width = width_;
    c.height = height_;
    return c;
  }
  static KannalaBrandt make(S fx_, S fy_, S cx_, S cy_, S k1_, S k2_, S k3_, S k4_, int width_, int height_) {
    Params p;
    p << fx_, fy_, cx_, cy_, k1_, k2_, k3_, k4_;
    return make(p, width_, height_);
  }

  static const char* param_name(int k) {
    static const char* names[ParamDim] = {"fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"};
    return k >= 0 && k < ParamDim ? names[k] : "?";
  }

  Params params() const {
    Params p;
    p << fx, fy, cx, cy, k1, k2, k3, k4;
    return p;
  }

  void set_params(const Params& p) {
    fx = p[0], fy = p[1], cx = p[2], cy = p[3], k1 = p[4], k2 = p[5], k3 = p[6], k4 = p[7];
    const double a = double(k1), b = double(k2), c = double(k3), d = double(k4);
    const double pi = 3.141592653589793238462643383279502884;
    // θd′(θ) as a polynomial in s = θ², up to θ = π.
    const double g[5] = {1, 3 * a, 5 * b, 7 * c, 9 * d};
    const double lim = std::sqrt(detail::first_nonpositive(g, 4, pi * pi));
    max_theta = S(lim < pi ? lim : pi);
  }

  /// θd(θ) and its derivative.
  RAYSLAM_HD S theta_d(const S& th, S* dth = nullptr) const {
    const S s = th * th;
    if (dth) *dth = S(1) + s * (S(3) * k1 + s * (S(5) * k2 + s * (S(7) * k3 + s * S(9) * k4)));
    return th * (S(1) + s * (k1 + s * (k2 + s * (k3 + s * k4))));
  }

  RAYSLAM_HD bool valid_point(const Vector3& X) const {
    if (!sm::all_finite(X) || !(X.squaredNorm() > min_range * min_range)) return false;
    const S r = sm::sqrt(X.x() * X.x() + X.y() * X.y());
    return sm::atan2(r, X.z()) <= max_theta;
  }

  /// π(X), with ∂π/∂X and ∂π/∂(fx, fy, cx, cy, k1, k2, k3, k4). Call on valid points.
  RAYSLAM_HD Measurement project(const Vector3& X, ProjectJacobian* J_m_X = nullptr,
                                 ParamJacobian* J_m_params = nullptr) const {
    const S x = X.x(), y = X.y(), z = X.z();
    const S r2 = x * x + y * y, r = sm::sqrt(r2), n2 = r2 + z * z;
    const S th = sm::atan2(r, z);
    S dth;
    const S td = theta_d(th, &dth);
    const bool axis = th * th < sm::epsilon<S>();  // θd/r → 1/z, exactly to rounding
    const S g = axis ? S(1) / z : td / r;          // m = g·(x, y)
    const Vector2 m(g * x, g * y);
    if (J_m_X) {
      Eigen::Matrix<S, 2, 3> J;
      if (axis) {
        J << g, S(0), -m.x() / z, S(0), g, -m.y() / z;
      } else {
        const S a = dth * z / (r2 * n2), b = td / (r2 * r);
        J << a * x * x + b * y * y, (a - b) * x * y, -dth * x / n2,  //
            (a - b) * x * y, a * y * y + b * x * x, -dth * y / n2;
      }
      J_m_X->row(0) = fx * J.row(0);
      J_m_X->row(1) = fy * J.row(1);
    }
    if (J_m_params) {
      // ∂θd/∂k_i = θ^(2i+1); m = (θd/r)·(x, y), so ∂m/∂k_i = θ^(2i+1)·(x, y)/r (on the axis: θ^(2i)·θ/r → 0).
      const S ux = axis ? S(0) : x / r, uy = axis ? S(0) : y / r;
      const S t3 = th * th * th, t5 = t3 * th * th, t7 = t5 * th * th, t9 = t7 * th * th;
      *J_m_params << m.x(), S(0), S(1), S(0), fx * t3 * ux, fx * t5 * ux, fx * t7 * ux, fx * t9 * ux,  //
          S(0), m.y(), S(0), S(1), fy * t3 * uy, fy * t5 * uy, fy * t7 * uy, fy * t9 * uy;
    }
    return Measurement(fx * m.x() + cx, fy * m.y() + cy);
  }

  /// The unit bearing of pixel uv. *status: ok; invalid_input for a non-finite uv or one beyond the image of the
  /// valid region (θd > θd(max_theta)); max_iterations when Newton did not converge.
  RAYSLAM_HD Vector3 unproject(const Measurement& uv, Status* status = nullptr) const {
    const S mx = (uv.x() - cx) / fx, my = (uv.y() - cy) / fy;
    const S td = sm::sqrt(mx * mx + my * my);
    const S nan = sm::quiet_nan<S>();
    if (!sm::isfinite(td) || td > theta_d(max_theta)) {
      if (status) *status = Status::invalid_input;
      return Vector3(nan, nan, nan);
    }
    // Newton on θd(θ) = td, kept inside [0, max_theta] (θd increases there: bisection where a step leaves it).
    S lo = S(0), hi = max_theta, th = td < max_theta ? td : S(0.5) * max_theta;
    bool converged = td == S(0);
    for (int it = 0; it < max_iterations && !converged; ++it) {
      S d;
      const S f = theta_d(th, &d) - td;
      if (sm::abs(f) <= S(4) * sm::epsilon<S>() * td) {  // the residual at rounding level (θd' may be small)
        converged = true;
        break;
      }
      (f > S(0) ? hi : lo) = th;
      S next = th - f / d;
      if (!(next >= lo && next <= hi)) next = S(0.5) * (lo + hi);
      converged = sm::abs(next - th) <= S(4) * sm::epsilon<S>() * (S(1) + th);
      th = next;
    }
    if (status) *status = converged ? Status::ok : Status::max_iterations;
    if (td == S(0)) return Vector3(S(0), S(0), S(1));
    const S s = sm::sin(th) / td;
    return Vector3(s * mx, s * my, sm::cos(th));
  }

  /// Keep the predicted range ‖X‖, put the point on pixel (u, v)'s ray.
  RAYSLAM_HD Vector3 constrain_to_ray(const Vector3& X, const S& u, const S& v) const {
    return X.norm() * unproject(Measurement(u, v));
  }

  /// Inside [border, W−1−border] × [border, H−1−border] (image_bounds.hpp).
  RAYSLAM_HD bool in_image(const Measurement& uv, const S& border = S(0)) const {
    return in_image_bounds(uv, width, height, border);
  }
};

using KannalaBrandtf = KannalaBrandt<float>;
using KannalaBrandtd = KannalaBrandt<double>;

}  // namespace camera
}  // namespace rayslam
