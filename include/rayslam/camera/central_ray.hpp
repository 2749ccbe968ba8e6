#pragma once
/// \file central_ray.hpp
/// The generic central camera (uncalibrated mode): no intrinsics, the rays come from the pointmap itself.
///
/// Measurement of a point X (in the camera frame): the unit ray ψ(X) = X/‖X‖ with ∂ψ/∂X = (I − ψψᵀ)/‖X‖, and the
/// range ‖X‖ with ∂‖X‖/∂X = ψᵀ. A point is valid when it is finite and ‖X‖ > min_range.
#include <Eigen/Core>

#include "rayslam/core/hd.hpp"
#include "rayslam/core/scalar.hpp"

namespace rayslam {
namespace camera {

template <class S>
struct CentralRay {
  using Scalar = S;
  static constexpr int MeasurementDim = 3;
  static constexpr bool calibrated = false;
  using Vector3 = Eigen::Matrix<S, 3, 1>;
  using Measurement = Eigen::Matrix<S, 3, 1>;
  using ProjectJacobian = Eigen::Matrix<S, 3, 3>;

  S min_range = S(1e-6);

  RAYSLAM_HD bool valid_point(const Vector3& X) const {
    const S n2 = X.squaredNorm();
    return sm::isfinite(n2) && n2 > min_range * min_range;
  }

  /// ψ(X) = X/‖X‖. Call only on valid points (otherwise the result is NaN / Inf, never a crash).
  RAYSLAM_HD Measurement project(const Vector3& X, ProjectJacobian* J_m_X = nullptr) const {
    const S n = X.norm();
    const Vector3 r = X / n;
    if (J_m_X) *J_m_X = (ProjectJacobian::Identity() - r * r.transpose()) / n;
    return r;
  }

  /// ‖X‖ with J_r_X = ψ(X)ᵀ.
  RAYSLAM_HD S range(const Vector3& X, Eigen::Matrix<S, 1, 3>* J_r_X = nullptr) const {
    const S n = X.norm();
    if (J_r_X) *J_r_X = X.transpose() / n;
    return n;
  }

  /// The point at `range` along the ray `m` (m need not be unit).
  RAYSLAM_HD Vector3 unproject(const Measurement& m, const S& range) const { return range * m.normalized(); }

  /// Uncalibrated: the pointmap's own ray is the ray, so nothing changes.
  RAYSLAM_HD Vector3 constrain_to_ray(const Vector3& X, const S& /*u*/, const S& /*v*/) const { return X; }
};

using CentralRayf = CentralRay<float>;
using CentralRayd = CentralRay<double>;

}  // namespace camera
}  // namespace rayslam
