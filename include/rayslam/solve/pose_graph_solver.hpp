#pragma once
/// \file pose_graph_solver.hpp
/// Gauss–Newton and Levenberg–Marquardt over an SE(3) or Sim(3) pose graph, for any residual model of
/// relative_pose.hpp and any robust loss of robust/loss.hpp: pose_graph_problem.hpp's problem on the one driver
/// (nonlinear_solver.hpp, which documents the methods and stop rules), with the sparse linear solver of
/// linear_solver.hpp. Pinned poses fix the gauge (default: the first).
#include <utility>
#include <vector>

#include "rayslam/core/status.hpp"
#include "rayslam/graph/pose_graph.hpp"
#include "rayslam/solve/linear_solver.hpp"
#include "rayslam/solve/nonlinear_solver.hpp"
#include "rayslam/solve/pose_graph_problem.hpp"

namespace rayslam {
namespace solve {

struct PoseGraphOptions {
  /// Gauss–Newton while it succeeds, LM from the first failed step: real graphs started from their files' odometry
  /// (torus3D, cubicle, sphere_bignoise) reject Gauss–Newton's first step.
  Method method = Method::automatic;
  LinearSolverKind linear_solver = default_linear_solver();
  int max_iterations = 100;
  double relative_decrease = 1e-6;  ///< stop when (F_old − F)/F_old falls below (Ceres's function_tolerance)
  double step_norm = 1e-10;         ///< stop when ‖δ‖ falls below
  double lambda_init = 1e-5;        ///< LM initial damping (relative to diag H)
  std::vector<int> pinned = {0};

  SolverOptions solver_options() const {
    SolverOptions o;
    o.method = method;
    o.max_iterations = max_iterations;
    o.relative_decrease = relative_decrease;
    o.step_norm = step_norm;
    o.lambda_init = lambda_init;
    return o;
  }
};

template <class Group = lie::SE3d>
struct PoseGraphResult {
  Status status = Status::ok;
  std::vector<Group> poses;
  int iterations = 0;
  double initial_cost = 0, final_cost = 0;
  std::vector<IterationStats> log;
};

/// The pose graph with Model's residual and Loss on each edge block (robust::Huber<double>{k} for Huber).
template <class Model, class Loss = robust::NoLoss<double>>
class PoseGraphSolver {
 public:
  using Group = typename Model::Group;
  using Graph = typename Model::Graph;
  static constexpr int DoF = Group::DoF;
  using Result = PoseGraphResult<Group>;
  using Problem = PoseGraphProblem<Model, Loss>;

  PoseGraphSolver(const Graph& g, PoseGraphOptions opt, Model model = {}, Loss loss = {})
      : opt_(std::move(opt)), problem_(g, opt_.pinned, model, loss), linear_(opt_.linear_solver) {
    problem_.structure(sys_);
  }

  /// Cost ½Σρ at T (no linearisation).
  double cost(const std::vector<Group>& T) const { return problem_.cost(T); }

  Result solve(std::vector<Group> T) {
    RAYSLAM_CHECK(int(T.size()) == problem_.num_variables(),
                  "pose graph: " << T.size() << " initial poses for " << problem_.num_variables() << " vertices");
    const SolveSummary s = minimize(problem_, T, sys_, linear_, opt_.solver_options());
    Result res;
    res.status = s.status;
    res.iterations = s.iterations;
    res.initial_cost = s.initial_cost;
    res.final_cost = s.final_cost;
    res.log = s.log;
    res.poses = std::move(T);
    return res;
  }

  /// The DoF×DoF marginal covariance of pose i (a block of H⁻¹ at the last linearisation point); pinned poses: zero.
  Eigen::Matrix<double, DoF, DoF> marginal_covariance(int i) {
    RAYSLAM_CHECK(i >= 0 && i < problem_.num_variables(), "marginal_covariance: pose " << i << " out of range");
    return marginal_covariances<DoF>(sys_, linear_, {i}, "marginal_covariance").front();
  }

  const BlockSparseSystem<DoF>& system() const { return sys_; }
  const Problem& problem() const { return problem_; }

 private:
  PoseGraphOptions opt_;
  Problem problem_;
  BlockSparseSystem<DoF> sys_;
  LinearSolver linear_;
};

}  // namespace solve
}  // namespace rayslam
