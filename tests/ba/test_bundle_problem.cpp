// Bundle adjustment on the Schur system (ba/bundle_problem.hpp with solve/schur_solver.hpp, the one driver):
// noise-free problems solved exactly from perturbed starts, noisy ones to a cost no higher than the truth's, and the
// Jacobians against central differences (1000 seeded trials per property).
#include <doctest/doctest.h>

#include <algorithm>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "rayslam/ba/bal_bundle.hpp"
#include "rayslam/ba/bundle_covariance.hpp"
#include "rayslam/ba/bundle_problem.hpp"
#include "rayslam/camera/pinhole.hpp"
#include "rayslam/camera/radial_tangential.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/solve/nonlinear_solver.hpp"
#include "rayslam/solve/schur_solver.hpp"
#include "support/property.hpp"

using namespace rayslam;
using rayslam_test::check_property;
using rayslam_test::Trial;
using Cam = camera::Pinhole<double>;

namespace {

template <class CamT>
struct SceneOf {
  ba::BundleState<CamT> truth, start;
  std::vector<ba::Observation> obs;
  std::vector<bool> fixed_cameras, fixed_points;
};
using Scene = SceneOf<Cam>;

/// C cameras along a sideways path looking at P points 3-8 m ahead; every point seen by every camera that sees it
/// inside the image; the first two cameras pinned (the gauge, scale included); the start perturbed.
template <class CamT = Cam>
SceneOf<CamT> make_scene(std::mt19937_64& rng, int C, int P, double noise_px,
                         const CamT& cam = CamT::make(500, 500, 320, 240, 640, 480)) {
  std::uniform_real_distribution<double> u(-1, 1), depth(3, 8);
  std::normal_distribution<double> g(0, 1);
  SceneOf<CamT> s;
  for (int c = 0; c < C; ++c) {
    const lie::SE3d T_WC(lie::SO3d::exp(0.05 * Eigen::Vector3d(u(rng), u(rng), u(rng))),
                         Eigen::Vector3d(0.3 * c + 0.05 * u(rng), 0.05 * u(rng), 0.05 * u(rng)));
    s.truth.T_CW.push_back(T_WC.inverse());
  }
  s.truth.cameras.assign(std::size_t(C), cam);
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

template <class CamT>
double state_error(const ba::BundleState<CamT>& a, const ba::BundleState<CamT>& b) {
  double e = 0;
  for (std::size_t c = 0; c < a.cameras.size(); ++c)
    e = std::max(e, (a.cameras[c].params() - b.cameras[c].params()).cwiseAbs().maxCoeff() / 500.0);
  for (std::size_t c = 0; c < a.T_CW.size(); ++c) e = std::max(e, (a.T_CW[c].inverse() * b.T_CW[c]).log().norm());
  for (std::size_t p = 0; p < a.X.size(); ++p) e = std::max(e, (a.X[p] - b.X[p]).norm());
  return e;
}

/// Per point: seen by fewer than two cameras.
template <class CamT>
std::vector<bool> seen_once(const SceneOf<CamT>& s) {
  std::vector<int> seen(s.truth.X.size(), 0);
  for (const auto& o : s.obs) ++seen[std::size_t(o.point)];
  std::vector<bool> once(seen.size());
  for (std::size_t p = 0; p < seen.size(); ++p) once[p] = seen[p] < 2;
  return once;
}

/// A point seen by fewer than two cameras keeps its start (no depth information): put the truth there, so that the
/// error covers the points seen twice or more.
template <class CamT>
void restore_unobservable(ba::BundleState<CamT>& x, const SceneOf<CamT>& s) {
  const std::vector<bool> once = seen_once(s);
  for (std::size_t p = 0; p < once.size(); ++p)
    if (once[p]) x.X[p] = s.truth.X[p];
}

/// Pins the points seen by fewer than two cameras (no depth information: H would be singular).
template <class CamT>
void pin_unobservable(SceneOf<CamT>& s) {
  const std::vector<bool> once = seen_once(s);
  for (std::size_t p = 0; p < once.size(); ++p)
    if (once[p]) s.fixed_points[p] = true;
}

}  // namespace

TEST_CASE("Bundle adjustment: noise-free problems are solved exactly from perturbed starts") {
  check_property("ba exact", 1000, [](std::mt19937_64& rng, int) {
    const int C = std::uniform_int_distribution<int>(3, 6)(rng), P = std::uniform_int_distribution<int>(20, 60)(rng);
    Scene s = make_scene(rng, C, P, 0.0);
    ba::BundleProblem<Cam, robust::NoLoss<double>> problem(C, s.obs, s.fixed_cameras, s.fixed_points, {});
    solve::SchurSystem<6> sys;
    problem.structure(sys);
    solve::SchurSolver<6> solver;
    solve::SolverOptions opt;
    opt.method = solve::Method::levenberg_marquardt;
    opt.absolute_cost = 1e-24;
    ba::BundleState<Cam> x = s.start;
    const solve::SolveSummary r = solve::minimize(problem, x, sys, solver, opt);
    restore_unobservable(x, s);
    return Trial{state_error(x, s.truth), 1e-8, std::string("status ") + to_string(r.status)};
  });
}

TEST_CASE("Bundle adjustment with noise: the cost ends no higher than the truth's, and the gradient is exact") {
  check_property("ba noisy", 1000, [](std::mt19937_64& rng, int trial) {
    const int C = std::uniform_int_distribution<int>(3, 6)(rng), P = std::uniform_int_distribution<int>(20, 60)(rng);
    Scene s = make_scene(rng, C, P, 0.5);
    robust::Huber<double> huber;
    huber.k = 2.0;
    ba::BundleProblem<Cam, robust::Huber<double>> problem(C, s.obs, s.fixed_cameras, s.fixed_points, huber);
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
        ba::BundleState<Cam> xp = s.start, xm = s.start;
        problem.retract(xp, d, sys);
        problem.retract(xm, -d, sys);
        const double num = (problem.cost(xp) - problem.cost(xm)) / (2 * h);
        grad_err = std::max(grad_err, std::abs(num - g[k]) / std::max(1.0, std::abs(g[k])));
      }
    }
    solve::SchurSolver<6> solver;
    solve::SolverOptions opt;
    opt.method = solve::Method::levenberg_marquardt;
    ba::BundleState<Cam> x = s.start;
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
  const double nan = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(Problem(1, {{1, 0, {0, 0}, 1.0}}, {false}, {false}, {}), Error);   // a missing camera
  CHECK_THROWS_AS(Problem(1, {{0, 3, {0, 0}, 1.0}}, {false}, {false}, {}), Error);   // a missing point
  CHECK_THROWS_AS(Problem(1, {{0, 0, {0, 0}, -1.0}}, {false}, {false}, {}), Error);  // a negative weight
  CHECK_THROWS_AS(Problem(1, {{0, 0, {nan, 0}, 1.0}}, {false}, {false}, {}), Error); // a NaN pixel
  CHECK_THROWS_AS(Problem(1, obs, {false, false}, {false}, {}), Error);              // flag count
  // A point behind its camera: the cost is +∞, the driver reports instead of stepping.
  Problem problem(1, obs, {true}, {false}, {});
  ba::BundleState<Cam> x;
  x.cameras = {cam};
  CHECK_THROWS_AS(problem.cost(x), Error);  // a state that does not fit the problem
  x.T_CW = {lie::SE3d()};
  x.X = {Eigen::Vector3d(0, 0, -2)};
  CHECK(problem.cost(x) == std::numeric_limits<double>::infinity());
  // Without the validity check the point is projected through its negative depth (BAL's objective).
  problem.check_validity = false;
  CHECK(std::isfinite(problem.cost(x)));
  // Everything pinned: nothing to do, the state is untouched.
  Problem pinned(1, obs, {true}, {true}, {});
  solve::SchurSystem<6> sys;
  pinned.structure(sys);
  solve::SchurSolver<6> solver;
  x.X = {Eigen::Vector3d(0.1, 0, 2)};
  const ba::BundleState<Cam> before = x;
  solve::minimize(pinned, x, sys, solver, solve::SolverOptions{});
  CHECK(x.X[0] == before.X[0]);
}

TEST_CASE("Bundle adjustment with free intrinsics: noise-free problems are solved exactly") {
  // fx, fy, cx, cy free per image (K = 4, a selection), perturbed by up to 2 % at the start.
  check_property("ba intrinsics exact", 1000, [](std::mt19937_64& rng, int) {
    const int C = std::uniform_int_distribution<int>(4, 7)(rng), P = std::uniform_int_distribution<int>(40, 80)(rng);
    Scene s = make_scene(rng, C, P, 0.0);
    std::normal_distribution<double> g(0, 1);
    for (int c = 2; c < C; ++c) {
      Cam& k = s.start.cameras[std::size_t(c)];
      k.set_params(k.params() + Eigen::Vector4d(5 * g(rng), 5 * g(rng), 3 * g(rng), 3 * g(rng)));
    }
    using Problem = ba::BundleProblem<Cam, robust::NoLoss<double>, 4>;
    Problem problem(C, s.obs, s.fixed_cameras, s.fixed_points, {}, Problem::Intrinsics::Identity());
    Problem::System sys;
    problem.structure(sys);
    solve::SchurSolver<Problem::camera_dof> solver;
    solve::SolverOptions opt;
    opt.method = solve::Method::levenberg_marquardt;
    opt.absolute_cost = 1e-24;
    opt.max_iterations = 200;
    ba::BundleState<Cam> x = s.start;
    const solve::SolveSummary r = solve::minimize(problem, x, sys, solver, opt);
    restore_unobservable(x, s);
    return Trial{state_error(x, s.truth), 1e-7, std::string("status ") + to_string(r.status)};
  });
}

TEST_CASE("Bundle adjustment with tied intrinsics (BAL's f, k1, k2 on a radial camera): exact gradient, cost <= truth") {
  using RT = camera::RadialTangential<double>;
  using Problem = ba::BundleProblem<RT, robust::Cauchy<double>, 3>;
  const Problem::Intrinsics A = ba::bal_intrinsics();  // one focal length drives fx and fy; k1 and k2 move alone
  check_property("ba tied intrinsics", 1000, [&](std::mt19937_64& rng, int trial) {
    const int C = std::uniform_int_distribution<int>(4, 7)(rng), P = std::uniform_int_distribution<int>(40, 80)(rng);
    std::uniform_real_distribution<double> u(-1, 1);
    const RT cam = RT::make(500, 500, 320, 240, 0.05 * u(rng), 0.01 * u(rng), 0, 0, 0, 640, 480);
    auto s = make_scene(rng, C, P, 0.5, cam);
    for (int c = 2; c < C; ++c) {
      RT& k = s.start.cameras[std::size_t(c)];
      k.set_params(k.params() + A * Eigen::Vector3d(5 * u(rng), 0.01 * u(rng), 0.002 * u(rng)));
    }
    robust::Cauchy<double> cauchy;
    cauchy.k = 2.0;
    Problem problem(C, s.obs, s.fixed_cameras, s.fixed_points, cauchy, A);
    Problem::System sys;
    problem.structure(sys);
    double grad_err = 0;
    if (trial % 10 == 0) {
      problem.linearize(s.start, sys);
      const Eigen::VectorXd gr = sys.g();
      // Central differences with one Richardson step (the distortion terms have large third derivatives).
      auto central = [&](int k, double h) {
        Eigen::VectorXd d = Eigen::VectorXd::Zero(sys.dim());
        d[k] = h;
        ba::BundleState<RT> xp = s.start, xm = s.start;
        problem.retract(xp, d, sys);
        problem.retract(xm, -d, sys);
        return (problem.cost(xp) - problem.cost(xm)) / (2 * h);
      };
      for (int k = 0; k < sys.dim(); ++k) {
        const double num = (4 * central(k, 1e-6) - central(k, 2e-6)) / 3;
        grad_err = std::max(grad_err, std::abs(num - gr[k]) / std::max(1.0, std::abs(gr[k])));
      }
    }
    solve::SchurSolver<Problem::camera_dof> solver;
    solve::SolverOptions opt;
    opt.method = solve::Method::levenberg_marquardt;
    opt.max_iterations = 200;
    ba::BundleState<RT> x = s.start;
    const solve::SolveSummary r = solve::minimize(problem, x, sys, solver, opt);
    const double F_truth = problem.cost(s.truth), F = problem.cost(x);
    const double worse = std::max(0.0, F - F_truth) / F_truth;
    return Trial{std::max(worse / 1e-9, grad_err / 1e-5), 1.0,
                 std::string("status ") + to_string(r.status) + " cost excess " + std::to_string(worse) + " gradient " +
                     std::to_string(grad_err)};
  });
}

TEST_CASE("Bundle covariances: the blocks of the inverse information, pinned variables zero, 1/weight scaling") {
  check_property("ba covariances", 1000, [](std::mt19937_64& rng, int) {
    const int C = std::uniform_int_distribution<int>(3, 5)(rng), P = std::uniform_int_distribution<int>(15, 30)(rng);
    Scene s = make_scene(rng, C, P, 0.0);
    for (std::size_t p = 0; p < s.fixed_points.size(); p += 7) s.fixed_points[p] = true;
    pin_unobservable(s);
    std::uniform_real_distribution<double> w(0.5, 2.0);
    for (auto& o : s.obs) o.weight = w(rng);
    ba::BundleProblem<Cam, robust::NoLoss<double>> problem(C, s.obs, s.fixed_cameras, s.fixed_points, {});
    std::vector<int> poses, points;
    for (int c = 0; c < C; ++c) poses.push_back(c);
    for (int p = 0; p < P; p += 3) points.push_back(p);
    const auto cov = ba::bundle_covariances(problem, s.truth, poses, points);
    // The reference: H column by column from the system's product, inverted densely.
    solve::SchurSystem<6> sys;
    problem.structure(sys);
    problem.linearize(s.truth, sys);
    Eigen::MatrixXd H(sys.dim(), sys.dim());
    for (int k = 0; k < sys.dim(); ++k) H.col(k) = sys.multiply(Eigen::VectorXd::Unit(sys.dim(), k));
    const Eigen::MatrixXd Hinv = H.inverse();
    double err = 0, scale = 0;
    auto compare = [&](int var, const Eigen::MatrixXd& got) {
      const int o = sys.offset(var), d = int(got.rows());
      const Eigen::MatrixXd want = o < 0 ? Eigen::MatrixXd::Zero(d, d) : Eigen::MatrixXd(Hinv.block(o, o, d, d));
      err = std::max(err, (got - want).cwiseAbs().maxCoeff());
      scale = std::max(scale, want.cwiseAbs().maxCoeff());
    };
    for (std::size_t i = 0; i < poses.size(); ++i) compare(poses[i], cov.poses[i]);
    for (std::size_t i = 0; i < points.size(); ++i) compare(C + points[i], cov.points[i]);
    // Four times the information: a quarter of the covariance.
    std::vector<ba::Observation> obs4 = s.obs;
    for (auto& o : obs4) o.weight *= 4;
    ba::BundleProblem<Cam, robust::NoLoss<double>> problem4(C, obs4, s.fixed_cameras, s.fixed_points, {});
    const auto cov4 = ba::bundle_covariances(problem4, s.truth, {C - 1}, {points.back()});
    const double quarter = std::max((4 * cov4.poses[0] - cov.poses.back()).cwiseAbs().maxCoeff(),
                                    (4 * cov4.points[0] - cov.points.back()).cwiseAbs().maxCoeff());
    return Trial{std::max(err, quarter) / scale, 1e-9, "C " + std::to_string(C) + " P " + std::to_string(P)};
  });
}

TEST_CASE("Bundle covariances: an open gauge, a bad index and a non-finite state are errors") {
  std::mt19937_64 rng(7);
  Scene s = make_scene(rng, 3, 20, 0.0);
  pin_unobservable(s);
  const std::vector<bool> none(3, false);
  ba::BundleProblem<Cam, robust::NoLoss<double>> open(3, s.obs, none, s.fixed_points, {});
  CHECK_THROWS_AS(ba::bundle_covariances(open, s.truth, {0}, {}), rayslam::Error);  // 7 gauge freedoms
  ba::BundleProblem<Cam, robust::NoLoss<double>> problem(3, s.obs, s.fixed_cameras, s.fixed_points, {});
  CHECK_THROWS_AS(ba::bundle_covariances(problem, s.truth, {3}, {}), rayslam::Error);
  CHECK_THROWS_AS(ba::bundle_covariances(problem, s.truth, {}, {-1}), rayslam::Error);
  ba::BundleState<Cam> bad = s.truth;
  bad.X[std::size_t(s.obs[0].point)] = Eigen::Vector3d(0, 0, -5);  // behind the camera
  CHECK_THROWS_AS(ba::bundle_covariances(problem, bad, {2}, {}), rayslam::Error);
  const auto pinned = ba::bundle_covariances(problem, s.truth, {0, 1}, {});
  CHECK(pinned.poses[0].isZero(0.0));
  CHECK(pinned.poses[1].isZero(0.0));
}
