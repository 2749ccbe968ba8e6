#pragma once
/// \file pose_graph_report.hpp
/// One g2o pose-graph run as rayslam-pgo and the Python `rayslam.pgo` make it: read the file, solve with the names
/// given (solve/pose_graph_by_name.hpp), time the solve, write --out atomically when named, and report the result's
/// fields in one order for both front ends (the program's JSON line, the Python dict).
#include <chrono>
#include <string>
#include <vector>

#include "rayslam/graph/pose_graph.hpp"
#include "rayslam/io/g2o.hpp"
#include "rayslam/solve/pose_graph_by_name.hpp"

namespace rayslam {
namespace io {

/// What a run is asked for (rayslam-pgo's options).
struct PoseGraphRunArgs {
  std::string path, residual = "geodesic", init = "auto", solver = "default", method = "auto", robust = "none", out;
  int max_iters = 100;
};

/// The run's outcome: the graph's size, the solver's result and its objectives, the solve's wall time.
struct PoseGraphReport {
  PoseGraphRunArgs args;
  int poses = 0, repaired_information = 0;
  std::size_t edges = 0;
  solve::PoseGraphResult<> result;
  solve::LinearSolverKind linear_solver = solve::default_linear_solver();
  double initial_sesync = 0.0, final_sesync = 0.0, final_chi2 = 0.0, time_s = 0.0;

  /// fn(name, value) for every reported field, in the JSON's order (value: int, std::size_t, double or std::string;
  /// time_s is named "time_s").
  template <class Fn>
  void for_each_field(Fn&& fn) const {
    fn("poses", poses);
    fn("edges", edges);
    fn("repaired_information", repaired_information);
    fn("residual", args.residual);
    fn("init", args.init);
    fn("method", args.method);
    fn("iterations", result.iterations);
    fn("runs", result.runs);
    fn("start", std::string(solve::to_string(result.start)));
    fn("initial_sesync", initial_sesync);
    fn("final_sesync", final_sesync);
    fn("final_chi2", final_chi2);
    fn("final_cost", result.final_cost);
    fn("time_s", time_s);
    fn("status", std::string(to_string(result.status)));
  }
};

/// Checks the names before the file is read (an unknown name throws rayslam::Error), then runs. `on_read(report)`
/// is called once the graph is read, before the solve (rayslam-pgo prints the graph's size there).
template <class OnRead>
PoseGraphReport run_pose_graph_file(const PoseGraphRunArgs& args, OnRead&& on_read) {
  RAYSLAM_CHECK(args.max_iters >= 0, "pgo: max_iters must be non-negative, not " << args.max_iters);
  const solve::InitialEstimate start = solve::initial_estimate_from_string(args.init);
  solve::PoseGraphOptions opt;
  opt.max_iterations = args.max_iters;
  solve::set_pose_graph_names(opt, args.method, args.solver);
  io::parse_loss(args.robust, "--robust");
  PoseGraphReport rep;
  rep.args = args;
  rep.linear_solver = opt.linear_solver;
  const auto file_graph = read_g2o(args.path);
  const graph::PoseGraph g = to_pose_graph(file_graph);
  rep.poses = g.num_poses();
  rep.edges = g.edges.size();
  rep.repaired_information = g.num_repaired;
  on_read(rep);
  const auto t0 = std::chrono::steady_clock::now();
  rep.result = solve::solve_pose_graph_by_name(g, start, opt, args.residual, args.robust);
  rep.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  rep.initial_sesync = graph::sesync_objective(g, rep.result.start_poses);
  rep.final_sesync = graph::sesync_objective(g, rep.result.poses);
  rep.final_chi2 = graph::g2o_chi2(g, rep.result.poses);
  if (!args.out.empty()) write_g2o(args.out, file_graph, rep.result.poses);
  return rep;
}

inline PoseGraphReport run_pose_graph_file(const PoseGraphRunArgs& args) {
  return run_pose_graph_file(args, [](const PoseGraphReport&) {});
}

}  // namespace io
}  // namespace rayslam
