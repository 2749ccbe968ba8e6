#pragma once
/// \file pose_graph_by_name.hpp
/// The SE(3) pose-graph solver chosen by the names rayslam-pgo and the Python `rayslam.pgo` take: the residual
/// ("geodesic" = g2o's error, "log", "chordal"), the robust loss ("none", "huber:K", "cauchy:K" on each edge's
/// whitened block), the method ("auto", "gn", "lm", "dogleg") and the linear solver ("default", "cholmod",
/// "cholmod-simplicial", "eigen", "dense"). An unknown name throws rayslam::Error.
#include <string>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/graph/pose_graph.hpp"
#include "rayslam/io/command_line.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/solve/pose_graph_solver.hpp"

namespace rayslam {
namespace solve {

namespace detail {
// Start: the initial poses (std::vector<lie::SE3d>) or an InitialEstimate.
template <class Model, class Loss, class Start>
PoseGraphResult<> solve_pose_graph_with(const graph::PoseGraph& g, const Start& start, const PoseGraphOptions& opt,
                                        const Loss& loss) {
  PoseGraphSolver<Model, Loss> s(g, opt, Model{}, loss);
  return s.solve(start);
}

template <class Model, class Start>
PoseGraphResult<> solve_pose_graph_with_loss(const graph::PoseGraph& g, const Start& start,
                                             const PoseGraphOptions& opt, const std::string& loss) {
  const io::LossSpec l = io::parse_loss(loss, "robust loss");
  if (l.kind == "huber") return solve_pose_graph_with<Model>(g, start, opt, robust::Huber<double>{l.scale});
  if (l.kind == "cauchy") return solve_pose_graph_with<Model>(g, start, opt, robust::Cauchy<double>{l.scale});
  return solve_pose_graph_with<Model>(g, start, opt, robust::NoLoss<double>{});
}
}  // namespace detail

/// Sets opt.method and opt.linear_solver from their names.
inline void set_pose_graph_names(PoseGraphOptions& opt, const std::string& method, const std::string& solver) {
  RAYSLAM_CHECK(method == "auto" || method == "gn" || method == "lm" || method == "dogleg",
                "pose graph: method must be auto, gn, lm or dogleg, not '" << method << "'");
  opt.method = method == "lm"       ? Method::levenberg_marquardt
               : method == "gn"     ? Method::gauss_newton
               : method == "dogleg" ? Method::dogleg
                                    : Method::automatic;
  if (solver == "cholmod") opt.linear_solver = LinearSolverKind::cholmod_supernodal;
  else if (solver == "cholmod-simplicial") opt.linear_solver = LinearSolverKind::cholmod_simplicial;
  else if (solver == "eigen") opt.linear_solver = LinearSolverKind::eigen_ldlt;
  else if (solver == "dense") opt.linear_solver = LinearSolverKind::dense;
  else
    RAYSLAM_CHECK(solver == "default", "pose graph: solver must be default, cholmod, cholmod-simplicial, eigen or dense, "
                                       "not '" << solver << "'");
}

/// Solves g from `start` — the initial poses, or an InitialEstimate (pose_graph_solver.hpp) — with the residual and
/// loss named.
template <class Start>
PoseGraphResult<> solve_pose_graph_by_name(const graph::PoseGraph& g, const Start& start, const PoseGraphOptions& opt,
                                           const std::string& residual, const std::string& loss) {
  if (residual == "geodesic") return detail::solve_pose_graph_with_loss<residual::G2oError>(g, start, opt, loss);
  if (residual == "log") return detail::solve_pose_graph_with_loss<residual::LogError>(g, start, opt, loss);
  RAYSLAM_CHECK(residual == "chordal", "pose graph: residual must be geodesic, log or chordal, not '" << residual << "'");
  return detail::solve_pose_graph_with_loss<residual::Chordal>(g, start, opt, loss);
}

}  // namespace solve
}  // namespace rayslam
