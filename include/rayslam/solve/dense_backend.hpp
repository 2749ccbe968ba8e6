#pragma once
/// \file dense_backend.hpp
/// The MASt3R-SLAM backend's entry points: dense_problem.hpp's keyframe problem on the one driver
/// (nonlinear_solver.hpp) with the sparse linear solver (CHOLMOD by default), and its marginal covariances.
/// Gauss–Newton by default, as in the reference: every step is taken, for at most max_iters iterations (that budget
/// is the reference's schedule, so reaching it is Status::ok); Levenberg–Marquardt as an option.
#include <vector>

#include "rayslam/solve/dense_problem.hpp"
#include "rayslam/solve/linear_solver.hpp"
#include "rayslam/solve/nonlinear_solver.hpp"

namespace rayslam {
namespace solve {

/// The driver's options for the backend's parameters.
inline SolverOptions dense_solver_options(const DenseBackendParams& prm) {
  SolverOptions o;
  o.method = prm.method;
  o.max_iterations = prm.max_iters;
  o.step_norm = prm.delta_norm;
  o.relative_decrease = prm.relative_decrease;
  o.lambda_init = prm.lambda_init;
  o.monotone = false;  // Gauss–Newton as in the reference: no cost test between steps
  o.final_cost_at_result = prm.final_cost_at_result;
  o.on_iteration = prm.on_iteration;
  return o;
}

/// Optimises T_WC (one Sim3 per keyframe) in place. Invalid arguments throw rayslam::Error. The edges are given by
/// pointer (they may live in any container) or as a vector. `log`, when given, receives the driver's iteration log.
template <class Policy, class Model, class Loss>
DenseBackendResult optimize_dense(const Policy& policy, const DenseBackendParams& prm, const Model& model,
                                  const Loss& loss, const std::vector<DenseKeyframe>& kfs,
                                  const std::vector<const DenseEdge*>& edges, std::vector<lie::Sim3d>& T_WC,
                                  std::vector<IterationStats>* log = nullptr) {
  DenseKeyframeProblem<Policy, Model, Loss> problem(policy, prm, model, loss, kfs, edges, T_WC.size());
  DenseBackendResult res;
  if (problem.empty()) return res;  // one keyframe, everything pinned, or no edges: no-op
  BlockSparseSystem<7> sys;
  problem.structure(sys);
  LinearSolver solver(prm.linear_solver);
  SolveSummary s = minimize(problem, T_WC, sys, solver, dense_solver_options(prm));
  res.status = s.status == Status::max_iterations ? Status::ok : s.status;
  res.iterations = s.iterations;
  res.initial_cost = s.initial_cost;
  res.final_cost = s.final_cost;
  res.used_edges = problem.used_edges();
  res.last_step = std::move(s.last_step);
  if (log) *log = std::move(s.log);
  return res;
}

template <class Policy, class Model, class Loss>
DenseBackendResult optimize_dense(const Policy& policy, const DenseBackendParams& prm, const Model& model,
                                  const Loss& loss, const std::vector<DenseKeyframe>& kfs,
                                  const std::vector<DenseEdge>& edges, std::vector<lie::Sim3d>& T_WC,
                                  std::vector<IterationStats>* log = nullptr) {
  return optimize_dense(policy, prm, model, loss, kfs, detail::pointers(edges), T_WC, log);
}

/// Marginal covariances (7×7 blocks of H⁻¹, tangent order [τ, ω, σ], left perturbation) of the keyframes `which`
/// at the poses T_WC, under the same edges, pinning and window as optimize_dense. Pinned (or windowed-out)
/// keyframes get zero; a singular H throws rayslam::Error.
template <class Policy, class Model, class Loss>
std::vector<Eigen::Matrix<double, 7, 7>> dense_marginal_covariances(
    const Policy& policy, const DenseBackendParams& prm, const Model& model, const Loss& loss,
    const std::vector<DenseKeyframe>& kfs, const std::vector<const DenseEdge*>& edges,
    const std::vector<lie::Sim3d>& T_WC, const std::vector<int>& which) {
  DenseKeyframeProblem<Policy, Model, Loss> problem(policy, prm, model, loss, kfs, edges, T_WC.size());
  for (int k : which) RAYSLAM_CHECK(k >= 0 && k < int(kfs.size()), "dense covariance: keyframe " << k << " out of range");
  if (problem.empty()) return std::vector<Eigen::Matrix<double, 7, 7>>(which.size(), Eigen::Matrix<double, 7, 7>::Zero());
  BlockSparseSystem<7> sys;
  problem.structure(sys);
  problem.linearize(T_WC, sys);
  LinearSolver solver(prm.linear_solver);
  return marginal_covariances<7>(sys, solver, which, "dense covariance");
}

template <class Policy, class Model, class Loss>
std::vector<Eigen::Matrix<double, 7, 7>> dense_marginal_covariances(
    const Policy& policy, const DenseBackendParams& prm, const Model& model, const Loss& loss,
    const std::vector<DenseKeyframe>& kfs, const std::vector<DenseEdge>& edges, const std::vector<lie::Sim3d>& T_WC,
    const std::vector<int>& which) {
  return dense_marginal_covariances(policy, prm, model, loss, kfs, detail::pointers(edges), T_WC, which);
}

}  // namespace solve
}  // namespace rayslam
