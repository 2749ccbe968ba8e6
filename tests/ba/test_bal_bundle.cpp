// BAL problems as bundle adjustment (ba/bal_bundle.hpp): the conversion reproduces BAL's cost and cameras, synthetic
// problems (synth/bal_scene.hpp) are solved to a cost no higher than the truth's, and gtsam's real BAL problems are
// solved from their file's estimate (skipped without the gtsam wheel's data).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>

#include "rayslam/ba/bal_bundle.hpp"
#include "rayslam/io/bal.hpp"
#include "rayslam/synth/bal_scene.hpp"
#include "support/gtsam_data.hpp"
#include "support/property.hpp"

using namespace rayslam;
using rayslam_test::check_property;
using rayslam_test::Trial;

namespace {

/// A random BAL problem: cameras anywhere (rotation vectors up to 3 rad), each point in front of the camera that
/// observes it (BAL's −z), 0.5-5 m away.
io::BalProblem random_bal(std::mt19937_64& rng, int C, int per_camera) {
  std::uniform_real_distribution<double> u(-1, 1);
  io::BalProblem bp;
  for (int c = 0; c < C; ++c) {
    io::BalCamera cam;
    Eigen::Vector3d w(u(rng), u(rng), u(rng));
    cam.rotation = 3 * std::abs(u(rng)) * w.normalized();
    cam.translation = Eigen::Vector3d(u(rng), u(rng), u(rng));
    cam.f = 300 + 300 * std::abs(u(rng)), cam.k1 = 0.1 * u(rng), cam.k2 = 0.01 * u(rng);
    bp.cameras.push_back(cam);
    const Eigen::Matrix3d R = lie::SO3d::exp(cam.rotation).matrix();
    for (int k = 0; k < per_camera; ++k) {
      const double depth = 0.5 + 4.5 * std::abs(u(rng));
      const Eigen::Vector3d P(0.5 * depth * u(rng), 0.5 * depth * u(rng), -depth);
      bp.observations.push_back({c, int(bp.points.size()), Eigen::Vector2d(200 * u(rng), 200 * u(rng))});
      bp.points.push_back(R.transpose() * (P - cam.translation));
    }
  }
  return bp;
}

double camera_distance(const io::BalCamera& a, const io::BalCamera& b) {
  const Eigen::Matrix3d Ra = lie::SO3d::exp(a.rotation).matrix(), Rb = lie::SO3d::exp(b.rotation).matrix();
  return std::max({(Ra - Rb).norm(), (a.translation - b.translation).norm(), std::abs(a.f - b.f) / a.f,
                   std::abs(a.k1 - b.k1), std::abs(a.k2 - b.k2)});
}

}  // namespace

TEST_CASE("BAL as bundle adjustment: the conversion keeps BAL's cost and gives back the same cameras") {
  check_property("bal conversion", 1000, [](std::mt19937_64& rng, int) {
    const io::BalProblem bp = random_bal(rng, 3, 5);
    const ba::BalBundle b = ba::bundle_from_bal(bp);
    ba::BundleProblem<ba::BalCameraModel, robust::NoLoss<double>, 3> problem(
        3, b.observations, std::vector<bool>(3, false), std::vector<bool>(15, false), {}, ba::bal_intrinsics());
    problem.check_validity = false;
    const double F = problem.cost(b.state), F_bal = ba::bal_cost(bp);
    const io::BalProblem back = ba::bal_from_bundle(b.state, bp);
    double cam_err = 0;
    for (int c = 0; c < 3; ++c) cam_err = std::max(cam_err, camera_distance(bp.cameras[std::size_t(c)], back.cameras[std::size_t(c)]));
    return Trial{std::max(std::abs(F - F_bal) / F_bal / 1e-12, cam_err / 1e-12), 1.0,
                 "cost " + std::to_string(F) + " vs BAL's " + std::to_string(F_bal) + ", camera error " +
                     std::to_string(cam_err)};
  });
}

TEST_CASE("BAL as bundle adjustment: synthetic problems end no higher than the truth's cost") {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    synth::BalSceneParams prm;
    prm.cameras = 20, prm.points = 400, prm.seed = seed;
    const synth::BalScene sc = synth::make_bal_scene(prm);
    REQUIRE(sc.truth.points.size() > 300);
    const double F_truth = ba::bal_cost(sc.truth), F_start = ba::bal_cost(sc.start);
    ba::BalSolveOptions opt;
    opt.solver.relative_decrease = 1e-10;
    const ba::BalSolution s = ba::solve_bal(sc.start, opt);
    const double F = ba::bal_cost(s.problem);
    // At the optimum, ½σ²·χ² with m − n + 7 degrees of freedom (m residuals, n parameters, the similarity gauge).
    const double m = 2.0 * double(sc.truth.observations.size());
    const double n = 9.0 * double(sc.truth.cameras.size()) + 3.0 * double(sc.truth.points.size());
    const double expected = 0.5 * prm.noise_px * prm.noise_px * (m - n + 7);
    MESSAGE("seed " << seed << ": " << sc.truth.observations.size() << " observations, cost " << F_start << " -> "
                    << F << " (truth " << F_truth << ", expected " << expected << ") in " << s.summary.iterations
                    << " iterations, " << std::string(to_string(s.summary.status)));
    CHECK(s.summary.status == Status::ok);
    CHECK(std::abs(F - s.summary.final_cost) <= 1e-9 * F);
    CHECK(F <= F_truth * (1 + 1e-9));
    CHECK(std::abs(F - expected) < 0.25 * expected);
  }
}

TEST_CASE("BAL as bundle adjustment: gtsam's real problems") {
  for (const char* name : {"dubrovnik-3-7-pre.txt", "dubrovnik-3-7-18-pre.txt"}) {
    const std::string path = rayslam_test::gtsam_data_file(name);
    if (path.empty()) {
      MESSAGE(std::string(name) << ": the gtsam wheel's data is absent (scripts/test_venv.sh, or RAYSLAM_GTSAM_DATA): skipped");
      continue;
    }
    const io::BalProblem bp = io::read_bal(path);
    ba::BalSolveOptions opt;
    opt.solver.relative_decrease = 1e-12;
    opt.solver.max_iterations = 500;
    const ba::BalSolution s = ba::solve_bal(bp, opt);
    MESSAGE(std::string(name) << ": cost " << s.summary.initial_cost << " -> " << s.summary.final_cost << " in "
                              << s.summary.iterations << " iterations, " << std::string(to_string(s.summary.status)));
    CHECK(s.summary.initial_cost == doctest::Approx(ba::bal_cost(bp)).epsilon(1e-12));
    CHECK(s.summary.final_cost < s.summary.initial_cost);
    CHECK(s.summary.status == Status::ok);
  }
}
