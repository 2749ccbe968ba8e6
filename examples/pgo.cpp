// rayslam-pgo — optimise a g2o SE(3) pose graph.
// rayslam-pgo FILE.g2o [--residual geodesic|log|chordal] [--init auto|file|chordal] [--solver cholmod|
//             cholmod-simplicial|eigen|dense] [--method auto|gn|lm|dogleg] [--max-iters N]
//             [--robust none|huber:K|cauchy:K] [--out FILE.g2o]
// --init auto (the default): the chordal initialisation, Gauss–Newton while its steps succeed, dog-leg from the first
// that fails (solve/pose_graph_solver.hpp); "start" in the JSON says which start the result came from.
// Progress on stderr; the last line of stdout is one JSON object with poses, edges, iterations, runs, start,
// initial_sesync (at that start), final_sesync, final_chi2, time_s, status (also when the run fails: status "error"
// and the message).
// Exit codes: 0 converged; 1 bad arguments, unreadable input or an output that could not be written; 2 the solver
// did not converge (status stalled, max_iterations, singular, diverged or invalid_input; --out is still written).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>

#include "rayslam/graph/pose_graph.hpp"
#include "rayslam/io/command_line.hpp"
#include "rayslam/io/g2o.hpp"
#include "rayslam/io/json.hpp"
#include "rayslam/solve/pose_graph_by_name.hpp"

using namespace rayslam;

int main(int argc, char** argv) {
  try {
    std::string file, residual = "geodesic", init = "auto", solver = "default", method = "auto", robust = "none", out;
    int max_iters = 100;
    io::CommandLine cl("rayslam-pgo",
                       "rayslam-pgo FILE.g2o [--residual geodesic|log|chordal] [--init auto|file|chordal] "
                       "[--solver cholmod|cholmod-simplicial|eigen|dense] [--method auto|gn|lm|dogleg] [--max-iters N] "
                       "[--robust none|huber:K|cauchy:K] [--out FILE.g2o]\n");
    cl.choice("--residual", &residual, {"geodesic", "log", "chordal"})
        .choice("--init", &init, {"auto", "file", "chordal"})
        .choice("--solver", &solver, {"default", "cholmod", "cholmod-simplicial", "eigen", "dense"})
        .choice("--method", &method, {"auto", "gn", "lm", "dogleg"})
        .integer("--max-iters", &max_iters, 0, 1000000)
        .text("--robust", &robust)
        .text("--out", &out)
        .positional("input file FILE.g2o", &file);
    if (!cl.parse(argc, argv)) return 0;
    io::parse_loss(robust, "--robust");  // checked before the input is read
    solve::PoseGraphOptions opt;
    opt.max_iterations = max_iters;
    solve::set_pose_graph_names(opt, method, solver);

    const auto file_graph = io::read_g2o(file);
    const graph::PoseGraph g = io::to_pose_graph(file_graph);
    std::fprintf(stderr, "rayslam-pgo: %d poses, %zu edges, %d information matrices repaired, solver %s\n",
                 g.num_poses(), g.edges.size(), g.num_repaired, solve::to_string(opt.linear_solver));
    const auto t0 = std::chrono::steady_clock::now();
    solve::PoseGraphResult<> r =
        solve::solve_pose_graph_by_name(g, solve::initial_estimate_from_string(init), opt, residual, robust);
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    for (const auto& s : r.log)
      std::fprintf(stderr, "iter %3d cost %.9e step %.3e lambda %.2e %s solve %.1f ms linearize %.1f ms\n",
                   s.iteration, s.cost, s.step, s.lambda, s.accepted ? "ok" : "rejected", 1e3 * s.solve_s,
                   1e3 * s.linearize_s);
    if (r.status != Status::ok)
      std::fprintf(stderr, "rayslam-pgo: the solver stopped with status %s after %d accepted steps\n",
                   to_string(r.status), r.iterations);
    if (!out.empty()) io::write_g2o(out, file_graph, r.poses);
    io::JsonObject out_json;
    out_json.add("poses", g.num_poses())
        .add("edges", g.edges.size())
        .add("repaired_information", g.num_repaired)
        .add("residual", residual)
        .add("init", init)
        .add("method", method)
        .add("iterations", r.iterations)
        .add("runs", r.runs)
        .add("start", solve::to_string(r.start))
        .add("initial_sesync", graph::sesync_objective(g, r.start_poses))
        .add("final_sesync", graph::sesync_objective(g, r.poses))
        .add("final_chi2", graph::g2o_chi2(g, r.poses))
        .add("final_cost", r.final_cost)
        .fixed("time_s", secs, 6)
        .add("status", to_string(r.status));
    std::printf("%s\n", out_json.str().c_str());
    return r.status == Status::ok ? 0 : 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "rayslam-pgo: %s\n", e.what());
    std::printf("%s\n", io::JsonObject().add("status", "error").add("error", e.what()).str().c_str());
    return 1;
  }
}
