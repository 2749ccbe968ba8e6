// rayslam-pgo — optimise a g2o SE(3) pose graph.
// rayslam-pgo FILE.g2o [--residual geodesic|log|chordal] [--init file|chordal] [--solver cholmod|cholmod-simplicial|
//             eigen|dense] [--method gn|lm] [--max-iters N] [--robust none|huber:K|cauchy:K] [--out FILE.g2o]
// Progress on stderr; the last line of stdout is one JSON object with poses, edges, iterations, initial_sesync,
// final_sesync, final_chi2, time_s, status.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>

#include "rayslam/graph/chordal_init.hpp"
#include "rayslam/graph/pose_graph.hpp"
#include "rayslam/io/g2o.hpp"
#include "rayslam/solve/pose_graph_solver.hpp"

using namespace rayslam;

namespace {

template <class Model, class Loss>
solve::PoseGraphResult<> run(const graph::PoseGraph& g, const std::vector<lie::SE3d>& init,
                           const solve::PoseGraphOptions& opt, const Loss& loss) {
  solve::PoseGraphSolver<Model, Loss> s(g, opt, Model{}, loss);
  return s.solve(init);
}

/// The loss named by --robust: none, huber:K or cauchy:K (on each edge's whitened block).
template <class Model>
solve::PoseGraphResult<> run_with_loss(const graph::PoseGraph& g, const std::vector<lie::SE3d>& init,
                                     const solve::PoseGraphOptions& opt, const std::string& loss) {
  auto scale = [&](std::size_t skip) {
    const double k = std::stod(loss.substr(skip));
    RAYSLAM_CHECK(k > 0 && std::isfinite(k), "--robust: the scale must be positive and finite, not " << k);
    return k;
  };
  if (loss == "none") return run<Model>(g, init, opt, robust::NoLoss<double>{});
  if (loss.rfind("huber:", 0) == 0) return run<Model>(g, init, opt, robust::Huber<double>{scale(6)});
  if (loss.rfind("cauchy:", 0) == 0) return run<Model>(g, init, opt, robust::Cauchy<double>{scale(7)});
  throw Error("--robust must be none, huber:K or cauchy:K");
}

}  // namespace

int main(int argc, char** argv) {
  try {
    std::string file, residual = "geodesic", init = "file", solver = "default", method = "gn", robust = "none", out;
    int max_iters = 100;
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      auto value = [&]() -> std::string {
        RAYSLAM_CHECK(i + 1 < argc, a << " needs a value");
        return argv[++i];
      };
      if (a == "--residual") residual = value();
      else if (a == "--init") init = value();
      else if (a == "--solver") solver = value();
      else if (a == "--method") method = value();
      else if (a == "--max-iters") max_iters = std::stoi(value());
      else if (a == "--robust") robust = value();
      else if (a == "--out") out = value();
      else if (a == "--help" || a == "-h") {
        std::printf("rayslam-pgo FILE.g2o [--residual geodesic|log|chordal] [--init file|chordal] "
                    "[--solver cholmod|cholmod-simplicial|eigen|dense] [--method gn|lm] [--max-iters N] "
                    "[--robust none|huber:K|cauchy:K] [--out FILE.g2o]\n");
        return 0;
      } else if (!a.empty() && a[0] == '-') {
        throw Error("unknown option '" + a + "' (try --help)");
      } else {
        RAYSLAM_CHECK(file.empty(), "more than one input file given");
        file = a;
      }
    }
    RAYSLAM_CHECK(!file.empty(), "no input file (try --help)");
    solve::PoseGraphOptions opt;
    opt.max_iterations = max_iters;
    if (method == "lm") opt.method = solve::Method::levenberg_marquardt;
    else RAYSLAM_CHECK(method == "gn", "--method must be gn or lm");
    if (solver == "cholmod") opt.linear_solver = solve::LinearSolverKind::cholmod_supernodal;
    else if (solver == "cholmod-simplicial") opt.linear_solver = solve::LinearSolverKind::cholmod_simplicial;
    else if (solver == "eigen") opt.linear_solver = solve::LinearSolverKind::eigen_ldlt;
    else if (solver == "dense") opt.linear_solver = solve::LinearSolverKind::dense;
    else RAYSLAM_CHECK(solver == "default", "--solver must be cholmod, cholmod-simplicial, eigen or dense");

    const auto file_graph = io::read_g2o(file);
    const graph::PoseGraph g = io::to_pose_graph(file_graph);
    std::fprintf(stderr, "rayslam-pgo: %d poses, %zu edges, %d information matrices repaired, solver %s\n",
                 g.num_poses(), g.edges.size(), g.num_repaired, solve::to_string(opt.linear_solver));
    const auto t0 = std::chrono::steady_clock::now();
    std::vector<lie::SE3d> start = g.initial;
    if (init == "chordal") start = graph::chordal_initialization(g);
    else RAYSLAM_CHECK(init == "file", "--init must be file or chordal");
    const double initial_sesync = graph::sesync_objective(g, start);
    solve::PoseGraphResult<> r;
    if (residual == "geodesic") r = run_with_loss<residual::G2oError>(g, start, opt, robust);
    else if (residual == "log") r = run_with_loss<residual::LogError>(g, start, opt, robust);
    else if (residual == "chordal") r = run_with_loss<residual::Chordal>(g, start, opt, robust);
    else throw Error("--residual must be geodesic, log or chordal");
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    for (const auto& s : r.log)
      std::fprintf(stderr, "iter %3d cost %.9e step %.3e lambda %.2e %s solve %.1f ms linearize %.1f ms\n",
                   s.iteration, s.cost, s.step, s.lambda, s.accepted ? "ok" : "rejected", 1e3 * s.solve_s,
                   1e3 * s.linearize_s);
    if (!out.empty()) {
      std::ofstream f(out);
      RAYSLAM_CHECK(f.good(), "cannot write '" << out << "'");
      io::write_g2o(f, file_graph, r.poses);
    }
    std::printf("{\"poses\": %d, \"edges\": %zu, \"residual\": \"%s\", \"init\": \"%s\", \"method\": \"%s\", "
                "\"iterations\": %d, \"initial_sesync\": %.9g, \"final_sesync\": %.9g, \"final_chi2\": %.9g, "
                "\"final_cost\": %.9g, \"time_s\": %.6f, \"status\": \"%s\"}\n",
                g.num_poses(), g.edges.size(), residual.c_str(), init.c_str(), method.c_str(), r.iterations,
                initial_sesync, graph::sesync_objective(g, r.poses), graph::g2o_chi2(g, r.poses), r.final_cost, secs,
                to_string(r.status));
    return r.status == Status::ok ? 0 : 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "rayslam-pgo: %s\n", e.what());
    return 1;
  }
}
