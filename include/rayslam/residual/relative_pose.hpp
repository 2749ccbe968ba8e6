#pragma once
/// \file relative_pose.hpp
/// Pose-graph residual models for an edge (a, b) with measurement Z of T_a⁻¹·T_b, swapped at compile time on the
/// same solver. Each returns the *whitened* residual r and its Jacobians with respect to left perturbations of the
/// world poses, T ← Exp(δ)·T, δ = [τ, ω].
///
/// With D = Z⁻¹·A⁻¹·B, a left perturbation of B moves D by Exp(M·δ_b)·D and one of A by Exp(−M·δ_a)·D, where
/// M = Adj((A·Z)⁻¹). So J_a = −J_e_D·M and J_b = J_e_D·M with J_e_D the error's Jacobian at D.
///  * G2oError (the default, "geodesic" in rayslam-pgo): e = [t(D), vec(q(D))], q_w ≥ 0 — g2o's error, so that the
///    information matrix means what the file says; r = S·e (SᵀS = Ω). J_e_D = [[I, −t^], [0, ½(q_w I − v^)]].
///  * LogError / Sim3LogError: e = Log(D) in the group's tangent (GTSAM's BetweenFactor), J_e_D = J_l⁻¹(e).
///  * Chordal: r = [√τ·(t_b − t_a − R_a t̃); √κ·vec(R_b − R_a R̃)] — the objective whose global optimum SE-Sync
///    certifies.
#include <Eigen/Core>

#include "rayslam/graph/pose_graph.hpp"
#include "rayslam/lie/se3.hpp"
#include "rayslam/lie/sim3.hpp"

namespace rayslam {
namespace residual {

/// J_b = S·J_e_D·M and J_a = −J_b with M = Adj((A·Z)⁻¹) (the mapping shown at the top of this file).
template <class G, class M>
inline void set_edge_jacobians(const typename G::Jacobian& S_J_e_D, const G& AZ, M* J_a, M* J_b) {
  const M SJM = S_J_e_D * AZ.inverse().Adj();
  if (J_a) *J_a = -SJM;
  if (J_b) *J_b = SJM;
}

struct G2oError {
  using Group = lie::SE3d;
  using Graph = graph::PoseGraph;
  static constexpr int Dim = 6;
  static constexpr const char* name = "geodesic";
  bool evaluate(const graph::PoseEdge& e, const lie::SE3d& A, const lie::SE3d& B, Eigen::Matrix<double, 6, 1>* r,
                Eigen::Matrix<double, 6, 6>* J_a, Eigen::Matrix<double, 6, 6>* J_b) const {
    const lie::SE3d AZ = A * e.Z;
    const lie::SE3d D = AZ.inverse() * B;
    const Eigen::Matrix<double, 6, 1> err = graph::g2o_error(D);
    *r = e.sqrt_information * err;
    if (J_a || J_b) {
      const Eigen::Vector3d t = D.translation();
      const Eigen::Vector3d v = err.tail<3>();
      const double qw = std::abs(D.quaternion().w());
      Eigen::Matrix<double, 6, 6> JD = Eigen::Matrix<double, 6, 6>::Zero();
      JD.topLeftCorner<3, 3>().setIdentity();
      JD.topRightCorner<3, 3>() = -lie::details::hat3(t);
      JD.bottomRightCorner<3, 3>() = 0.5 * (qw * Eigen::Matrix3d::Identity() - lie::details::hat3(v));
      set_edge_jacobians(e.sqrt_information * JD, AZ, J_a, J_b);
    }
    return sm::all_finite(*r);
  }
};

/// The geodesic error e = Log(Z⁻¹·A⁻¹·B) in the group's tangent, J_e_D = J_l⁻¹(e); for SE(3) (LogError) and
/// Sim(3) (Sim3LogError, loop closures with scale and MASt3R-style keyframe graphs; 7×7 S, order [τ, ω, σ]).
template <class G, class EdgeT, class GraphT>
struct LogErrorT {
  using Group = G;
  using Graph = GraphT;
  static constexpr int Dim = G::DoF;
  static constexpr const char* name = "log";
  bool evaluate(const EdgeT& e, const G& A, const G& B, Eigen::Matrix<double, Dim, 1>* r,
                Eigen::Matrix<double, Dim, Dim>* J_a, Eigen::Matrix<double, Dim, Dim>* J_b) const {
    const G AZ = A * e.Z;
    const G D = AZ.inverse() * B;
    typename G::Jacobian Jl_inv;
    const Eigen::Matrix<double, Dim, 1> err = D.log(&Jl_inv);
    *r = e.sqrt_information * err;
    if (J_a || J_b) {
      set_edge_jacobians(e.sqrt_information * Jl_inv, AZ, J_a, J_b);
    }
    return sm::all_finite(*r);
  }
};
using LogError = LogErrorT<lie::SE3d, graph::PoseEdge, graph::PoseGraph>;
using Sim3LogError = LogErrorT<lie::Sim3d, graph::Sim3PoseEdge, graph::Sim3PoseGraph>;

struct Chordal {
  using Group = lie::SE3d;
  using Graph = graph::PoseGraph;
  static constexpr int Dim = 12;
  static constexpr const char* name = "chordal";
  bool evaluate(const graph::PoseEdge& e, const lie::SE3d& A, const lie::SE3d& B, Eigen::Matrix<double, 12, 1>* r,
                Eigen::Matrix<double, 12, 6>* J_a, Eigen::Matrix<double, 12, 6>* J_b) const {
    const Eigen::Matrix3d Ra = A.rotation_matrix(), Rb = B.rotation_matrix();
    const Eigen::Matrix3d RaRz = Ra * e.Z.rotation_matrix();
    const Eigen::Vector3d Rat = Ra * e.Z.translation();
    const double st = std::sqrt(e.tau), sk = std::sqrt(e.kappa);
    r->head<3>() = st * (B.translation() - A.translation() - Rat);
    const Eigen::Matrix3d dR = Rb - RaRz;
    for (int c = 0; c < 3; ++c) r->segment<3>(3 + 3 * c) = sk * dR.col(c);
    if (J_a) {
      J_a->setZero();
      J_a->topLeftCorner<3, 3>() = -st * Eigen::Matrix3d::Identity();
      J_a->topRightCorner<3, 3>() = st * lie::details::hat3(Eigen::Vector3d(A.translation() + Rat));
      for (int k = 0; k < 3; ++k) {
        const Eigen::Matrix3d G = lie::details::hat3(Eigen::Vector3d(Eigen::Vector3d::Unit(k))) * RaRz;
        for (int c = 0; c < 3; ++c) J_a->block<3, 1>(3 + 3 * c, 3 + k) = -sk * G.col(c);
      }
    }
    if (J_b) {
      J_b->setZero();
      J_b->topLeftCorner<3, 3>() = st * Eigen::Matrix3d::Identity();
      J_b->topRightCorner<3, 3>() = -st * lie::details::hat3(Eigen::Vector3d(B.translation()));
      for (int k = 0; k < 3; ++k) {
        const Eigen::Matrix3d G = lie::details::hat3(Eigen::Vector3d(Eigen::Vector3d::Unit(k))) * Rb;
        for (int c = 0; c < 3; ++c) J_b->block<3, 1>(3 + 3 * c, 3 + k) = sk * G.col(c);
      }
    }
    return sm::all_finite(*r);
  }
};

}  // namespace residual
}  // namespace rayslam
