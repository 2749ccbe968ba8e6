// Bundle adjustment on the Schur system (ba/bundle_problem.hpp with solve/schur_solver.hpp, the one driver):
// noise-free problems solved exactly from perturbed starts, noisy ones to a cost no higher than the truth's, and the
// Jacobians against central differences (1000 seeded trials per property).
#include <doctest/doctest.h>

#include <algorithm>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "rayslam/ba/bundle_problem.hpp"
#include "rayslam/camera/pinhole.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/solve/nonlinear_solver.hpp"
#include "rayslam/solve/schur_solver.hpp"
#include "support/property.hpp"

using namespace rayslam;
using rayslam_test::check_property;
using rayslam_test::Trial;
using Cam = camera::Pinhole<double>;

namespace {

struct Scene {
  ba::BundleState truth, start;
  std::vector<ba::Observation> obs;
  std::vector<bool> fixed_cameras, fixed_points;
};

/// C cameras along a sideways path looking at P points 3-8 m ahead; every point seen by every camera that sees it
/// inside the image; the first two cameras pinned (the gauge, scale included); the start perturbed.
Scene make_scene(std::mt19937_64& rng, int C, int P, double noise_px) {
  std::uniform_real_distribution<double> u(-1, 1), depth(3, 8);
  std::normal_distribution<double> g(0, 1);
  const Cam cam = Cam::make(500, 500, 320, 240, 640, 480);
  Scene s;
  for (int c = 0; c < C; ++c) {
    const lie::SE3d T_WC(lie::SO3d::exp(0.05 * Eigen::Vector3d(u(rng), u(rng), u(rng))),
                         Eigen::Vector3d(0.3 * c + 0.05 * u(rng), 0.05 * u(rng), 0.05 * u(rng)));
    s.truth.T_CW.push_back(T_WC.inverse());
  }
  for (int p = 0; p < P; ++p) s.truth.X.push_back(Eigen::Vector3d(2 * u(rng) + 0.15 * C, 1.5 * u(rng), depth(rng)));
  for (int c = 0; c < C; ++c)
    for (int p = 0; p < P; ++p) {
      const Eigen::Vector3d Pc = s.truth.T_CW[std::size_t(c)].act(s.truth.X[std::size_t(p)]);
      if (!cam.valid_point(Pc)) continue;
      const Eigen::Vector2d uv = cam.project(Pc);
      if (uv.x() < 0 || uv.y() < 0 || uv.x() > 639 || uv.y() > 479) continue;
      s.obs.push_back({c, p, uv + noise_px * Eigen::Vector2d(g(rng), g(rng)), 1.0});
    }
  s.fixed_cameras.assign(std::size_t(C), false);
  s.fixed_cameras[0] = s.fixed_cameras[1] = true;
  s.fixed_points.assign(std::size_t(P), false);
  s.start = s.truth;
  for (int c = 2; c < C; ++c) {
    Eigen::Matrix<double, 6, 1> d;
    for (int k = 0; k < 6; ++k) d[k] = 0.02 * g(rng);
    s.start.T_CW[std::size_t(c)] = lie::SE3d::exp(d) * s.start.T_CW[std::size_t(c)];
  }
  for (auto& X : s.start.X) X += 0.05 * Eigen::Vector3d(g(rng), g(rng), g(rng));
  return s;
}

double state_error(const ba::BundleState& a, const ba::BundleState& b) {
  double e = 0;
  for (std::size_t c = 0; c < a.T_CW.size(); ++c) e = std::max(e, (a.T_CW[c].inverse() * b.T_CW[c]).log().norm());
  for (std::size_t p = 0; p < a.X.size(); ++p) e = std::max(e, (a.X[p] - b.X[p]).norm());
  return e;
}

}  // namespace

TEST_CASE("Bundle adjustment: noise-free problems are solved exactly from perturbed starts") {
  check_property("ba exact", 1000, [](std::mt19937_64& rng, int) {
    const int C = std::uniform_int_distribution<int>(3, 6)(rng), P = std::uniform_int_distribution<int>(20, 60)(rng);
    Scene s = make_scene(rng, C, P, 0.0);
    const Cam cam = Cam::make(500, 500, 320, 240, 640, 480);
    ba::BundleProblem<Cam, robust::NoLoss<double>> problem(std::vector<Cam>(std::size_t(C), cam), s.obs,
                                                           s.fixed_cameras, s.fixed_points, {});
    solve::SchurSystem<6> sys;
    problem.structure(sys);
    solve::SchurSolver<6> solver;
    solve::SolverOptions opt;
    opt.method = solve::Method::levenberg_marquardt;
    opt.absolute_cost = 1e-24;
    ba::BundleState x = s.start;
    const solve::SolveSummary r = solve::minimize(problem, x, sys, solver, opt);
    // A point seen by no camera keeps its start (no information); the check covers points seen twice or more.
    std::vector<int> seen(std::size_t(P), 0);
    for (const auto& o : s.obs) ++seen[std::size_t(o.point)];
    for (int p = 0; p < P; ++p)
      if (seen[std::size_t(p)] < 2) x.X[std::size_t(p)] = s.truth.X[std::size_t(p)];
    return Trial{state_error(x, s.truth), 1e-8, std::string("status ") + to_string(r.status)};
  });
}

TEST_CASE("Bundle adjustment with noise: the cost ends no higher than the truth's, and the gradient is exact") {
  check_property("ba noisy", 1000, [](std::mt19937_64& rng, int trial) {
    const int C = std::uniform_int_distribution<int>(3, 6)(rng), P = std::uniform_int_distribution<int>(20, 60)(rng);
    Scene s = make_scene(rng, C, P, 0.5);
    const Cam cam = Cam::make(500, 500, 320, 240, 640, 480);
    robust::Huber<double> huber;
    huber.k = 2.0;
    ba::BundleProblem<Cam, robust::Huber<double>> problem(std::vector<Cam>(std::size_t(C), cam), s.obs,
                                                          s.fixed_cameras, s.fixed_points, huber);
    solve::SchurSystem<6> sys;
    problem.structure(sys);
    // The gradient against central differences of the cost through retract (every 10th trial: it is slow).
    double grad_err = 0;
    if (trial % 10 == 0) {
      problem.linearize(s.start, sys);
      const Eigen::VectorXd g = sys.g();
      for (int k = 0; k < sys.dim(); ++k) {
        Eigen::VectorXd d = Eigen::VectorXd::Zero(sys.dim());
        const double h = 1e-6;
        d[k] = h;
        ba::BundleState xp = s.start, xm = s.start;
        problem.retract(xp, d, sys);
        problem.retract(xm, -d, sys);
        const double num = (problem.cost(xp) - problem.cost(xm)) / (2 * h);
        grad_err = std::max(grad_err, std::abs(num - g[k]) / std::max(1.0, std::abs(g[k])));
      }
    }
    solve::SchurSolver<6> solver;
    solve::SolverOptions opt;
    opt.method = solve::Method::levenberg_marquardt;
    ba::BundleState x = s.start;
    const solve::SolveSummary r = solve::minimize(problem, x, sys, solver, opt);
    const double F_truth = problem.cost(s.truth), F = problem.cost(x);
    const double worse = std::max(0.0, F - F_truth) / F_truth;
    // Both within their tolerances: the cost to 1e-9 relative, the gradient to central differences' 1e-5.
    return Trial{std::max(worse / 1e-9, grad_err / 1e-5), 1.0,
                 std::string("status ") + to_string(r.status) + " cost excess " + std::to_string(worse) + " gradient " +
                     std::to_string(grad_err)};
  });
}

TEST_CASE("Bundle adjustment on bad input") {
  const Cam cam = Cam::make(500, 500, 320, 240, 640, 480);
  std::vector<ba::Observation> obs = {{0, 0, {320, 240}, 1.0}};
  using Problem = ba::BundleProblem<Cam, robust::NoLoss<double>>;
  CHECK_THROWS_AS(Problem({cam}, {{1, 0, {0, 0}, 1.0}}, {false}, {false}, {}), Error);   // a missing camera
  CHECK_THROWS_AS(Problem({cam}, {{0, 3, {0, 0}, 1.0}}, {false}, {false}, {}), Error);   // a missing point
  CHECK_THROWS_AS(Problem({cam}, {{0, 0, {0, 0}, -1.0}}, {false}, {false}, {}), Error);  // a negative weight
  CHECK_THROWS_AS(Problem({cam}, obs, {false, false}, {false}, {}), Error);              // flag count
  // A point behind its camera: the cost is +∞, the driver reports instead of stepping.
  Problem problem({cam}, obs, {true}, {false}, {});
  ba::BundleState x;
  x.T_CW = {lie::SE3d()};
  x.X = {Eigen::Vector3d(0, 0, -2)};
  CHECK(problem.cost(x) == std::numeric_limits<double>::infinity());
  // Everything pinned: nothing to do, the state is untouched.
  Problem pinned({cam}, obs, {true}, {true}, {});
  solve::SchurSystem<6> sys;
  pinned.structure(sys);
  solve::SchurSolver<6> solver;
  x.X = {Eigen::Vector3d(0.1, 0, 2)};
  const ba::BundleState before = x;
  solve::minimize(pinned, x, sys, solver, solve::SolverOptions{});
  CHECK(x.X[0] == before.X[0]);
}
