// rayslam-ba — bundle adjustment of a BAL problem or a Bundler bundle file.
// rayslam-ba FILE|synthetic:CAMERAS:POINTS[:SEED] [--format bal|bundler] [--loss none|huber:K|cauchy:K] [--solver cholmod|cholmod-simplicial|eigen|
//            dense|pcg] [--max-iters N] [--tolerance T] [--threads N] [--fixed-intrinsics] [--out FILE]
//            [--save-input FILE]
// --threads N evaluates the observations and sums the Schur system on N threads (exec::par: the same numbers as one
// thread, bit for bit); the reduced camera system is factorised as with one.
// synthetic:C:P[:S] solves a generated problem (synth/bal_scene.hpp: a ring of C cameras in a furnished room, P
// landmarks, 0.5 px noise, the start perturbed) instead of a file.
// Every camera (pose, f, k1, k2) and point is free, as in Ceres's BAL example; cameras without observations and
// points seen by fewer than two cameras are pinned. Progress on stderr; the last line of stdout is one JSON object:
// cameras, points, observations, iterations, initial_cost, final_cost, time_s, status (also when the run fails:
// status "error" and the message). --out writes the solved problem in the input's format, atomically; only the file
// named there is written (naming the input itself replaces it). --save-input writes the problem as read or generated,
// in BAL form, before solving (a synthetic problem for another solver).
// Exit codes: 0 converged; 1 bad arguments, unreadable input or an output that could not be written; 2 the solver
// did not converge (status stalled, max_iterations, singular, diverged or invalid_input; --out is still written).
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "rayslam/ba/bal_bundle.hpp"
#include "rayslam/exec/policy.hpp"
#include "rayslam/io/bal.hpp"
#include "rayslam/io/bundler.hpp"
#include "rayslam/io/command_line.hpp"
#include "rayslam/io/json.hpp"
#include "rayslam/synth/bal_scene.hpp"

using namespace rayslam;

namespace {

/// synthetic:C:P[:S] → the generated problem's start.
io::BalProblem synthetic_problem(const std::string& spec) {
  std::vector<std::string> f;
  for (std::size_t a = 0, b; a <= spec.size(); a = b + 1) {
    b = spec.find(':', a);
    if (b == std::string::npos) b = spec.size();
    f.push_back(spec.substr(a, b - a));
  }
  RAYSLAM_CHECK(f.size() == 3 || f.size() == 4, "input " << io::quoted(spec) << " is not synthetic:CAMERAS:POINTS[:SEED]");
  synth::BalSceneParams prm;
  const double c = io::parse_real(f[1], "synthetic cameras"), p = io::parse_real(f[2], "synthetic points");
  RAYSLAM_CHECK(c == std::floor(c) && c >= 2 && c <= 1e5 && p == std::floor(p) && p >= 1 && p <= 1e7,
                "input " << io::quoted(spec) << ": 2 to 100000 cameras and 1 to 10^7 points");
  prm.cameras = int(c), prm.points = int(p);
  if (f.size() == 4) {
    const double s = io::parse_real(f[3], "synthetic seed");
    RAYSLAM_CHECK(s == std::floor(s) && s >= 0 && s < 9e15, "input " << io::quoted(spec) << ": the seed");
    prm.seed = std::uint64_t(s);
  }
  return synth::make_bal_scene(prm).start;
}

template <class Policy>
ba::BalSolution solve_with_loss(const io::BalProblem& bp, const ba::BalSolveOptions& opt, const io::LossSpec& l,
                                const Policy& policy) {
  if (l.kind == "huber") return ba::solve_bal(bp, opt, robust::Huber<double>{l.scale}, policy);
  if (l.kind == "cauchy") return ba::solve_bal(bp, opt, robust::Cauchy<double>{l.scale}, policy);
  return ba::solve_bal(bp, opt, robust::NoLoss<double>{}, policy);
}

}  // namespace

int main(int argc, char** argv) {
  try {
    std::string file, format = "bal", loss = "none", solver = "default", out, save_input;
    int max_iters = 100, threads = 1;
    double tolerance = 1e-6;
    bool fixed_intrinsics = false;
    io::CommandLine cl("rayslam-ba",
                       "rayslam-ba FILE [--format bal|bundler] [--loss none|huber:K|cauchy:K] "
                       "[--solver cholmod|cholmod-simplicial|eigen|dense|pcg] [--max-iters N] [--tolerance T] "
                       "[--threads N] [--fixed-intrinsics] [--out FILE] [--save-input FILE]\n");
    cl.choice("--format", &format, {"bal", "bundler"})
        .text("--loss", &loss)
        .choice("--solver", &solver, {"default", "cholmod", "cholmod-simplicial", "eigen", "dense", "pcg"})
        .integer("--max-iters", &max_iters, 0, 1000000)
        .real("--tolerance", &tolerance, 0.0, 1.0)
        .integer("--threads", &threads, 1, 1024)
        .flag("--fixed-intrinsics", &fixed_intrinsics)
        .text("--out", &out)
        .text("--save-input", &save_input)
        .positional("input file", &file);
    if (!cl.parse(argc, argv)) return 0;
    const io::LossSpec l = io::parse_loss(loss, "--loss");  // checked before the input is read
    ba::BalSolveOptions opt;
    opt.solver.max_iterations = max_iters;
    opt.solver.relative_decrease = tolerance;
    opt.optimize_intrinsics = !fixed_intrinsics;
    if (solver == "cholmod") opt.linear = solve::LinearSolverKind::cholmod_supernodal;
    else if (solver == "cholmod-simplicial") opt.linear = solve::LinearSolverKind::cholmod_simplicial;
    else if (solver == "eigen") opt.linear = solve::LinearSolverKind::eigen_ldlt;
    else if (solver == "dense") opt.linear = solve::LinearSolverKind::dense;
    else if (solver == "pcg") opt.iterative = true;

    io::BundlerFile bundler;
    io::BalProblem bp;
    const bool synthetic = file.rfind("synthetic:", 0) == 0;
    RAYSLAM_CHECK(!(synthetic && format == "bundler"), "a synthetic problem is BAL (--format bal)");
    if (synthetic) {
      bp = synthetic_problem(file);
    } else if (format == "bundler") {
      bundler = io::read_bundler(file);
      bp = io::bal_from_bundler(bundler);
    } else {
      bp = io::read_bal(file);
    }
    if (!save_input.empty()) io::write_bal(save_input, bp);
    std::fprintf(stderr, "rayslam-ba: %zu cameras, %zu points, %zu observations, loss %s, solver %s\n",
                 bp.cameras.size(), bp.points.size(), bp.observations.size(), loss.c_str(),
                 opt.iterative ? "pcg (implicit Schur, block Jacobi)" : solve::to_string(opt.linear));
    std::unique_ptr<exec::ThreadPool> pool;
    if (threads > 1) pool = std::make_unique<exec::ThreadPool>(threads);
    const ba::BalSolution s = pool ? solve_with_loss(bp, opt, l, exec::Par(*pool)) : solve_with_loss(bp, opt, l, exec::seq);
    for (const auto& it : s.summary.log)
      std::fprintf(stderr, "iter %3d cost %.9e step %.3e lambda %.2e %s solve %.1f ms linearize %.1f ms\n",
                   it.iteration, it.cost, it.step, it.lambda, it.accepted ? "ok" : "rejected", 1e3 * it.solve_s,
                   1e3 * it.linearize_s);
    if (s.pinned_cameras || s.pinned_points)
      std::fprintf(stderr, "rayslam-ba: pinned %d cameras without observations and %d points seen once\n",
                   s.pinned_cameras, s.pinned_points);
    if (s.summary.status != Status::ok)
      std::fprintf(stderr, "rayslam-ba: the solver stopped with status %s after %d accepted steps\n",
                   to_string(s.summary.status), s.summary.iterations);
    if (!out.empty()) {
      if (format == "bundler") {
        io::update_bundler(bundler, s.problem);
        io::write_bundler(out, bundler);
      } else {
        io::write_bal(out, s.problem);
      }
    }
    io::JsonObject j;
    j.add("cameras", bp.cameras.size())
        .add("points", bp.points.size())
        .add("observations", bp.observations.size())
        .add("pinned_cameras", s.pinned_cameras)
        .add("pinned_points", s.pinned_points)
        .add("loss", loss)
        .add("solver", solver)
        .add("threads", threads)
        .add("iterations", s.summary.iterations)
        .add("initial_cost", s.summary.initial_cost)
        .add("final_cost", s.summary.final_cost)
        .fixed("time_s", s.time_s, 6)
        .add("status", to_string(s.summary.status));
    std::printf("%s\n", j.str().c_str());
    return s.summary.status == Status::ok ? 0 : 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "rayslam-ba: %s\n", e.what());
    std::printf("%s\n", io::JsonObject().add("status", "error").add("error", e.what()).str().c_str());
    return 1;
  }
}
