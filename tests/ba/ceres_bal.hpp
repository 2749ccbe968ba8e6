#pragma once
/// Ceres solving a BAL problem the way its BAL example does (a test and benchmark peer, never a library dependency):
/// per observation the residual of BAL's camera (angle-axis R, t, f, k₁, k₂; looks down −z), automatic
/// derivatives, every camera and point free, the Schur ordering (points first), and the stop rule given.
#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <vector>

#include "rayslam/io/bal.hpp"

namespace rayslam_test {

struct BalReprojection {
  double u, v;
  template <class T>
  bool operator()(const T* cam, const T* X, T* r) const {
    T P[3];
    ceres::AngleAxisRotatePoint(cam, X, P);
    for (int k = 0; k < 3; ++k) P[k] += cam[3 + k];
    const T px = -P[0] / P[2], py = -P[1] / P[2];
    const T r2 = px * px + py * py;
    const T d = T(1) + r2 * (cam[7] + cam[8] * r2);
    r[0] = cam[6] * d * px - T(u);
    r[1] = cam[6] * d * py - T(v);
    return true;
  }
};

struct CeresBalRun {
  ceres::Solver::Summary summary;
  rayslam::io::BalProblem solved;
};

/// `loss`: nullptr (squared), or a ceres::LossFunction owned by the problem.
inline CeresBalRun ceres_solve_bal(const rayslam::io::BalProblem& bp, ceres::LinearSolverType linear,
                                   double function_tolerance, int max_iterations, ceres::LossFunction* loss = nullptr,
                                   ceres::PreconditionerType preconditioner = ceres::SCHUR_JACOBI) {
  std::vector<double> cams(bp.cameras.size() * 9), pts(bp.points.size() * 3);
  for (std::size_t i = 0; i < bp.cameras.size(); ++i) {
    const auto& c = bp.cameras[i];
    for (int k = 0; k < 3; ++k) cams[9 * i + k] = c.rotation[k], cams[9 * i + 3 + k] = c.translation[k];
    cams[9 * i + 6] = c.f, cams[9 * i + 7] = c.k1, cams[9 * i + 8] = c.k2;
  }
  for (std::size_t i = 0; i < bp.points.size(); ++i)
    for (int k = 0; k < 3; ++k) pts[3 * i + k] = bp.points[i][k];
  ceres::Problem::Options po;
  ceres::Problem problem(po);
  for (const auto& o : bp.observations)
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<BalReprojection, 2, 9, 3>(
                                 new BalReprojection{o.uv.x(), o.uv.y()}),
                             loss, &cams[9 * std::size_t(o.camera)], &pts[3 * std::size_t(o.point)]);
  ceres::Solver::Options so;
  so.linear_solver_type = linear;
  so.preconditioner_type = preconditioner;
  so.num_threads = 1;
  so.max_num_iterations = max_iterations;
  so.function_tolerance = function_tolerance;
  so.gradient_tolerance = 0;
  so.parameter_tolerance = 0;
  so.minimizer_progress_to_stdout = false;
  so.logging_type = ceres::SILENT;
  // Points first in the elimination (what the Schur solvers need; Ceres would also find it itself).
  auto* ordering = new ceres::ParameterBlockOrdering;
  for (std::size_t i = 0; i < bp.points.size(); ++i) ordering->AddElementToGroup(&pts[3 * i], 0);
  for (std::size_t i = 0; i < bp.cameras.size(); ++i) ordering->AddElementToGroup(&cams[9 * i], 1);
  so.linear_solver_ordering.reset(ordering);
  CeresBalRun run;
  ceres::Solve(so, &problem, &run.summary);
  run.solved = bp;
  for (std::size_t i = 0; i < bp.cameras.size(); ++i) {
    auto& c = run.solved.cameras[i];
    for (int k = 0; k < 3; ++k) c.rotation[k] = cams[9 * i + k], c.translation[k] = cams[9 * i + 3 + k];
    c.f = cams[9 * i + 6], c.k1 = cams[9 * i + 7], c.k2 = cams[9 * i + 8];
  }
  for (std::size_t i = 0; i < bp.points.size(); ++i)
    for (int k = 0; k < 3; ++k) run.solved.points[i][k] = pts[3 * i + k];
  return run;
}

}  // namespace rayslam_test
