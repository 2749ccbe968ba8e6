#pragma once
/// \file pose_graph_solver.hpp
/// Gauss–Newton and Levenberg–Marquardt over an SE(3) or Sim(3) pose graph, for any residual model of
/// relative_pose.hpp.
///
/// Cost F = ½Σρ(‖r‖²) (ρ per edge block; none by default). Each iteration linearises all edges into the
/// block-sparse H (DoF×DoF blocks), factorises with the chosen linear solver (symbolic analysis done once) and updates
/// T_i ← Exp(δ_i)·T_i. LM is a trust-region method: (H + λ·diag H)δ = −g, gain ratio ϱ = (F − F′)/(predicted
/// decrease), λ ← λ·max(1/3, 1 − (2ϱ − 1)³) on success, λ ← λ·ν, ν ← 2ν on failure (Nielsen). A failed factorisation
/// is a status for GN and more damping for LM, never a silent zero step. Stops on relative cost decrease, step norm,
/// the iteration cap, or (GN) when the predicted decrease of the next step, ½gᵀH⁻¹g with the last factorisation, is
/// below the relative tolerance. Pinned poses fix the gauge (default: the first).
#include <chrono>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "rayslam/core/status.hpp"
#include "rayslam/graph/pose_graph.hpp"
#include "rayslam/residual/relative_pose.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/solve/block_sparse.hpp"
#include "rayslam/solve/linear_solver.hpp"

namespace rayslam {
namespace solve {

enum class Method { gauss_newton, levenberg_marquardt };

struct PoseGraphOptions {
  Method method = Method::gauss_newton;
  LinearSolverKind linear_solver = default_linear_solver();
  int max_iterations = 100;
  double relative_decrease = 1e-6;  ///< stop when (F_old − F)/F_old falls below (Ceres's function_tolerance)
  double step_norm = 1e-10;          ///< stop when ‖δ‖ falls below
  double lambda_init = 1e-5;         ///< LM initial damping (relative to diag H)
  double huber_k = 0.0;              ///< > 0: Huber on each edge's whitened block, ρ(‖r‖²)
  std::vector<int> pinned = {0};
};

struct IterationStats {
  int iteration = 0;
  double cost = 0, step = 0, lambda = 0;
  bool accepted = true;
  double linearize_s = 0, solve_s = 0;
};

template <class Group = lie::SE3d>
struct PoseGraphResult {
  Status status = Status::ok;
  std::vector<Group> poses;
  int iterations = 0;
  double initial_cost = 0, final_cost = 0;
  std::vector<IterationStats> log;
};

/// Model provides Group (lie::SE3d or lie::Sim3d), Graph (its edge container: initial, edges, num_poses()), Dim and
/// evaluate(edge, A, B, r*, J_a*, J_b*) (residual/relative_pose.hpp).
template <class Model>
class PoseGraphSolver {
 public:
  using Group = typename Model::Group;
  using Graph = typename Model::Graph;
  static constexpr int DoF = Group::DoF;
  using Result = PoseGraphResult<Group>;

  PoseGraphSolver(const Graph& g, PoseGraphOptions opt, Model model = {})
      : g_(g), opt_(std::move(opt)), model_(model), linear_(opt_.linear_solver) {
    const int n = g.num_poses();
    std::vector<bool> fixed(std::size_t(n), false);
    for (int p : opt_.pinned) {
      RAYSLAM_CHECK(p >= 0 && p < n, "pose graph: pinned pose " << p << " outside " << n << " poses");
      fixed[std::size_t(p)] = true;
    }
    std::vector<std::pair<int, int>> pairs;
    for (const auto& e : g.edges) {
      RAYSLAM_CHECK(e.a >= 0 && e.a < n && e.b >= 0 && e.b < n, "pose graph: edge vertex outside " << n << " poses");
      pairs.emplace_back(e.a, e.b);
    }
    sys_.set_structure(n, pairs, fixed);
  }

  /// Cost ½Σρ at T (no linearisation).
  double cost(const std::vector<Group>& T) const {
    double c = 0;
    Eigen::Matrix<double, Model::Dim, 1> r;
    for (const auto& e : g_.edges) {
      model_.evaluate(e, T[std::size_t(e.a)], T[std::size_t(e.b)], &r, nullptr, nullptr);
      c += 0.5 * rho(r.squaredNorm());
    }
    return c;
  }

  Result solve(std::vector<Group> T) {
    RAYSLAM_CHECK(int(T.size()) == g_.num_poses(), "pose graph: " << T.size() << " initial poses for "
                                                                  << g_.num_poses() << " vertices");
    Result res;
    if (sys_.dim() == 0) {  // everything pinned: nothing to do
      res.poses = T;
      res.initial_cost = res.final_cost = cost(T);
      return res;
    }
    double F = linearize(T);
    res.initial_cost = F;
    double lambda = opt_.lambda_init, nu = 2.0;
    for (int it = 0; it < opt_.max_iterations; ++it) {
      IterationStats st;
      st.iteration = it + 1;
      const auto t0 = std::chrono::steady_clock::now();
      Eigen::VectorXd old_diag;
      const bool lm = opt_.method == Method::levenberg_marquardt;
      if (lm) old_diag = sys_.damp(lambda);
      const bool ok = linear_.factorize(sys_.H());
      Eigen::VectorXd dx;
      if (ok) dx = -linear_.solve(sys_.g());
      if (lm) sys_.undo_damping(old_diag);
      st.solve_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      if (!ok || !dx.allFinite()) {
        if (!lm) {
          res.status = Status::singular;
          break;
        }
        lambda *= nu;
        nu *= 2;
        st.accepted = false;
        st.lambda = lambda;
        res.log.push_back(st);
        continue;
      }
      std::vector<Group> Tn = T;
      for (int i = 0; i < g_.num_poses(); ++i) {
        const int c = sys_.column(i);
        if (c >= 0) Tn[std::size_t(i)] = Group::exp(dx.template segment<DoF>(DoF * c)) * T[std::size_t(i)];
      }
      st.step = dx.norm();
      // GN keeps no use for the old H once factorised, so it linearises at the trial point directly.
      const auto t1 = std::chrono::steady_clock::now();
      const double Fn = lm ? cost(Tn) : linearize(Tn);
      bool accept = std::isfinite(Fn) && (lm || Fn <= F);  // GN: a step that raises the cost ends the run
      if (!lm && !accept) linearize(T);                     // keep H (covariances) at the returned poses
      if (lm) {
        // Predicted decrease of the quadratic model: −gᵀδ − ½δᵀHδ.
        const Eigen::VectorXd Hdx = sys_.H().template selfadjointView<Eigen::Upper>() * dx;
        const double pred = -sys_.g().dot(dx) - 0.5 * dx.dot(Hdx);
        const double rho_gain = pred > 0 ? (F - Fn) / pred : -1.0;
        accept = accept && rho_gain > 0;
        if (accept) {
          lambda *= std::max(1.0 / 3.0, 1.0 - std::pow(2.0 * rho_gain - 1.0, 3));
          nu = 2.0;
        } else {
          lambda *= nu;
          nu *= 2;
        }
      }
      st.lambda = lambda;
      st.accepted = accept;
      if (accept) {
        T.swap(Tn);
        const double Fold = F;
        F = lm ? linearize(T) : Fn;
        st.linearize_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
        st.cost = F;
        res.iterations = it + 1;
        res.log.push_back(st);
        if ((Fold - F) <= opt_.relative_decrease * Fold || st.step < opt_.step_norm) break;
        // Gauss–Newton: the decrease the next step would bring, ½gᵀH⁻¹g, estimated with the factorisation still held
        // (of the previous H, which is close to the new one near convergence) — one solve instead of a factorisation.
        if (!lm && 0.5 * sys_.g().dot(linear_.solve(sys_.g())) <= opt_.relative_decrease * F) break;
      } else {
        st.cost = F;
        res.log.push_back(st);
        if (!lm) {  // GN cannot decrease the cost further
          break;
        }
        if (st.step < opt_.step_norm) break;
      }
      if (it + 1 == opt_.max_iterations) res.status = Status::max_iterations;
    }
    res.poses = std::move(T);
    res.final_cost = F;
    return res;
  }

  /// The DoF×DoF marginal covariance of pose i (a block of H⁻¹ at the last linearisation point); pinned poses: zero.
  Eigen::Matrix<double, DoF, DoF> marginal_covariance(int i) {
    RAYSLAM_CHECK(i >= 0 && i < g_.num_poses(), "marginal_covariance: pose " << i << " out of range");
    const int c = sys_.column(i);
    if (c < 0) return Eigen::Matrix<double, DoF, DoF>::Zero();
    RAYSLAM_CHECK(linear_.factorize(sys_.H()), "marginal_covariance: the information matrix is singular");
    Eigen::Matrix<double, DoF, DoF> cov;
    for (int k = 0; k < DoF; ++k) {
      Eigen::VectorXd e = Eigen::VectorXd::Zero(sys_.dim());
      e[DoF * c + k] = 1.0;
      cov.col(k) = linear_.solve(e).template segment<DoF>(DoF * c);
    }
    return 0.5 * (cov + cov.transpose());
  }

  const BlockSparseSystem<DoF>& system() const { return sys_; }

 private:
  double rho(double s) const { return opt_.huber_k > 0 ? robust::Huber<double>{opt_.huber_k}(s).rho : s; }
  double weight(double s) const { return opt_.huber_k > 0 ? robust::Huber<double>{opt_.huber_k}.weight(s) : 1.0; }

  double linearize(const std::vector<Group>& T) {
    sys_.clear();
    double c = 0;
    Eigen::Matrix<double, Model::Dim, 1> r;
    Eigen::Matrix<double, Model::Dim, DoF> Ja, Jb;
    for (const auto& e : g_.edges) {
      model_.evaluate(e, T[std::size_t(e.a)], T[std::size_t(e.b)], &r, &Ja, &Jb);
      const double s = r.squaredNorm();
      c += 0.5 * rho(s);
      const double w = weight(s);
      sys_.add(e.a, e.a, w * Ja.transpose() * Ja);
      sys_.add(e.b, e.b, w * Jb.transpose() * Jb);
      sys_.add(e.a, e.b, w * Ja.transpose() * Jb);
      sys_.add_gradient(e.a, w * Ja.transpose() * r);
      sys_.add_gradient(e.b, w * Jb.transpose() * r);
    }
    if (!analyzed_) {
      linear_.analyze(sys_.H());
      analyzed_ = true;
    }
    return c;
  }

  const Graph& g_;
  PoseGraphOptions opt_;
  Model model_;
  BlockSparseSystem<DoF> sys_;
  LinearSolver linear_;
  bool analyzed_ = false;
};

}  // namespace solve
}  // namespace rayslam
