// Two-view geometry: the 5-point essential matrix, the eight-point refit, the decomposition with cheirality and the
// RANSAC relative pose with its scale-free map — noise-free exactness, graceful degradation with noise, and the
// degenerate configurations (pure rotation, too few points, bad input) reported (1000 seeded trials per property).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/geometry/two_view.hpp"
#include "rayslam/robust/loss.hpp"
#include "geometry/two_view_case.hpp"
#include "support/property.hpp"

using namespace rayslam;
using namespace rayslam::geometry;
using rayslam_test::check_property;
using rayslam_test::Trial;
using namespace rayslam_test;
using lie::SE3d;
using Eigen::Matrix3d;
using Eigen::Vector3d;

TEST_CASE("5-point: noise-free samples give the true essential matrix among at most ten, to 1e-9") {
  check_property("essential 5pt", 1000, [](std::mt19937_64& rng, int) {
    const TwoViewCase c = make_case(rng, 5);
    Matrix3d E[10];
    const int n = essential_5pt(c.f1.data(), c.f2.data(), E);
    double best = 1e9;
    for (int k = 0; k < n; ++k) best = std::min(best, essential_distance(E[k], true_essential(c.T_21)));
    return Trial{best, 1e-9, "solutions " + std::to_string(n)};
  });
}

TEST_CASE("Eight-point refit and decomposition: exact without noise, cheirality picks the true pose") {
  check_property("essential linear + decomposition", 1000, [](std::mt19937_64& rng, int) {
    const int n = std::uniform_int_distribution<int>(8, 200)(rng);
    const TwoViewCase c = make_case(rng, n);
    Matrix3d E;
    if (essential_linear(c.f1.data(), c.f2.data(), n, &E) != Status::ok) return Trial{1e9, 0, "status"};
    Matrix3d R;
    Vector3d t;
    const int front = decompose_essential(E, c.f1.data(), c.f2.data(), nullptr, n, &R, &t);
    const SE3d T(Eigen::Quaterniond(R), t);
    const double e = essential_distance(E, true_essential(c.T_21)) + rotation_error(T, c.T_21) +
                     direction_error(T, c.T_21) + (front == n ? 0 : 1);
    return Trial{e, 1e-9, "n " + std::to_string(n) + " front " + std::to_string(front)};
  });
  // The Sampson error vanishes on exact correspondences and grows with the tangent-plane offset.
  std::mt19937_64 rng(2);
  const TwoViewCase c = make_case(rng, 10);
  const Matrix3d E = true_essential(c.T_21);
  for (int i = 0; i < 10; ++i) CHECK(sampson_error2(E, c.f1[std::size_t(i)], c.f2[std::size_t(i)]) < 1e-28);
  const Vector3d off = (c.f2[0] + 1e-3 * c.f2[0].unitOrthogonal()).normalized();
  const double s = std::sqrt(sampson_error2(E, c.f1[0], off));
  CHECK(s > 0);
  CHECK(s <= 1.01e-3);
}

TEST_CASE("RANSAC relative pose: exact without noise through 0, 30 and 60 % outliers, every true inlier found") {
  for (double out : {0.0, 0.3, 0.6}) {
    check_property("relative pose exact " + std::to_string(out), 1000, [&](std::mt19937_64& rng, int) {
      // (At 60 % outliers the adaptive stop needs ≈ 670 samples: fewer points keep the 1000 trials short.)
      const int n = std::uniform_int_distribution<int>(30, out > 0.5 ? 60 : 150)(rng);
      TwoViewCase c = make_case(rng, n);
      std::vector<std::uint8_t> is_out(std::size_t(n), 0);
      std::fill(is_out.begin(), is_out.begin() + std::lround(out * n), 1);
      std::shuffle(is_out.begin(), is_out.end(), rng);
      std::uniform_real_distribution<double> u(-0.6, 0.6);
      // Outliers off their epipolar lines by 10 thresholds at least (nearer ones are inliers of the true model,
      // and MSAC then rightly trades a little of the others' fit for them). A point near the epipole has no such
      // direction in view (its constraint is vacuous): it stays an inlier.
      const Matrix3d E_true = true_essential(c.T_21);
      for (int i = 0; i < n; ++i) {
        const Vector3d exact = c.f2[std::size_t(i)];
        for (int k = 0; is_out[std::size_t(i)] && sampson_error2(E_true, c.f1[std::size_t(i)], c.f2[std::size_t(i)]) < 1e-4; ++k) {
          if (k == 1000) {
            is_out[std::size_t(i)] = 0, c.f2[std::size_t(i)] = exact;
            break;
          }
          c.f2[std::size_t(i)] = Vector3d(u(rng), u(rng), 1).normalized();
        }
      }
      RelativePoseParams prm;
      prm.ransac.threshold = 1e-3;
      prm.ransac.seed = rng();
      const RelativePose r = estimate_relative_pose(c.f1, c.f2, prm);
      if (r.status != Status::ok) return Trial{1e9, 0, std::string("status ") + to_string(r.status)};
      int missed = 0;
      double depth_err = 0;
      for (int i = 0; i < n; ++i) {
        if (is_out[std::size_t(i)]) continue;
        missed += !r.inliers[std::size_t(i)];
        // The map is the truth at the unit baseline (make_case's).
        if (r.inliers[std::size_t(i)])
          depth_err = std::max(depth_err, (r.points[std::size_t(i)] - c.X[std::size_t(i)]).norm() / c.X[std::size_t(i)].norm());
      }
      const double e = rotation_error(r.T_21, c.T_21) + direction_error(r.T_21, c.T_21) + depth_err + missed;
      return Trial{e, 1e-8, "n " + std::to_string(n) + " missed " + std::to_string(missed)};
    });
  }
}

TEST_CASE("RANSAC relative pose with noise: errors within a few σ, pure rotation is reported") {
  check_property("relative pose noise", 1000, [](std::mt19937_64& rng, int) {
    const int n = std::uniform_int_distribution<int>(50, 200)(rng);
    TwoViewCase c = make_case(rng, n);
    std::normal_distribution<double> g(0, 1);
    const double sigma = 1e-3;  // ≈ 0.5 px at f = 500
    for (auto& f : c.f2) f = (f + sigma * Vector3d(g(rng), g(rng), g(rng))).normalized();
    RelativePoseParams prm;
    prm.ransac.threshold = 4e-3;
    prm.ransac.seed = rng();
    const RelativePose r = estimate_relative_pose(c.f1, c.f2, prm);
    if (r.status != Status::ok) return Trial{1e9, 0, "status"};
    const double e = std::max(rotation_error(r.T_21, c.T_21), direction_error(r.T_21, c.T_21) / 10);
    return Trial{e, 0.02, "n " + std::to_string(n)};
  });
  // Pure rotation: t is unobservable, the parallax is zero.
  std::mt19937_64 rng(9);
  TwoViewCase c = make_case(rng, 60);
  const SE3d Rot(c.T_21.so3(), Vector3d::Zero());
  for (std::size_t i = 0; i < c.X.size(); ++i) c.f2[i] = Rot.act(c.X[i]).normalized();
  RelativePoseParams prm;
  prm.ransac.threshold = 1e-3;
  const RelativePose r = estimate_relative_pose(c.f1, c.f2, prm);
  CHECK(r.status != Status::ok);
}

TEST_CASE("Relative pose on bad input") {
  std::mt19937_64 rng(4);
  TwoViewCase c = make_case(rng, 40);
  RelativePoseParams prm;
  prm.ransac.threshold = 1e-3;
  CHECK(estimate_relative_pose(std::vector<Vector3d>(c.f1.begin(), c.f1.begin() + 4),
                               std::vector<Vector3d>(c.f2.begin(), c.f2.begin() + 4), prm).status ==
        Status::too_few_matches);
  CHECK_THROWS_AS(estimate_relative_pose(c.f1, std::vector<Vector3d>(c.f2.begin(), c.f2.begin() + 5), prm), Error);
  // NaN bearings are outliers.
  TwoViewCase bad = c;
  for (int i = 0; i < 8; ++i) bad.f2[std::size_t(i)].x() = std::nan("");
  const RelativePose rn = estimate_relative_pose(bad.f1, bad.f2, prm);
  REQUIRE(rn.status == Status::ok);
  CHECK(rn.num_inliers == 32);
  CHECK(rotation_error(rn.T_21, c.T_21) < 1e-9);
  // Every correspondence the same: no sample gives a model.
  std::vector<Vector3d> same1(20, c.f1[0]), same2(20, c.f2[0]);
  CHECK(estimate_relative_pose(same1, same2, prm).status == Status::degenerate);
  // 100 % outliers end at the iteration cap.
  std::uniform_real_distribution<double> u(-0.6, 0.6);
  for (auto& f : c.f2) f = Vector3d(u(rng), u(rng), 1).normalized();
  prm.ransac.max_iterations = 300;
  const RelativePose ro = estimate_relative_pose(c.f1, c.f2, prm);
  CHECK(ro.iterations <= 300);
  CHECK(ro.T_21.params().allFinite());
  prm.ransac.threshold = std::nan("");
  CHECK(estimate_relative_pose(c.f1, c.f2, prm).status == Status::invalid_input);
}

TEST_CASE("Relative pose refinement: the Sampson residual's Jacobian on SO(3) x S2 against central differences") {
  check_property("sampson jacobian", 1000, [](std::mt19937_64& rng, int) {
    TwoViewCase c = make_case(rng, 1);
    std::normal_distribution<double> g(0, 1);
    c.f2[0] = (c.f2[0] + 0.01 * Vector3d(g(rng), g(rng), g(rng))).normalized();  // off the constraint: r ≠ 0
    RelativePoseState x;
    x.R = c.T_21.so3();
    x.t = c.T_21.translation().normalized();
    double r = 0;
    Eigen::Matrix<double, 1, 5> J;
    if (!sampson_residual(x, c.f1[0], c.f2[0], &r, &J)) return Trial{1e9, 0, "undefined"};
    const RelativePoseRefinementProblem<robust::NoLoss<double>> problem(c.f1.data(), c.f2.data(), nullptr, 1, {});
    solve::SmallDenseSystem<5> sys;
    double worst = 0;
    for (int k = 0; k < 5; ++k) {
      const double h = 1e-6;
      Eigen::VectorXd d = Eigen::VectorXd::Zero(5);
      d[k] = h;
      RelativePoseState xp = x, xm = x;
      problem.retract(xp, d, sys);
      problem.retract(xm, -d, sys);
      double rp = 0, rm = 0;
      sampson_residual(xp, c.f1[0], c.f2[0], &rp, nullptr);
      sampson_residual(xm, c.f1[0], c.f2[0], &rm, nullptr);
      worst = std::max(worst, std::abs((rp - rm) / (2 * h) - J[k]) / std::max(1.0, std::abs(J[k])));
    }
    return Trial{worst, 1e-6, "jacobian"};
  });
}

TEST_CASE("Relative pose refinement with noise: the refined pose explains its inliers at least as well as the truth") {
  check_property("relative pose refined cost", 1000, [](std::mt19937_64& rng, int) {
    const int n = std::uniform_int_distribution<int>(30, 150)(rng);
    TwoViewCase c = make_case(rng, n);
    std::normal_distribution<double> g(0, 1);
    for (auto& f : c.f2) f = (f + 1e-3 * Vector3d(g(rng), g(rng), g(rng))).normalized();
    RelativePoseParams prm;
    prm.ransac.threshold = 6e-3;  // every noisy point an inlier
    prm.ransac.seed = rng();
    const RelativePose r = estimate_relative_pose(c.f1, c.f2, prm);
    if (r.status != Status::ok) return Trial{1e9, 0, "status"};
    RelativePoseState est, truth;
    est.R = r.T_21.so3(), est.t = r.T_21.translation();
    truth.R = c.T_21.so3(), truth.t = c.T_21.translation().normalized();
    double F = 0, F_true = 0, e = 0;
    for (int i = 0; i < n; ++i) {
      if (!r.inliers[std::size_t(i)]) continue;
      double a = 0, b = 0;
      sampson_residual(est, c.f1[std::size_t(i)], c.f2[std::size_t(i)], &a, nullptr);
      sampson_residual(truth, c.f1[std::size_t(i)], c.f2[std::size_t(i)], &b, nullptr);
      // Huber at the threshold is quadratic here: the least-squares cost.
      F += 0.5 * a * a, F_true += 0.5 * b * b;
    }
    e = std::max(0.0, F - F_true) / std::max(1e-30, F_true);
    return Trial{e, 1e-6, "refined cost above the truth's"};
  });
}
