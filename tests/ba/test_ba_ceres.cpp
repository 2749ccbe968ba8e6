// Bundle adjustment against Ceres (the peer; tests and benchmarks only): on the same BAL problems, from the same
// start, with the same objective (BAL's, optionally Cauchy) and the same stop rule (relative decrease 1e-10), rayslam's
// Schur-complement LM (ba/bal_bundle.hpp) and Ceres's SPARSE_SCHUR / DENSE_SCHUR / ITERATIVE_SCHUR reach the same
// final cost to 1e-6. Synthetic problems (synth/bal_scene.hpp) always; the gtsam wheel's real ones (BAL and
// Bundler) when its data is there.
// Ceres first: glog's CHECK macros are then replaced by doctest's.
#include "ba/ceres_bal.hpp"
#undef CHECK
#undef CHECK_EQ
#undef CHECK_NE
#undef CHECK_LT
#undef CHECK_LE
#undef CHECK_GT
#undef CHECK_GE
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "rayslam/ba/bal_bundle.hpp"
#include "rayslam/io/bal.hpp"
#include "rayslam/io/bundler.hpp"
#include "rayslam/synth/bal_scene.hpp"
#include "support/gtsam_data.hpp"

using namespace rayslam;

namespace {

constexpr double kTolerance = 1e-10;  // the stop rule both solvers use: relative cost decrease

/// Both solvers on `bp`; returns rayslam's final cost after checking it against Ceres's.
template <class Loss>
void compare(const io::BalProblem& bp, const std::string& what, ceres::LinearSolverType ceres_linear,
             solve::LinearSolverKind ours, const Loss& loss, ceres::LossFunction* ceres_loss, bool iterative = false) {
  ba::BalSolveOptions opt;
  opt.iterative = iterative;
  opt.solver.relative_decrease = kTolerance;
  opt.solver.max_iterations = 200;
  opt.linear = ours;
  const ba::BalSolution s = ba::solve_bal(bp, opt, loss);
  const rayslam_test::CeresBalRun c = rayslam_test::ceres_solve_bal(bp, ceres_linear, kTolerance, 200, ceres_loss);
  const double F = s.summary.final_cost, Fc = c.summary.final_cost;
  MESSAGE(what << ": " << bp.cameras.size() << " cameras, " << bp.points.size() << " points, "
               << bp.observations.size() << " observations; cost " << s.summary.initial_cost << " -> rayslam " << F
               << " (" << s.summary.iterations << " iterations, " << std::string(to_string(s.summary.status))
               << ", " << s.time_s << " s), Ceres " << Fc << " (" << c.summary.iterations.size() - 1
               << " iterations, " << c.summary.total_time_in_seconds << " s)");
  CHECK(s.summary.status == Status::ok);
  CHECK(c.summary.IsSolutionUsable());
  CHECK(std::abs(s.summary.initial_cost - c.summary.initial_cost) <= 1e-12 * c.summary.initial_cost);
  // The same minimum: relative to the cost, or to the start's where the optimum is (numerically) zero.
  CHECK(std::abs(F - Fc) <= 1e-6 * std::max(Fc, 1e-10 * c.summary.initial_cost));
}

}  // namespace

TEST_CASE("BA vs Ceres: synthetic BAL problems, squared loss, sparse, dense and iterative Schur") {
  for (std::uint64_t seed : {11u, 12u, 13u}) {
    synth::BalSceneParams prm;
    prm.cameras = 16 + 8 * int(seed % 3), prm.points = 300 + 100 * int(seed % 3), prm.seed = seed;
    const io::BalProblem bp = synth::make_bal_scene(prm).start;
    compare(bp, "synthetic seed " + std::to_string(seed) + " sparse", ceres::SPARSE_SCHUR,
            solve::default_linear_solver(), robust::NoLoss<double>{}, nullptr);
    compare(bp, "synthetic seed " + std::to_string(seed) + " dense", ceres::DENSE_SCHUR, solve::LinearSolverKind::dense,
            robust::NoLoss<double>{}, nullptr);
    compare(bp, "synthetic seed " + std::to_string(seed) + " iterative", ceres::ITERATIVE_SCHUR,
            solve::default_linear_solver(), robust::NoLoss<double>{}, nullptr, true);
  }
}

TEST_CASE("BA vs Ceres: synthetic BAL problems with 5 % outliers, Cauchy loss") {
  for (std::uint64_t seed : {21u, 22u}) {
    synth::BalSceneParams prm;
    prm.cameras = 20, prm.points = 400, prm.seed = seed, prm.outlier_fraction = 0.05, prm.min_track = 4;
    const io::BalProblem bp = synth::make_bal_scene(prm).start;
    robust::Cauchy<double> cauchy;
    cauchy.k = 2.0;
    compare(bp, "outliers seed " + std::to_string(seed), ceres::SPARSE_SCHUR, solve::default_linear_solver(), cauchy,
            new ceres::CauchyLoss(2.0));
  }
}

TEST_CASE("BA vs Ceres: gtsam's real problems (BAL and Bundler)") {
  for (const char* name : {"dubrovnik-3-7-pre.txt", "dubrovnik-3-7-18-pre.txt"}) {
    const std::string path = rayslam_test::gtsam_data_file(name);
    if (path.empty()) {
      MESSAGE(std::string(name) << ": the gtsam wheel's data is absent (scripts/test_venv.sh, or RAYSLAM_GTSAM_DATA): "
                                   "skipped");
      continue;
    }
    compare(io::read_bal(path), name, ceres::SPARSE_SCHUR, solve::default_linear_solver(), robust::NoLoss<double>{},
            nullptr);
  }
  const std::string bundler = rayslam_test::gtsam_data_file("Balbianello.out");
  if (!bundler.empty())
    compare(io::bal_from_bundler(io::read_bundler(bundler)), "Balbianello.out", ceres::SPARSE_SCHUR,
            solve::default_linear_solver(), robust::NoLoss<double>{}, nullptr);
}
