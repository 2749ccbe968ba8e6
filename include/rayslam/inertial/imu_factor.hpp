#pragma once
/// \file imu_factor.hpp
/// The IMU factor between keyframes i and j: a 9-row residual on the two navigation states and the bias at i
/// (Forster et al. 2017, eq. 45), and the 6-row bias random-walk residual b_j − b_i.
///
/// With the bias-corrected deltas ΔR, Δp, Δv over Δt (preintegration.hpp) and world gravity g:
///   r_θ = Log(ΔRᵀ R_iᵀ R_j)
///   r_p = R_iᵀ(p_j − p_i − v_i Δt − ½ g Δt²) − Δp
///   r_v = R_iᵀ(v_j − v_i − g Δt) − Δv
/// in the coordinates of the preintegrated covariance, so the factor's cost is ½ rᵀ Σ⁻¹ r with Σ =
/// ImuPreintegration::covariance(). Jacobians are exact, with respect to the library's left update of the poses
/// T_WB ← Exp([τ, ω])·T_WB, additive world-frame velocities and additive biases [accel, gyro].
///
/// GTSAM's ImuFactor (ImuFactorErrorMode::Legacy) returns e = −diag(I, R_jᵀR_i, R_jᵀR_i)·r, the same error in the
/// frame of the second state with the opposite sign.
#include <Eigen/Core>

#include "rayslam/core/cholesky.hpp"
#include "rayslam/core/error.hpp"

#include "rayslam/core/hd.hpp"
#include "rayslam/inertial/imu_types.hpp"
#include "rayslam/inertial/preintegration.hpp"
#include "rayslam/lie/so3.hpp"

namespace rayslam {
namespace inertial {

/// Optional outputs of imu_residual: ∂r/∂(pose, velocity) at i and j and ∂r/∂b_i.
template <class S>
struct ImuFactorJacobians {
  Eigen::Matrix<S, 9, 6>* J_r_Ti = nullptr;
  Eigen::Matrix<S, 9, 3>* J_r_vi = nullptr;
  Eigen::Matrix<S, 9, 6>* J_r_Tj = nullptr;
  Eigen::Matrix<S, 9, 3>* J_r_vj = nullptr;
  Eigen::Matrix<S, 9, 6>* J_r_bi = nullptr;
};

template <class S>
RAYSLAM_HD inline Eigen::Matrix<S, 9, 1> imu_residual(const ImuPreintegration<S>& pre, const NavState<S>& x_i,
                                                     const NavState<S>& x_j, const ImuBias<S>& b_i,
                                                     const Eigen::Matrix<S, 3, 1>& gravity,
                                                     const ImuFactorJacobians<S>& J = {}) {
  using Vec3 = Eigen::Matrix<S, 3, 1>;
  using Mat3 = Eigen::Matrix<S, 3, 3>;
  Eigen::Matrix<S, 9, 6> J_delta_b = Eigen::Matrix<S, 9, 6>::Zero();
  const ImuDelta<S> d = pre.corrected(b_i, J.J_r_bi ? &J_delta_b : nullptr);
  const S T = d.dt;
  const Mat3 Ri = x_i.pose.rotation_matrix(), Rj = x_j.pose.rotation_matrix();
  const Mat3 RiT = Ri.transpose();
  const Vec3 pi = x_i.pose.translation(), pj = x_j.pose.translation();
  const Vec3 wp = pj - pi - T * x_i.velocity - S(0.5) * T * T * gravity;
  const Vec3 wv = x_j.velocity - x_i.velocity - T * gravity;
  const lie::SO3<S> E = d.R.inverse().compose(x_i.pose.so3().inverse().compose(x_j.pose.so3()));
  Eigen::Matrix<S, 9, 1> r;
  r.template head<3>() = E.log();
  r.template segment<3>(3) = RiT * wp - d.p;
  r.template tail<3>() = RiT * wv - d.v;
  if (!(J.J_r_Ti || J.J_r_Tj || J.J_r_vi || J.J_r_vj || J.J_r_bi)) return r;

  const Vec3 rt = r.template head<3>();
  // R_i ← Exp(φ)R_i turns E into E·Exp(−R_jᵀφ); R_j ← Exp(φ)R_j into E·Exp(R_jᵀφ).
  const Mat3 D = lie::SO3<S>::right_jacobian_inverse(rt) * Rj.transpose();
  if (J.J_r_Ti) {  // p_i ← Exp(ξ)·p_i moves p_i by τ + ω × p_i
    auto& A = *J.J_r_Ti;
    A.setZero();
    A.template block<3, 3>(3, 0) = -RiT;
    A.template block<3, 3>(0, 3) = -D;
    A.template block<3, 3>(3, 3) = RiT * lie::details::hat3<S>(wp + pi);
    A.template block<3, 3>(6, 3) = RiT * lie::details::hat3<S>(wv);
  }
  if (J.J_r_Tj) {
    auto& A = *J.J_r_Tj;
    A.setZero();
    A.template block<3, 3>(3, 0) = RiT;
    A.template block<3, 3>(0, 3) = D;
    A.template block<3, 3>(3, 3) = -RiT * lie::details::hat3<S>(pj);
  }
  if (J.J_r_vi) {
    auto& A = *J.J_r_vi;
    A.setZero();
    A.template block<3, 3>(3, 0) = -T * RiT;
    A.template block<3, 3>(6, 0) = -RiT;
  }
  if (J.J_r_vj) {
    auto& A = *J.J_r_vj;
    A.setZero();
    A.template block<3, 3>(6, 0) = RiT;
  }
  if (J.J_r_bi) {
    // ΔR ← Exp(δ)ΔR turns E into Exp(−ΔRᵀδ)·E, so ∂r_θ/∂δ = −J_l⁻¹(r_θ)·ΔRᵀ; Δp and Δv enter with a minus sign.
    auto& A = *J.J_r_bi;
    A = -J_delta_b;
    A.template topRows<3>() =
        -lie::SO3<S>::left_jacobian_inverse(rt) * d.R.matrix().transpose() * J_delta_b.template topRows<3>();
  }
  return r;
}

/// W = L⁻¹ with Σ = L Lᵀ the preintegrated covariance, so that ‖W r‖² = rᵀ Σ⁻¹ r (host). One step alone leaves Σ
/// singular in position and velocity (one noise drives both); a floor of 1e-12 of Σ's largest diagonal entry then
/// makes it definite. Throws rayslam::Error for a non-finite or empty Σ (no readings integrated).
inline Eigen::Matrix<double, 9, 9> imu_whitener(const ImuPreintegration<double>& pre) {
  Eigen::Matrix<double, 9, 9> S = pre.covariance();
  const double top = S.diagonal().maxCoeff();
  RAYSLAM_CHECK(S.allFinite() && top > 0, "imu_whitener: the preintegrated covariance is empty or not finite");
  Eigen::Matrix<double, 9, 9> L = S;
  if (!cholesky_in_place(L)) {
    S.diagonal().array() += 1e-12 * top;
    L = S;
    RAYSLAM_CHECK(cholesky_in_place(L), "imu_whitener: the preintegrated covariance is not positive definite");
  }
  Eigen::Matrix<double, 9, 9> W = Eigen::Matrix<double, 9, 9>::Identity();
  solve_lower_in_place(L, W);
  return W;
}

/// The bias random walk between keyframes: r = b_j − b_i ([accel, gyro]), covariance
/// ImuNoise::bias_walk_covariance(Δt); ∂r/∂b_i = −I, ∂r/∂b_j = I.
template <class S>
RAYSLAM_HD inline Eigen::Matrix<S, 6, 1> bias_walk_residual(const ImuBias<S>& b_i, const ImuBias<S>& b_j) {
  return b_j.vector() - b_i.vector();
}

}  // namespace inertial
}  // namespace rayslam
