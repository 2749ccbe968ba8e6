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
#include <cstdio>
#include <string>
#include <type_traits>

#include "rayslam/io/command_line.hpp"
#include "rayslam/io/json.hpp"
#include "rayslam/io/pose_graph_report.hpp"

using namespace rayslam;

int main(int argc, char** argv) {
  try {
    io::PoseGraphRunArgs args;
    io::CommandLine cl("rayslam-pgo",
                       "rayslam-pgo FILE.g2o [--residual geodesic|log|chordal] [--init auto|file|chordal] "
                       "[--solver cholmod|cholmod-simplicial|eigen|dense] [--method auto|gn|lm|dogleg] [--max-iters N] "
                       "[--robust none|huber:K|cauchy:K] [--out FILE.g2o]\n");
    cl.choice("--residual", &args.residual, {"geodesic", "log", "chordal"})
        .choice("--init", &args.init, {"auto", "file", "chordal"})
        .choice("--solver", &args.solver, {"default", "cholmod", "cholmod-simplicial", "eigen", "dense"})
        .choice("--method", &args.method, {"auto", "gn", "lm", "dogleg"})
        .integer("--max-iters", &args.max_iters, 0, 1000000)
        .text("--robust", &args.robust)
        .text("--out", &args.out)
        .positional("input file FILE.g2o", &args.path);
    if (!cl.parse(argc, argv)) return 0;
    const io::PoseGraphReport rep = io::run_pose_graph_file(args, [](const io::PoseGraphReport& r) {
      std::fprintf(stderr, "rayslam-pgo: %d poses, %zu edges, %d information matrices repaired, solver %s\n", r.poses,
                   r.edges, r.repaired_information, solve::to_string(r.linear_solver));
    });
    const auto& r = rep.result;
    for (const auto& s : r.log)
      std::fprintf(stderr, "iter %3d cost %.9e step %.3e lambda %.2e %s solve %.1f ms linearize %.1f ms\n",
                   s.iteration, s.cost, s.step, s.lambda, s.accepted ? "ok" : "rejected", 1e3 * s.solve_s,
                   1e3 * s.linearize_s);
    if (r.status != Status::ok)
      std::fprintf(stderr, "rayslam-pgo: the solver stopped with status %s after %d accepted steps\n",
                   to_string(r.status), r.iterations);
    io::JsonObject out_json;
    rep.for_each_field([&](const char* name, const auto& value) {
      if constexpr (std::is_same<std::decay_t<decltype(value)>, double>::value) {
        if (std::string(name) == "time_s") {
          out_json.fixed(name, value, 6);
          return;
        }
      }
      out_json.add(name, value);
    });
    std::printf("%s\n", out_json.str().c_str());
    return r.status == Status::ok ? 0 : 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "rayslam-pgo: %s\n", e.what());
    std::printf("%s\n", io::JsonObject().add("status", "error").add("error", e.what()).str().c_str());
    return 1;
  }
}
