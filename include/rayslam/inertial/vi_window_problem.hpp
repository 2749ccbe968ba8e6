#pragma once
/// \file vi_window_problem.hpp
/// The visual–inertial smoother's window as a problem for the one driver (solve/nonlinear_solver.hpp): the 15-DoF
/// keyframe state, the prior that marginalisation leaves (first-estimate: δ = x ⊟ x₀ at its linearisation point),
/// and the block-sparse linearisation of the IMU factors, the bias random walks, the visual relative-pose edges and
/// the prior. vi_smoother.hpp runs it and marginalises.
#include <cmath>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "rayslam/core/error.hpp"
#include "rayslam/graph/pose_graph.hpp"
#include "rayslam/inertial/imu_factor.hpp"
#include "rayslam/residual/relative_pose.hpp"
#include "rayslam/solve/block_sparse.hpp"

namespace rayslam {
namespace inertial {

using Mat15 = Eigen::Matrix<double, 15, 15>;
using Vec15 = Eigen::Matrix<double, 15, 1>;

/// One keyframe of the window: its time, navigation state (pose T_WB, world velocity) and IMU biases.
struct ViKeyframe {
  long id = 0;
  double t = 0;
  NavState<double> x;
  ImuBias<double> b;
};

namespace detail {

/// The prior left by marginalisation: ½δᵀHδ + gᵀδ, δ = x ⊟ x₀ over keyframes `ids`.
struct ViPrior {
  std::vector<long> ids;
  std::vector<ViKeyframe> x0;
  Eigen::MatrixXd H;
  Eigen::VectorXd g;
};

/// δ = x ⊟ x₀ for one keyframe and ∂δ/∂(increment) = diag(J_l⁻¹(δ_pose), I) (the pose's left update).
inline Vec15 keyframe_minus(const ViKeyframe& x, const ViKeyframe& x0, Mat15* J) {
  Vec15 d;
  Eigen::Matrix<double, 6, 6> Jl_inv;
  d.head<6>() = (x.x.pose * x0.x.pose.inverse()).log(&Jl_inv);
  d.segment<3>(6) = x.x.velocity - x0.x.velocity;
  d.segment<3>(9) = x.b.accel - x0.b.accel;
  d.tail<3>() = x.b.gyro - x0.b.gyro;
  if (J) {
    J->setIdentity();
    J->topLeftCorner<6, 6>() = Jl_inv;
  }
  return d;
}

/// The window as a problem for the driver: variables are the window's keyframes (15 DoF each).
class ViWindowProblem {
 public:
  using State = std::vector<ViKeyframe>;
  using System = solve::BlockSparseSystem<15>;

  ViWindowProblem(const std::vector<ImuPreintegration<double>>& imu, const std::vector<graph::PoseEdge>& edges,
                  const ViPrior& prior, const ImuNoise& noise, const Eigen::Vector3d& gravity)
      : imu_(imu), edges_(edges), prior_(prior), noise_(noise), gravity_(gravity) {
    for (const auto& p : imu) whiten_.push_back(imu_whitener(p));
  }

  /// Slots (window positions) of the edges' and the prior's keyframes, from the state's ids.
  void bind(const State& x) {
    auto slot = [&](long id) {
      for (std::size_t k = 0; k < x.size(); ++k)
        if (x[k].id == id) return int(k);
      return -1;
    };
    edge_slots_.clear();
    for (const auto& e : edges_) edge_slots_.emplace_back(slot(e.a), slot(e.b));
    prior_slots_.clear();
    for (long id : prior_.ids) prior_slots_.push_back(slot(id));
    n_ = int(x.size());
  }

  void structure(System& sys) const {
    std::vector<std::pair<int, int>> pairs;
    for (int k = 0; k + 1 < n_; ++k) pairs.emplace_back(k, k + 1);
    for (const auto& p : edge_slots_) pairs.push_back(p);
    for (int a : prior_slots_)
      for (int b : prior_slots_) pairs.emplace_back(a, b);
    sys.set_structure(n_, pairs, std::vector<bool>(std::size_t(n_), false));
  }

  double cost(const State& x) { return evaluate(x, nullptr); }
  double linearize(const State& x, System& sys) {
    sys.clear();
    return evaluate(x, &sys);
  }
  void retract(State& x, const Eigen::VectorXd& d, const System& sys) const {
    for (int k = 0; k < n_; ++k) {
      const int o = sys.offset(k);
      if (o < 0) continue;
      ViKeyframe& s = x[std::size_t(k)];
      s.x.pose = lie::SE3d::exp(d.segment<6>(o)) * s.x.pose;
      s.x.velocity += d.segment<3>(o + 6);
      s.b.accel += d.segment<3>(o + 9);
      s.b.gyro += d.segment<3>(o + 12);
    }
  }

  /// The whitened residual (15 rows: IMU 9, bias walk 6) of the IMU factor k → k+1 and its Jacobians.
  Vec15 imu_rows(const State& x, int k, Mat15* Ji, Mat15* Jj) const {
    const ImuPreintegration<double>& pre = imu_[std::size_t(k)];
    const ViKeyframe &a = x[std::size_t(k)], &b = x[std::size_t(k + 1)];
    Eigen::Matrix<double, 9, 6> A_Ti, A_Tj, A_b;
    Eigen::Matrix<double, 9, 3> A_vi, A_vj;
    ImuFactorJacobians<double> J;
    if (Ji) J.J_r_Ti = &A_Ti, J.J_r_Tj = &A_Tj, J.J_r_bi = &A_b, J.J_r_vi = &A_vi, J.J_r_vj = &A_vj;
    const Eigen::Matrix<double, 9, 1> r9 = imu_residual(pre, a.x, b.x, a.b, gravity_, J);
    const Eigen::Matrix<double, 9, 9>& W = whiten_[std::size_t(k)];
    const double T = pre.dt();
    Eigen::Matrix<double, 6, 1> sw;  // 1/σ of the bias walk, [accel, gyro]
    sw << Eigen::Vector3d::Constant(1.0 / (noise_.accel_random_walk * std::sqrt(T))),
        Eigen::Vector3d::Constant(1.0 / (noise_.gyro_random_walk * std::sqrt(T)));
    Vec15 r;
    r.head<9>() = W * r9;
    r.tail<6>() = sw.asDiagonal() * bias_walk_residual(a.b, b.b);
    if (Ji) {
      Ji->setZero();
      Jj->setZero();
      Ji->block<9, 6>(0, 0) = W * A_Ti;
      Ji->block<9, 3>(0, 6) = W * A_vi;
      Ji->block<9, 6>(0, 9) = W * A_b;
      Jj->block<9, 6>(0, 0) = W * A_Tj;
      Jj->block<9, 3>(0, 6) = W * A_vj;
      Ji->block<6, 6>(9, 9) = -Eigen::Matrix<double, 6, 6>(sw.asDiagonal());
      Jj->block<6, 6>(9, 9) = sw.asDiagonal();
    }
    return r;
  }

  /// The whitened residual of visual edge e and its Jacobians (pose columns only).
  Eigen::Matrix<double, 6, 1> edge_rows(const State& x, std::size_t e, Eigen::Matrix<double, 6, 15>* Ja,
                                        Eigen::Matrix<double, 6, 15>* Jb) const {
    const auto [sa, sb] = edge_slots_[e];
    Eigen::Matrix<double, 6, 1> r;
    Eigen::Matrix<double, 6, 6> A, B;
    residual::LogError{}.evaluate(edges_[e], x[std::size_t(sa)].x.pose, x[std::size_t(sb)].x.pose, &r,
                                  Ja ? &A : nullptr, Jb ? &B : nullptr);
    if (Ja) {
      Ja->setZero();
      Jb->setZero();
      Ja->leftCols<6>() = A;
      Jb->leftCols<6>() = B;
    }
    return r;
  }

  const std::vector<std::pair<int, int>>& edge_slots() const { return edge_slots_; }
  const std::vector<int>& prior_slots() const { return prior_slots_; }

  /// Prior cost and, with J, its gradient and Hessian over its slots: δ, then Jᵀ(Hδ + g) and JᵀHJ.
  double prior_terms(const State& x, Eigen::VectorXd* grad, Eigen::MatrixXd* hess) const {
    const int m = int(prior_slots_.size());
    if (m == 0) return 0;
    Eigen::VectorXd d(15 * m);
    Eigen::MatrixXd J = Eigen::MatrixXd::Zero(15 * m, 15 * m);
    for (int k = 0; k < m; ++k) {
      Mat15 Jk;
      d.segment<15>(15 * k) = keyframe_minus(x[std::size_t(prior_slots_[std::size_t(k)])], prior_.x0[std::size_t(k)], &Jk);
      J.block<15, 15>(15 * k, 15 * k) = Jk;
    }
    const Eigen::VectorXd Hd = prior_.H * d;
    if (grad) *grad = J.transpose() * (Hd + prior_.g);
    if (hess) *hess = J.transpose() * prior_.H * J;
    return 0.5 * d.dot(Hd) + prior_.g.dot(d);
  }

 private:

  double evaluate(const State& x, System* sys) {
    double F = 0;
    Mat15 Ji, Jj;
    for (int k = 0; k + 1 < n_; ++k) {
      const Vec15 r = imu_rows(x, k, sys ? &Ji : nullptr, sys ? &Jj : nullptr);
      F += 0.5 * r.squaredNorm();
      if (!sys) continue;
      sys->add(k, k, Ji.transpose() * Ji);
      sys->add(k, k + 1, Ji.transpose() * Jj);
      sys->add(k + 1, k + 1, Jj.transpose() * Jj);
      sys->add_gradient(k, Ji.transpose() * r);
      sys->add_gradient(k + 1, Jj.transpose() * r);
    }
    Eigen::Matrix<double, 6, 15> Ea, Eb;
    for (std::size_t e = 0; e < edges_.size(); ++e) {
      const Eigen::Matrix<double, 6, 1> r = edge_rows(x, e, sys ? &Ea : nullptr, sys ? &Eb : nullptr);
      F += 0.5 * r.squaredNorm();
      if (!sys) continue;
      const auto [a, b] = edge_slots_[e];
      sys->add(a, a, Ea.transpose() * Ea);
      sys->add(a, b, Ea.transpose() * Eb);
      sys->add(b, b, Eb.transpose() * Eb);
      sys->add_gradient(a, Ea.transpose() * r);
      sys->add_gradient(b, Eb.transpose() * r);
    }
    Eigen::VectorXd grad;
    Eigen::MatrixXd hess;
    F += prior_terms(x, sys ? &grad : nullptr, sys ? &hess : nullptr);
    if (sys)
      for (std::size_t a = 0; a < prior_slots_.size(); ++a) {
        sys->add_gradient(prior_slots_[a], grad.segment<15>(15 * int(a)));
        for (std::size_t b = a; b < prior_slots_.size(); ++b)
          sys->add(prior_slots_[a], prior_slots_[b], hess.block<15, 15>(15 * int(a), 15 * int(b)));
      }
    return F;
  }

  const std::vector<ImuPreintegration<double>>& imu_;
  const std::vector<graph::PoseEdge>& edges_;
  const ViPrior& prior_;
  const ImuNoise& noise_;
  Eigen::Vector3d gravity_;
  std::vector<Eigen::Matrix<double, 9, 9>> whiten_;  ///< L⁻¹ of each preintegration's Σ = LLᵀ
  std::vector<std::pair<int, int>> edge_slots_;
  std::vector<int> prior_slots_;
  int n_ = 0;
};

}  // namespace detail

}  // namespace inertial
}  // namespace rayslam
