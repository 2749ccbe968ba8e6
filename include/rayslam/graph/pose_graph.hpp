#pragma once
/// \file pose_graph.hpp
/// Classic SE(3) pose graphs (cuVSLAM / g2o): vertices T_W_i, edges with a measurement Z_ab of T_a⁻¹·T_b and an
/// information matrix Ω (order [t, rotation], as in g2o). The residual models are in residual/relative_pose.hpp; a
/// g2o file becomes a graph through io/g2o.hpp's to_pose_graph.
///
/// Information matrices are taken as given, with a checked Cholesky. Real files contain non-positive-definite ones
/// (5021 of cubicle's 16869); the documented repair is: symmetrise, then raise every eigenvalue below
/// 1e-9·λ_max to 1e-9·λ_max (λ_max ≤ 0: identity). edge.repaired says it happened.
///
/// Costs reported next to each other (they are not interchangeable):
///  * g2o chi2 Σ eᵀΩe, e = [t(D), vec(q(D))], D = Z⁻¹·A⁻¹·B, q_w ≥ 0;
///  * the SE-Sync objective Σ κ‖R_b − R_a R̃_ab‖²_F + τ‖t_b − t_a − R_a t̃_ab‖², τ = 3/tr(Ω_tt⁻¹),
///    κ = 3/(2·tr(Ω_RR⁻¹)) (SE-Sync's reduction of Ω).
#include <cmath>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "rayslam/core/cholesky.hpp"
#include "rayslam/core/error.hpp"
#include "rayslam/lie/se3.hpp"
#include "rayslam/lie/sim3.hpp"

namespace rayslam {
namespace graph {

using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;

struct PoseEdge {
  int a = 0, b = 0;
  lie::SE3d Z;
  Mat6 information = Mat6::Identity();        ///< Ω optimised (repaired where the file's was not positive definite)
  Mat6 sqrt_information = Mat6::Identity();  ///< S with SᵀS = Ω (S = Lᵀ of Ω = LLᵀ)
  double kappa = 1.0, tau = 1.0;             ///< SE-Sync's isotropic weights
  bool repaired = false;
};

struct PoseGraph {
  std::vector<lie::SE3d> initial;  ///< initial values
  std::vector<PoseEdge> edges;
  int num_repaired = 0;

  int num_poses() const { return int(initial.size()); }
};

/// A Sim(3) pose graph: vertices T_W_i ∈ Sim(3), edges with a measurement Z of T_a⁻¹·T_b and a 7×7 square-root
/// information S (order [τ, ω, σ]); residual/relative_pose.hpp's Sim3LogError optimises it.
struct Sim3PoseEdge {
  int a = 0, b = 0;
  lie::Sim3d Z;
  Eigen::Matrix<double, 7, 7> sqrt_information = Eigen::Matrix<double, 7, 7>::Identity();
};
struct Sim3PoseGraph {
  std::vector<lie::Sim3d> initial;
  std::vector<Sim3PoseEdge> edges;
  int num_poses() const { return int(initial.size()); }
};

/// S with SᵀS = Ω, repairing a non-positive-definite Ω as documented above; `repaired` reports it.
inline Mat6 sqrt_information(const Mat6& omega_in, Mat6* repaired_omega, bool* repaired) {
  RAYSLAM_CHECK(omega_in.allFinite(), "pose graph: information matrix has non-finite entries");
  const Mat6 omega = 0.5 * (omega_in + omega_in.transpose());
  Mat6 L = omega;
  *repaired = false;
  Mat6 om = omega;
  bool ok = cholesky_in_place(L);
  if (!ok) {
    Eigen::SelfAdjointEigenSolver<Mat6> es(omega);
    Vec6 ev = es.eigenvalues();
    const double top = ev.maxCoeff();
    const double floor = top > 0 ? 1e-9 * top : 1.0;
    for (int i = 0; i < 6; ++i) ev[i] = top > 0 ? std::max(ev[i], floor) : 1.0;
    om = es.eigenvectors() * ev.asDiagonal() * es.eigenvectors().transpose();
    om = 0.5 * (om + om.transpose());
    L = om;
    ok = cholesky_in_place(L);
    *repaired = true;
  }
  const Mat6 S = L.transpose();
  RAYSLAM_CHECK(ok && S.allFinite() && om.allFinite(),
                "pose graph: information matrix too large to factorise (entries up to " << omega.cwiseAbs().maxCoeff()
                                                                                       << ")");
  if (repaired_omega) *repaired_omega = om;
  return S;
}

/// SE-Sync's isotropic weights τ = 3/tr(Ω_tt⁻¹), κ = 3/(2·tr(Ω_RR⁻¹)) of the edge's (repaired, positive-definite)
/// information.
inline void set_isotropic_weights(PoseEdge& e) {
  const Eigen::Matrix3d Ott = e.information.topLeftCorner<3, 3>();
  const Eigen::Matrix3d Orr = e.information.bottomRightCorner<3, 3>();
  // Closed-form 3×3 inverses (positive definite after repair; an Eigen LLT here would not compile under nvcc).
  e.tau = 3.0 / Ott.inverse().trace();
  e.kappa = 3.0 / (2.0 * Orr.inverse().trace());
}

/// D = Z⁻¹·A⁻¹·B.
inline lie::SE3d edge_discrepancy(const PoseEdge& e, const std::vector<lie::SE3d>& T) {
  return e.Z.inverse() * (T[std::size_t(e.a)].inverse() * T[std::size_t(e.b)]);
}

/// g2o's error of D: [t(D), vec(q(D))] with q_w ≥ 0.
inline Vec6 g2o_error(const lie::SE3d& D) {
  Vec6 e;
  e.head<3>() = D.translation();
  const auto q = D.quaternion();
  const double s = q.w() < 0 ? -1.0 : 1.0;
  e.tail<3>() = s * q.vec();
  return e;
}

inline double g2o_chi2(const PoseGraph& g, const std::vector<lie::SE3d>& T) {
  double c = 0;
  for (const auto& e : g.edges) {
    const Vec6 r = g2o_error(edge_discrepancy(e, T));
    c += (e.sqrt_information * r).squaredNorm();  // rᵀΩr, never negative by rounding
  }
  return c;
}

inline double sesync_objective(const PoseGraph& g, const std::vector<lie::SE3d>& T) {
  double c = 0;
  for (const auto& e : g.edges) {
    const auto& A = T[std::size_t(e.a)];
    const auto& B = T[std::size_t(e.b)];
    const Eigen::Matrix3d Ra = A.rotation_matrix(), Rb = B.rotation_matrix();
    c += e.kappa * (Rb - Ra * e.Z.rotation_matrix()).squaredNorm() +
         e.tau * (B.translation() - A.translation() - Ra * e.Z.translation()).squaredNorm();
  }
  return c;
}

}  // namespace graph
}  // namespace rayslam
