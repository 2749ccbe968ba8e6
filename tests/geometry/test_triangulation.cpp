// Triangulation: midpoint, Lindstrom's optimal correction, N-view linear least squares, rectified stereo and the
// refinement on the reprojection error — noise-free exactness, graceful degradation with noise, and every
// degenerate configuration reported by its status (1000 seeded trials per property, float and double).
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "rayslam/camera/camera.hpp"
#include "rayslam/geometry/refine_point.hpp"
#include "rayslam/geometry/triangulation.hpp"
#include "support/property.hpp"

using namespace rayslam;
using namespace rayslam::geometry;
using rayslam_test::check_property;
using rayslam_test::Trial;
using lie::SE3d;

namespace {

/// A camera at centre c looking at `target` (z towards it), rolled at random.
template <class Rng>
SE3d look_at(const Eigen::Vector3d& c, const Eigen::Vector3d& target, Rng& rng) {
  std::uniform_real_distribution<double> u(-1, 1);
  const Eigen::Vector3d z = (target - c).normalized();
  Eigen::Vector3d x = z.cross(Eigen::Vector3d(u(rng), u(rng), u(rng))).normalized();
  if (!x.allFinite()) x = z.unitOrthogonal();
  Eigen::Matrix3d R;
  R.col(0) = x;
  R.col(1) = z.cross(x);
  R.col(2) = z;
  return SE3d(lie::SO3d(Eigen::Quaterniond(R)), c);
}

/// A point and n cameras around it, looking at it (off-centre by up to `jitter` m), at least `min_angle` apart.
struct Scene {
  Eigen::Vector3d X;
  std::vector<SE3d> T_WC;
  std::vector<Eigen::Vector3d> b;  ///< exact unit bearings
};

template <class Rng>
Scene scene(Rng& rng, int n, double spread = 2.0) {
  std::uniform_real_distribution<double> u(-1, 1), dist(2, 20);
  Scene s;
  s.X = Eigen::Vector3d(u(rng), u(rng), u(rng)) * 5;
  const double d = dist(rng);
  for (int i = 0; i < n; ++i) {
    Eigen::Vector3d c = s.X + Eigen::Vector3d(u(rng) * spread, u(rng) * spread, -d + u(rng));
    // At least 2° of parallax with the first view (a well-posed point; low parallax has its own test).
    while (i > 0 && rayslam::geometry::detail::angle_between<double>(s.T_WC[0].translation() - s.X, c - s.X) <
                        2 * M_PI / 180)
      c = s.X + Eigen::Vector3d(u(rng) * spread, u(rng) * spread, -d + u(rng));
    const Eigen::Vector3d aim = s.X + 0.3 * Eigen::Vector3d(u(rng), u(rng), u(rng));
    s.T_WC.push_back(look_at(c, aim, rng));
    s.b.push_back(s.T_WC.back().inverse().act(s.X).normalized());
  }
  return s;
}

double rel(const Eigen::Vector3d& a, const Eigen::Vector3d& b) { return (a - b).norm() / std::max(1.0, b.norm()); }

}  // namespace

TEST_CASE("triangulation: midpoint and N-view linear least squares are exact on noise-free bearings") {
  check_property("midpoint, noise-free", 1000, [](auto& rng, int) {
    const Scene s = scene(rng, 2);
    const auto t = triangulate_midpoint(s.T_WC[0], s.b[0], s.T_WC[1], s.b[1]);
    return Trial{t.status == Status::ok ? rel(t.X, s.X) : 1.0, 1e-9, to_string(t.status)};
  });
  check_property("dlt, 2 to 12 views, noise-free", 1000, [](auto& rng, int i) {
    const Scene s = scene(rng, 2 + i % 11);
    const auto t = triangulate_dlt(s.T_WC.data(), s.b.data(), int(s.b.size()));
    return Trial{t.status == Status::ok ? rel(t.X, s.X) : 1.0, 1e-9, to_string(t.status)};
  });
  // float: the same in single precision, to its precision.
  check_property("midpoint and dlt in float", 1000, [](auto& rng, int) {
    const Scene s = scene(rng, 3, 4.0);
    std::vector<lie::SE3f> T;
    std::vector<Eigen::Vector3f> b;
    for (int k = 0; k < 3; ++k) T.push_back(s.T_WC[std::size_t(k)].cast<float>()), b.push_back(s.b[std::size_t(k)].cast<float>());
    const auto m = triangulate_midpoint(T[0], b[0], T[1], b[1]);
    const auto d = triangulate_dlt(T.data(), b.data(), 3);
    const bool ok = m.status == Status::ok && d.status == Status::ok;
    return Trial{ok ? std::max(rel(m.X.cast<double>(), s.X), rel(d.X.cast<double>(), s.X)) : 1.0, 1e-3, "float"};
  });
}

TEST_CASE("triangulation: Lindstrom's optimal correction meets the epipolar constraint and is never farther than the truth") {
  check_property("optimal correction", 1000, [](auto& rng, int i) {
    const Scene s = scene(rng, 2);
    const SE3d T_21 = s.T_WC[1].inverse() * s.T_WC[0];
    const Eigen::Vector3d X1 = s.T_WC[0].inverse().act(s.X), X2 = T_21.act(X1);
    const Eigen::Vector2d t1 = X1.head<2>() / X1.z(), t2 = X2.head<2>() / X2.z();
    std::normal_distribution<double> g(0, i % 2 ? 1e-3 : 0.0);  // half the trials noise-free
    const Eigen::Vector2d x1 = t1 + Eigen::Vector2d(g(rng), g(rng)), x2 = t2 + Eigen::Vector2d(g(rng), g(rng));
    Eigen::Matrix3d tx;
    const Eigen::Vector3d tr = T_21.translation();
    tx << 0, -tr.z(), tr.y(), tr.z(), 0, -tr.x(), -tr.y(), tr.x(), 0;
    const Eigen::Matrix3d E = tx * T_21.rotation_matrix();
    Eigen::Vector2d y1, y2;
    optimal_correction<double>(E, x1, x2, &y1, &y2);
    const double constraint = std::abs(Eigen::Vector3d(y2.x(), y2.y(), 1).dot(E * Eigen::Vector3d(y1.x(), y1.y(), 1)));
    const double moved = (y1 - x1).squaredNorm() + (y2 - x2).squaredNorm();
    const double to_truth = (t1 - x1).squaredNorm() + (t2 - x2).squaredNorm();
    // The truth satisfies the constraint, so the optimum moves no farther (up to rounding); noise-free: no move.
    const double excess = std::max(0.0, moved - to_truth) / std::max(1e-12, to_truth);
    const auto t = triangulate_optimal(T_21, x1, x2);
    const double err = i % 2 ? 0.0 : (t.status == Status::ok ? rel(t.X, X1) : 1.0);
    return Trial{std::max(std::max(constraint * 1e3, excess * 1e-6), std::max(err, i % 2 ? 0.0 : moved)), 1e-9,
                 "constraint " + std::to_string(constraint) + ", excess " + std::to_string(excess)};
  });
}

TEST_CASE("triangulation: refinement on the reprojection error with distortion cameras, noise and an outlier") {
  const auto cam = camera::RadialTangentiald::make(458.654, 457.296, 367.215, 248.375, -0.28340811, 0.07395907,
                                                   0.00019359, 1.76187114e-05, 0, 752, 480);
  const auto fish = camera::KannalaBrandtd::make(190.978, 190.973, 254.932, 256.897, 0.00348, 0.000715, -0.00205,
                                                 0.000203, 512, 512);
  for (double sigma : {0.0, 0.5, 2.0}) {
    check_property("refine_point, sigma " + std::to_string(sigma), 1000, [&](auto& rng, int i) {
      const Scene s = scene(rng, 3 + i % 6, 3.0);
      std::normal_distribution<double> g(0, sigma);
      std::vector<PointObservation<camera::RadialTangentiald>> obs;
      std::vector<Eigen::Vector3d> noisy_b;
      for (std::size_t k = 0; k < s.b.size(); ++k) {
        PointObservation<camera::RadialTangentiald> o;
        o.camera = &cam;
        o.T_WC = s.T_WC[k];
        o.uv = cam.project(s.T_WC[k].inverse().act(s.X)) + Eigen::Vector2d(g(rng), g(rng));
        o.weight = sigma > 0 ? 1 / (sigma * sigma) : 1.0;
        obs.push_back(o);
        noisy_b.push_back(cam.unproject(o.uv));
      }
      const auto lin = triangulate_dlt(s.T_WC.data(), noisy_b.data(), int(noisy_b.size()));
      if (lin.status != Status::ok) return Trial{1, 0, "dlt: " + std::string(to_string(lin.status))};
      const auto r = refine_point(obs, lin.X);
      if (r.status != Status::ok) return Trial{1, 0, "refine: " + std::string(to_string(r.status))};
      // Never worse than the linear point on the reprojection error; noise-free: exact; noisy: near the truth
      // (depth error grows as σ·d²/(f·B): 20 m at 2–6 m baselines and f = 458 px).
      const double worse = std::max(0.0, r.summary.final_cost - r.summary.initial_cost);
      double B = 0;
      for (const auto& a : s.T_WC)
        for (const auto& b : s.T_WC) B = std::max(B, (a.translation() - b.translation()).norm());
      const double d = (s.T_WC[0].translation() - s.X).norm();
      const double err = (r.X - s.X).norm(), tol = sigma == 0 ? 1e-9 * d : 8 * sigma * d * d / (cam.fx * B);
      return Trial{std::max(worse, err / tol * 1e-9), 1e-9,
                   "error " + std::to_string(err) + " m, expected scale " + std::to_string(tol / 8) + " m"};
    });
  }
  // A fisheye view beyond 90° of its axis takes part like any other.
  const SE3d T0, T1(lie::SO3d(), Eigen::Vector3d(1, 0, 0));
  const Eigen::Vector3d X(0.5, 0.2, -0.1);  // behind both image planes, 95–100° from the axes
  std::vector<PointObservation<camera::KannalaBrandtd>> obs = {{&fish, T0, fish.project(T0.inverse().act(X)), 1},
                                                               {&fish, T1, fish.project(T1.inverse().act(X)), 1}};
  const auto r = refine_point(obs, X + Eigen::Vector3d(0.01, -0.01, 0.02));
  CHECK(r.status == Status::ok);
  CHECK((r.X - X).norm() < 1e-8);
  // A gross outlier among 6 views: Cauchy keeps the point near the truth, the plain loss does not.
  std::mt19937_64 rng(7);
  const Scene s = scene(rng, 6, 3.0);
  std::vector<PointObservation<camera::RadialTangentiald>> o6;
  for (std::size_t k = 0; k < 6; ++k) o6.push_back({&cam, s.T_WC[k], cam.project(s.T_WC[k].inverse().act(s.X)), 1});
  o6[2].uv += Eigen::Vector2d(40, -30);
  const auto plain = refine_point(o6, s.X + Eigen::Vector3d(0.05, 0, 0));
  const auto robust = refine_point(o6, s.X + Eigen::Vector3d(0.05, 0, 0), robust::Cauchy<double>{});
  CHECK(robust.status == Status::ok);
  CHECK(rel(robust.X, s.X) < 0.1 * rel(plain.X, s.X));
}

TEST_CASE("triangulation: degenerate configurations are statuses, not points") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const SE3d A, B(lie::SO3d(), Eigen::Vector3d(1, 0, 0));
  const Eigen::Vector3d fwd(0, 0, 1);
  // Zero baseline.
  CHECK(triangulate_midpoint(A, fwd, A, Eigen::Vector3d(0.1, 0, 1).normalized()).status == Status::degenerate);
  const SE3d same[2] = {A, A};
  const Eigen::Vector3d two[2] = {fwd, Eigen::Vector3d(0.1, 0, 1).normalized()};
  CHECK(triangulate_dlt(same, two, 2).status == Status::degenerate);
  // Parallel rays, and rays nearly so (a point 10 km away on a 1 m baseline).
  CHECK(triangulate_midpoint(A, fwd, B, fwd).status == Status::low_parallax);
  const Eigen::Vector3d far(0.5, 0, 1e4);
  const auto t = triangulate_midpoint(A, far.normalized(), B, (far - B.translation()).normalized());
  CHECK(t.status == Status::low_parallax);
  CHECK(t.parallax < 1e-3);
  const SE3d ab[2] = {A, B};
  const Eigen::Vector3d par[2] = {fwd, fwd};
  CHECK(triangulate_dlt(ab, par, 2).status == Status::degenerate);
  // Behind the cameras: rays that meet behind both.
  const Eigen::Vector3d back = Eigen::Vector3d(0.5, 0, -2);
  CHECK(triangulate_midpoint(A, (-back).normalized(), B, (B.translation() - back).normalized()).status ==
        Status::behind_camera);
  // Non-finite input, a single view, no baseline in rectified stereo.
  CHECK(triangulate_midpoint(A, Eigen::Vector3d(nan, 0, 1), B, fwd).status == Status::invalid_input);
  CHECK(triangulate_dlt(ab, par, 1).status == Status::degenerate);
  const Eigen::Vector3d bad[2] = {fwd, Eigen::Vector3d::Zero()};
  CHECK(triangulate_dlt(ab, bad, 2).status == Status::invalid_input);
  CHECK(triangulate_optimal(B, Eigen::Vector2d(nan, 0), Eigen::Vector2d(0, 0)).status == Status::invalid_input);
  std::vector<PointObservation<camera::Pinholed>> one;
  CHECK(refine_point(one, Eigen::Vector3d(0, 0, 1)).status == Status::degenerate);
}

TEST_CASE("triangulation: rectified stereo from the disparity, in float and double") {
  const auto left = camera::Pinholed::make(400, 400, 320, 240, 640, 480);
  const double B = 0.12;
  check_property("rectified stereo", 1000, [&](auto& rng, int) {
    std::uniform_real_distribution<double> u(-2, 2), z(0.5, 30);
    const Eigen::Vector3d X(u(rng), u(rng), z(rng));
    const Eigen::Vector2d l = left.project(X), r = left.project(X - Eigen::Vector3d(B, 0, 0));
    const auto t = triangulate_rectified(left, B, l, l.x() - r.x());
    const auto tf = triangulate_rectified(camera::Pinholef::make(400, 400, 320, 240, 640, 480), float(B),
                                          Eigen::Vector2f(l.cast<float>()), float(l.x() - r.x()));
    const bool ok = t.status == Status::ok && tf.status == Status::ok;
    return Trial{ok ? std::max(rel(t.X, X), 1e-9 / 5e-3 * rel(tf.X.cast<double>(), X)) : 1.0, 1e-9, "stereo"};
  });
  CHECK(triangulate_rectified(left, B, Eigen::Vector2d(300, 200), 0.0).status == Status::low_parallax);
  CHECK(triangulate_rectified(left, B, Eigen::Vector2d(300, 200), 1e-5).status == Status::low_parallax);
  CHECK(triangulate_rectified(left, B, Eigen::Vector2d(300, 200), -1.0).status == Status::behind_camera);
  CHECK(triangulate_rectified(left, 0.0, Eigen::Vector2d(300, 200), 1.0).status == Status::invalid_input);
}
