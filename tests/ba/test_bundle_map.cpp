// Rig bundle adjustment and the map's local and global adjustments (ba/bundle_problem.hpp with extrinsics,
// ba/bundle_map.hpp): a stereo rig's noise-free problems solved exactly with one pose pinned (the baseline fixes the
// scale), its gradient against central differences, the local window's roles (the newest keyframes free, their
// co-observers pinned, the rest untouched), noise-free windows and whole maps restored exactly, gross errors marked
// as outliers.
#include <doctest/doctest.h>

#include <algorithm>
#include <random>
#include <string>
#include <vector>

#include "rayslam/ba/bundle_map.hpp"
#include "rayslam/camera/pinhole.hpp"
#include "rayslam/robust/loss.hpp"
#include "support/property.hpp"

using namespace rayslam;
using rayslam_test::check_property;
using rayslam_test::Trial;
using Cam = camera::Pinhole<double>;

namespace {

/// A stereo rig (12 cm) moving sideways past points 3-8 m ahead; every point projected into every camera that sees
/// it inside the image.
struct RigScene {
  ba::BundleMap<Cam> truth;
};

RigScene make_rig_scene(std::mt19937_64& rng, int K, int P) {
  std::uniform_real_distribution<double> u(-1, 1), depth(3, 8);
  RigScene s;
  const Cam cam = Cam::make(450, 450, 320, 240, 640, 480);
  s.truth.sensors = {cam, cam};
  s.truth.T_BC = {lie::SE3d(), lie::SE3d(lie::SO3d::exp(Eigen::Vector3d(0, 0.01, 0)), Eigen::Vector3d(0.12, 0, 0))};
  for (int k = 0; k < K; ++k)
    s.truth.add_keyframe(lie::SE3d(lie::SO3d::exp(0.05 * Eigen::Vector3d(u(rng), u(rng), u(rng))),
                                   Eigen::Vector3d(0.25 * k + 0.03 * u(rng), 0.03 * u(rng), 0.03 * u(rng))));
  for (int p = 0; p < P; ++p) s.truth.add_point(Eigen::Vector3d(2.5 * u(rng) + 0.12 * K, 1.5 * u(rng), depth(rng)));
  for (int k = 0; k < K; ++k)
    for (int c = 0; c < 2; ++c)
      for (int p = 0; p < P; ++p) {
        const lie::SE3d T_CW = (s.truth.T_WB[std::size_t(k)] * s.truth.T_BC[std::size_t(c)]).inverse();
        const Eigen::Vector3d Pc = T_CW.act(s.truth.points[std::size_t(p)]);
        if (!cam.valid_point(Pc)) continue;
        const Eigen::Vector2d uv = cam.project(Pc);
        if (!cam.in_image(uv)) continue;
        s.truth.add_observation(k, c, p, uv, 1.0);
      }
  return s;
}

void perturb(ba::BundleMap<Cam>& m, std::mt19937_64& rng, int first_keyframe, double sigma) {
  std::normal_distribution<double> g(0, 1);
  for (std::size_t k = std::size_t(first_keyframe); k < m.T_WB.size(); ++k) {
    Eigen::Matrix<double, 6, 1> d;
    for (int i = 0; i < 6; ++i) d[i] = sigma * g(rng);
    m.T_WB[k] = lie::SE3d::exp(d) * m.T_WB[k];
  }
  for (auto& X : m.points) X += sigma * Eigen::Vector3d(g(rng), g(rng), g(rng));
}

double pose_error(const ba::BundleMap<Cam>& a, const ba::BundleMap<Cam>& b, int from = 0) {
  double e = 0;
  for (std::size_t k = std::size_t(from); k < a.T_WB.size(); ++k)
    e = std::max(e, (a.T_WB[k].inverse() * b.T_WB[k]).log().norm());
  return e;
}

ba::BundleAdjustmentOptions exact_options() {
  ba::BundleAdjustmentOptions o;
  o.solver.max_iterations = 100;
  o.solver.relative_decrease = 1e-14;
  o.solver.absolute_cost = 1e-24;
  return o;
}

}  // namespace

TEST_CASE("Rig bundle adjustment: noise-free stereo problems solved exactly with one pose pinned") {
  check_property("rig ba exact", 1000, [](std::mt19937_64& rng, int) {
    const int K = std::uniform_int_distribution<int>(2, 5)(rng), P = std::uniform_int_distribution<int>(20, 50)(rng);
    const RigScene s = make_rig_scene(rng, K, P);
    ba::BundleMap<Cam> m = s.truth;
    perturb(m, rng, 1, 0.02);
    const ba::BundleAdjustmentReport r = ba::global_bundle_adjustment(m, robust::NoLoss<double>{}, exact_options());
    double e = pose_error(m, s.truth);
    std::vector<int> seen(std::size_t(P), 0);
    for (const auto& o : m.observations) ++seen[std::size_t(o.point)];
    for (int p = 0; p < P; ++p)
      if (seen[std::size_t(p)] >= 2) e = std::max(e, (m.points[std::size_t(p)] - s.truth.points[std::size_t(p)]).norm());
    return Trial{e, 1e-8, std::string("status ") + to_string(r.summary.status) + ", " +
                              std::to_string(r.observations) + " observations"};
  });
}

TEST_CASE("Rig bundle adjustment: the gradient with extrinsics against central differences") {
  check_property("rig ba gradient", 100, [](std::mt19937_64& rng, int) {
    const RigScene s = make_rig_scene(rng, 3, 20);
    ba::BundleMap<Cam> m = s.truth;
    perturb(m, rng, 1, 0.01);
    std::vector<ba::Observation> obs;
    for (const auto& o : m.observations) obs.push_back({o.keyframe, o.point, o.uv, o.weight, o.sensor});
    std::vector<lie::SE3d> T_CB;
    for (const auto& T : m.T_BC) T_CB.push_back(T.inverse());
    robust::Cauchy<double> cauchy;
    cauchy.k = 1.0;
    using Problem = ba::BundleProblem<Cam, robust::Cauchy<double>>;
    Problem problem(3, obs, {true, false, false}, std::vector<bool>(m.points.size(), false), cauchy,
                    Problem::Intrinsics::Zero(), T_CB);
    ba::BundleState<Cam> x;
    for (const auto& T : m.T_WB) x.T_CW.push_back(T.inverse()), x.cameras.push_back(m.sensors[0]), x.cameras.push_back(m.sensors[1]);
    x.X = m.points;
    Problem::System sys;
    problem.structure(sys);
    problem.linearize(x, sys);
    const Eigen::VectorXd g = sys.g();
    double err = 0;
    for (int k = 0; k < sys.dim(); ++k) {
      Eigen::VectorXd d = Eigen::VectorXd::Zero(sys.dim());
      d[k] = 1e-6;
      ba::BundleState<Cam> xp = x, xm = x;
      problem.retract(xp, d, sys);
      problem.retract(xm, -d, sys);
      const double num = (problem.cost(xp) - problem.cost(xm)) / 2e-6;
      err = std::max(err, std::abs(num - g[k]) / std::max(1.0, std::abs(g[k])));
    }
    return Trial{err, 1e-5, "dim " + std::to_string(sys.dim())};
  });
}

TEST_CASE("Local bundle adjustment: the window's roles, and a perturbed window restored exactly") {
  check_property("local ba window", 1000, [](std::mt19937_64& rng, int) {
    const int K = std::uniform_int_distribution<int>(4, 8)(rng);
    const RigScene s = make_rig_scene(rng, K, 60);
    ba::BundleMap<Cam> m = s.truth;
    const int window = std::uniform_int_distribution<int>(1, K - 2)(rng);
    // Only the window's keyframes and their points are perturbed; the rest of the map is the truth.
    std::normal_distribution<double> g(0, 1);
    std::vector<bool> in_window_point(m.points.size(), false);
    for (const auto& o : m.observations)
      if (o.keyframe >= K - window) in_window_point[std::size_t(o.point)] = true;
    for (int k = K - window; k < K; ++k) {
      Eigen::Matrix<double, 6, 1> d;
      for (int i = 0; i < 6; ++i) d[i] = 0.01 * g(rng);
      m.T_WB[std::size_t(k)] = lie::SE3d::exp(d) * m.T_WB[std::size_t(k)];
    }
    for (std::size_t p = 0; p < m.points.size(); ++p)
      if (in_window_point[p]) m.points[p] += 0.01 * Eigen::Vector3d(g(rng), g(rng), g(rng));
    const ba::BundleMap<Cam> before = m;
    const ba::BundleAdjustmentReport r = ba::local_bundle_adjustment(m, window, robust::NoLoss<double>{}, exact_options());
    // The expected roles: co-observers of the window's points pinned, the others absent (and untouched).
    std::vector<bool> co(std::size_t(K), false);
    for (const auto& o : m.observations)
      if (in_window_point[std::size_t(o.point)] && o.keyframe < K - window) co[std::size_t(o.keyframe)] = true;
    const int fixed = int(std::count(co.begin(), co.end(), true));
    double untouched = 0;
    for (int k = 0; k < K - window; ++k) untouched = std::max(untouched, (before.T_WB[std::size_t(k)].inverse() * m.T_WB[std::size_t(k)]).log().norm());
    for (std::size_t p = 0; p < m.points.size(); ++p)
      if (!in_window_point[p]) untouched = std::max(untouched, (before.points[p] - m.points[p]).norm());
    const bool roles = r.free_keyframes == window && r.fixed_keyframes == std::max(fixed, 1) && untouched == 0;
    // Points with two or more observations among the adjusted keyframes are restored; others are left alone.
    std::vector<int> seen(m.points.size(), 0);
    for (const auto& o : m.observations)
      if (o.keyframe >= K - window || co[std::size_t(o.keyframe)]) ++seen[std::size_t(o.point)];
    double e = pose_error(m, s.truth, K - window);
    for (std::size_t p = 0; p < m.points.size(); ++p)
      if (in_window_point[p] && seen[p] >= 2) e = std::max(e, (m.points[p] - s.truth.points[p]).norm());
    return Trial{roles ? e : 1e9, 1e-7,
                 "free " + std::to_string(r.free_keyframes) + " fixed " + std::to_string(r.fixed_keyframes) +
                     " (expected " + std::to_string(window) + ", " + std::to_string(fixed) + "), status " +
                     to_string(r.summary.status)};
  });
}

TEST_CASE("Bundle adjustment marks gross errors as outliers and skips them afterwards") {
  std::mt19937_64 rng(7);
  RigScene s = make_rig_scene(rng, 4, 60);
  ba::BundleMap<Cam> m = s.truth;
  const int bad = 10;
  for (int i = 0; i < bad; ++i) m.observations[std::size_t(7 * i + 3)].uv += Eigen::Vector2d(25, -30);
  perturb(m, rng, 1, 0.005);
  robust::Huber<double> huber;
  huber.k = 2.0;
  const ba::BundleAdjustmentReport r = ba::global_bundle_adjustment(m, huber, exact_options());
  int marked = 0, wrong = 0;
  for (std::size_t k = 0; k < m.observations.size(); ++k) {
    const bool corrupted = k % 7 == 3 && k / 7 < std::size_t(bad);
    if (!m.observations[k].inlier) ++marked, wrong += corrupted ? 0 : 1;
  }
  CHECK(r.new_outliers == marked);
  CHECK(marked >= bad);
  CHECK(wrong <= 2);  // a point with little support may drag a neighbour's observation out with it
  // A second run skips them: the truth is then restored exactly.
  ba::global_bundle_adjustment(m, robust::NoLoss<double>{}, exact_options());
  CHECK(pose_error(m, s.truth) < 1e-7);
}

TEST_CASE("Bundle maps reject bad input") {
  ba::BundleMap<Cam> m;
  m.sensors = {Cam::make(450, 450, 320, 240, 640, 480)};
  m.T_BC = {lie::SE3d()};
  m.add_keyframe(lie::SE3d());
  m.add_point(Eigen::Vector3d(0, 0, 3));
  CHECK_THROWS_AS(m.add_observation(1, 0, 0, {1, 1}), Error);
  CHECK_THROWS_AS(m.add_observation(0, 1, 0, {1, 1}), Error);
  CHECK_THROWS_AS(m.add_observation(0, 0, 1, {1, 1}), Error);
  CHECK_THROWS_AS(m.add_observation(0, 0, 0, {std::nan(""), 1}), Error);
  CHECK_THROWS_AS(m.add_point(Eigen::Vector3d(std::nan(""), 0, 0)), Error);
  CHECK_THROWS_AS(ba::local_bundle_adjustment(m, 0), Error);
  // One keyframe, one observation: pinned, a point seen once is not adjusted, a point behind the camera is marked
  // an outlier; nothing is solved and nothing moves.
  m.add_observation(0, 0, 0, {320, 240});
  m.add_point(Eigen::Vector3d(0, 0, -3));
  m.add_observation(0, 0, 1, {320, 240});
  const ba::BundleAdjustmentReport r = ba::local_bundle_adjustment(m, 3);
  CHECK(r.free_keyframes == 0);
  CHECK(r.points == 0);
  CHECK(r.new_outliers == 1);
  CHECK(!m.observations[1].inlier);
  CHECK(m.T_WB[0].log().norm() == 0);
  CHECK(m.points[0] == Eigen::Vector3d(0, 0, 3));
}
