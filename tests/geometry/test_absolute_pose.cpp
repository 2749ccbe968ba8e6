// PnP: P3P and EPnP on bearings, the pose refinement's Jacobians, and RANSAC PnP through outliers — noise-free
// exactness, graceful degradation with noise, every degenerate configuration reported (1000 seeded trials per
// property; P3P in float and double).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "rayslam/camera/camera.hpp"
#include "rayslam/core/error.hpp"
#include "rayslam/geometry/absolute_pose.hpp"
#include "support/property.hpp"

using namespace rayslam;
using namespace rayslam::geometry;
using rayslam_test::check_property;
using rayslam_test::Trial;
using lie::SE3d;
using Eigen::Vector2d;
using Eigen::Vector3d;

namespace {

/// A random camera pose T_CW and n world points in front of it: bearings within `half_fov` of the axis, depths in
/// [0.5, 10] (planar: on a random plane crossing the view).
struct PnPCase {
  SE3d T_CW;
  std::vector<Vector3d> X, f;
};

template <class Rng>
PnPCase make_case(Rng& rng, int n, double half_fov = 0.8, bool planar = false) {
  std::uniform_real_distribution<double> u(-1, 1), depth(0.5, 10);
  PnPCase c;
  c.T_CW = SE3d::sample_uniform(rng, 5.0);
  const SE3d T_WC = c.T_CW.inverse();
  const Vector3d nrm = Vector3d(u(rng), u(rng), 2 + u(rng)).normalized();  // plane n·P = d in the camera frame
  const double d = depth(rng);
  for (int i = 0; i < n; ++i) {
    Vector3d b;
    do b = Vector3d(u(rng), u(rng), 1.0);
    while (std::atan(b.head<2>().norm()) > half_fov || (planar && nrm.dot(b.normalized()) < 0.2));
    b.normalize();
    const double lambda = planar ? d / nrm.dot(b) : depth(rng);
    c.f.push_back(b);
    c.X.push_back(T_WC.act(lambda * b));
  }
  return c;
}

double rotation_error(const SE3d& a, const SE3d& b) { return (a.so3().inverse() * b.so3()).log().norm(); }
double translation_error(const SE3d& a, const SE3d& b) {
  return (a.translation() - b.translation()).norm() / std::max(1.0, b.translation().norm());
}
double pose_error(const SE3d& a, const SE3d& b) { return std::max(rotation_error(a, b), translation_error(a, b)); }

template <class S>
double best_p3p_error(const PnPCase& c, int* nsol = nullptr) {
  using V3 = Eigen::Matrix<S, 3, 1>;
  const V3 f[3] = {c.f[0].cast<S>(), c.f[1].cast<S>(), c.f[2].cast<S>()};
  const V3 X[3] = {c.X[0].cast<S>(), c.X[1].cast<S>(), c.X[2].cast<S>()};
  Eigen::Matrix<S, 3, 3> R[4];
  V3 t[4];
  const int n = p3p(f, X, R, t);
  if (nsol) *nsol = n;
  double best = std::numeric_limits<double>::infinity();
  for (int k = 0; k < n; ++k) {
    const SE3d T(Eigen::Quaterniond(R[k].template cast<double>()).normalized(), t[k].template cast<double>());
    best = std::min(best, pose_error(T, c.T_CW));
  }
  return best;
}

}  // namespace

TEST_CASE("P3P: noise-free samples give the true pose among at most four, to 1e-9 (float 1e-4: its input rounding, amplified by the geometry)") {
  check_property("p3p double", 1000, [](std::mt19937_64& rng, int) {
    const PnPCase c = make_case(rng, 3);
    int n = 0;
    const double e = best_p3p_error<double>(c, &n);
    return Trial{e, 1e-9, "solutions " + std::to_string(n)};
  });
  check_property("p3p float", 1000, [](std::mt19937_64& rng, int) {
    const PnPCase c = make_case(rng, 3);
    return Trial{best_p3p_error<float>(c), 1e-4, "float"};
  });
  // Wide angles (fisheyes): bearings up to 85° from the axis.
  check_property("p3p wide", 1000, [](std::mt19937_64& rng, int) {
    const PnPCase c = make_case(rng, 3, 85 * M_PI / 180);
    return Trial{best_p3p_error<double>(c), 1e-9, "wide"};
  });
}

TEST_CASE("P3P: degenerate samples give no pose") {
  std::mt19937_64 rng(3);
  PnPCase c = make_case(rng, 3);
  Eigen::Matrix3d R[4];
  Vector3d t[4];
  auto run = [&](const PnPCase& k) { return p3p(k.f.data(), k.X.data(), R, t); };
  PnPCase col = c;  // colinear world points
  col.X[2] = col.X[0] + 2.0 * (col.X[1] - col.X[0]);
  CHECK(run(col) == 0);
  PnPCase coin = c;
  coin.X[1] = coin.X[0];
  CHECK(run(coin) == 0);
  PnPCase nan = c;
  nan.f[1].x() = std::nan("");
  CHECK(run(nan) == 0);
  PnPCase zero = c;
  zero.f[2].setZero();
  CHECK(run(zero) == 0);
  PnPCase inf = c;
  inf.X[0].y() = std::numeric_limits<double>::infinity();
  CHECK(run(inf) == 0);
}

TEST_CASE("EPnP: noise-free points give the exact pose, general and planar, from 4 to 200 points") {
  check_property("epnp general", 1000, [](std::mt19937_64& rng, int) {
    const int n = std::uniform_int_distribution<int>(6, 200)(rng);
    const PnPCase c = make_case(rng, n);
    SE3d T;
    const Status st = epnp(c.f.data(), c.X.data(), n, &T);
    return Trial{st == Status::ok ? pose_error(T, c.T_CW) : 1e9, 1e-9, "n " + std::to_string(n)};
  });
  check_property("epnp planar", 1000, [](std::mt19937_64& rng, int) {
    const int n = std::uniform_int_distribution<int>(4, 200)(rng);
    const PnPCase c = make_case(rng, n, 0.8, true);
    SE3d T;
    const Status st = epnp(c.f.data(), c.X.data(), n, &T);
    return Trial{st == Status::ok ? pose_error(T, c.T_CW) : 1e9, 1e-9, "planar n " + std::to_string(n)};
  });
  std::mt19937_64 rng(5);
  const PnPCase c = make_case(rng, 4);
  SE3d T;
  CHECK(epnp(c.f.data(), c.X.data(), 3, &T) == Status::too_few_matches);
  PnPCase col = c;
  for (int i = 0; i < 4; ++i) col.X[std::size_t(i)] = col.X[0] + i * Vector3d(1, 2, 3);
  CHECK(epnp(col.f.data(), col.X.data(), 4, &T) == Status::degenerate);
  PnPCase nan = c;
  nan.X[2].z() = std::nan("");
  CHECK(epnp(nan.f.data(), nan.X.data(), 4, &T) == Status::invalid_input);
}

TEST_CASE("Pose residuals: analytic Jacobians against central differences through the left update") {
  const auto cam = camera::RadialTangential<double>::make(460, 455, 320, 240, -0.28, 0.07, 2e-4, 1e-5, 0.0, 640, 480);
  check_property("pose residual jacobians", 1000, [&](std::mt19937_64& rng, int) {
    const PnPCase c = make_case(rng, 1, 0.5);
    std::vector<Vector2d> uv{Vector2d(300, 200)};
    const ReprojectionResidual<camera::RadialTangential<double>> rp(cam, uv);
    const BearingResidual rb(std::vector<Vector3d>{(c.f[0] + Vector3d(0.01, -0.02, 0)).normalized()});
    double worst = 0;
    auto check = [&](const auto& res) {
      Eigen::Matrix<double, 3, 6> Ja;
      Matrix23d Jr;
      Vector2d r;
      const Vector3d P = c.T_CW.act(c.X[0], &Ja);
      if (!res.evaluate(0, P, &r, &Jr)) return;
      const Eigen::Matrix<double, 2, 6> J = Jr * Ja;
      for (int k = 0; k < 6; ++k) {
        const double h = 1e-6;
        Eigen::Matrix<double, 6, 1> d = Eigen::Matrix<double, 6, 1>::Zero();
        d[k] = h;
        Vector2d rp_, rm_;
        res.evaluate(0, (SE3d::exp(d) * c.T_CW).act(c.X[0]), &rp_, nullptr);
        res.evaluate(0, (SE3d::exp(-d) * c.T_CW).act(c.X[0]), &rm_, nullptr);
        const Vector2d num = (rp_ - rm_) / (2 * h);
        worst = std::max(worst, (num - J.col(k)).norm() / std::max(1.0, J.col(k).norm()));
      }
    };
    check(rp);
    check(rb);
    return Trial{worst, 1e-6, "jacobian"};
  });
}

namespace {

/// A PnP problem in pixels: n points seen by `cam` at T_CW, noise σ px, a share of outliers (uniform pixels).
template <class Cam, class Rng>
void make_pixels(const Cam& cam, const PnPCase& c, double sigma, double outliers, Rng& rng, std::vector<Vector2d>* uv,
                 std::vector<std::uint8_t>* is_out) {
  std::normal_distribution<double> g(0, 1);
  std::uniform_real_distribution<double> u(0, 1);
  uv->clear(), is_out->clear();
  // Exactly round(outliers·n) outliers, at random places at least 10 px (above every threshold used here) from the
  // true projection: a random pixel that lands within the threshold is an inlier of the true pose, not an outlier.
  const std::size_t n = c.X.size(), n_out = std::size_t(std::lround(outliers * double(n)));
  std::vector<std::uint8_t> flag(n, 0);
  std::fill(flag.begin(), flag.begin() + long(n_out), 1);
  std::shuffle(flag.begin(), flag.end(), rng);
  for (std::size_t i = 0; i < n; ++i) {
    const bool o = flag[i];
    is_out->push_back(o);
    const Vector2d truth = cam.project(c.T_CW.act(c.X[i]));
    Vector2d p = truth + sigma * Vector2d(g(rng), g(rng));
    while (o && (p - truth).norm() < 10.0) {
      const double x = u(rng) * cam.width;
      p = Vector2d(x, u(rng) * cam.height);
    }
    uv->push_back(p);
  }
}

/// Half the cost ½Σ‖π(T·X) − uv‖² over the flagged observations.
template <class Cam>
double reprojection_cost(const Cam& cam, const SE3d& T, const std::vector<Vector3d>& X, const std::vector<Vector2d>& uv,
                         const std::vector<std::uint8_t>& use) {
  double F = 0;
  for (std::size_t i = 0; i < X.size(); ++i)
    if (use[i]) F += 0.5 * (cam.project(T.act(X[i])) - uv[i]).squaredNorm();
  return F;
}

}  // namespace

TEST_CASE("RANSAC PnP: exact without noise through 0, 30 and 60 % outliers, every true inlier found") {
  const auto cam = camera::Pinhole<double>::make(500, 500, 320, 240, 640, 480);
  for (double out : {0.0, 0.3, 0.6}) {
    check_property("pnp ransac exact " + std::to_string(out), 1000, [&](std::mt19937_64& rng, int) {
      const int n = std::uniform_int_distribution<int>(20, 150)(rng);
      const PnPCase c = make_case(rng, n, 0.55);
      std::vector<Vector2d> uv;
      std::vector<std::uint8_t> is_out;
      make_pixels(cam, c, 0.0, out, rng, &uv, &is_out);
      AbsolutePoseParams prm;
      prm.ransac.threshold = 1.0;
      prm.ransac.seed = rng();
      const AbsolutePose r = estimate_pose(cam, uv, c.X, prm);
      int missed = 0;
      for (int i = 0; i < n; ++i) missed += !is_out[std::size_t(i)] && !r.inliers[std::size_t(i)];
      const double e = r.status == Status::ok ? pose_error(r.T_CW, c.T_CW) : 1e9;
      return Trial{e + missed, 1e-9, "n " + std::to_string(n) + " missed " + std::to_string(missed)};
    });
  }
}

TEST_CASE("RANSAC PnP with noise: the refined pose explains its inliers at least as well as the truth") {
  const auto cam = camera::KannalaBrandt<double>::make(190, 190, 256, 256, 0.003, 0.02, -0.015, 0.004, 512, 512);
  for (double out : {0.0, 0.3, 0.6}) {
    check_property("pnp ransac noise " + std::to_string(out), 1000, [&](std::mt19937_64& rng, int) {
      const int n = std::uniform_int_distribution<int>(30, 150)(rng);
      const PnPCase c = make_case(rng, n, 1.2);
      std::vector<Vector2d> uv;
      std::vector<std::uint8_t> is_out;
      const double sigma = 0.5;
      make_pixels(cam, c, sigma, out, rng, &uv, &is_out);
      AbsolutePoseParams prm;
      prm.ransac.threshold = 3.0;  // 6σ
      prm.ransac.seed = rng();
      const robust::NoLoss<double> ls;
      const AbsolutePose r = estimate_pose(cam, uv, c.X, prm, nullptr, &ls);
      if (r.status != Status::ok) return Trial{1e9, 0, "status"};
      // The least-squares optimum on its inliers costs no more than the true pose there; the pose error stays
      // within a few σ/f/√n of the truth.
      const double F = reprojection_cost(cam, r.T_CW, c.X, uv, r.inliers);
      const double F_true = reprojection_cost(cam, c.T_CW, c.X, uv, r.inliers);
      const double excess = std::max(0.0, F - F_true) / std::max(1.0, F_true);
      const double bound = 40 * sigma / 190 / std::sqrt(double(n) * (1 - out));
      return Trial{excess + (pose_error(r.T_CW, c.T_CW) > bound ? 1.0 : 0.0), 1e-9,
                   "pose error " + std::to_string(pose_error(r.T_CW, c.T_CW)) + " bound " + std::to_string(bound)};
    });
  }
}

TEST_CASE("RANSAC PnP on bearings, with a prior, and on bad input") {
  std::mt19937_64 rng(11);
  const PnPCase c = make_case(rng, 60, 1.4);
  AbsolutePoseParams prm;
  prm.ransac.threshold = 1e-3;
  const AbsolutePose r = estimate_pose_bearings(c.f, c.X, prm);
  REQUIRE(r.status == Status::ok);
  CHECK(pose_error(r.T_CW, c.T_CW) < 1e-9);
  CHECK(r.num_inliers == 60);
  // A prior at the truth wins at once: the stopping rule needs no sample.
  const AbsolutePose rp = estimate_pose_bearings(c.f, c.X, prm, &c.T_CW);
  CHECK(rp.iterations == 0);
  CHECK(pose_error(rp.T_CW, c.T_CW) < 1e-9);

  const auto cam = camera::Pinhole<double>::make(500, 500, 320, 240, 640, 480);
  std::vector<Vector2d> uv;
  for (const auto& X : c.X) uv.push_back(cam.project(c.T_CW.act(X)));
  // Too few points; mismatched sizes; NaN pixels count as outliers; colinear points; all outliers.
  CHECK(estimate_pose(cam, std::vector<Vector2d>(uv.begin(), uv.begin() + 3),
                      std::vector<Vector3d>(c.X.begin(), c.X.begin() + 3)).status == Status::too_few_matches);
  CHECK_THROWS_AS(estimate_pose(cam, uv, std::vector<Vector3d>(c.X.begin(), c.X.begin() + 5)), Error);
  std::vector<Vector2d> bad = uv;
  for (int i = 0; i < 10; ++i) bad[std::size_t(i)].x() = std::nan("");
  const AbsolutePose rn = estimate_pose(cam, bad, c.X);
  REQUIRE(rn.status == Status::ok);
  CHECK(rn.num_inliers == 50);
  CHECK(pose_error(rn.T_CW, c.T_CW) < 1e-9);
  std::vector<Vector3d> line;
  std::vector<Vector2d> line_uv;
  for (int i = 0; i < 20; ++i) {
    line.push_back(c.T_CW.inverse().act(Vector3d(0.1 * i - 1, 0.05 * i, 3 + 0.1 * i)));
    line_uv.push_back(cam.project(c.T_CW.act(line.back())));
  }
  CHECK(estimate_pose(cam, line_uv, line).status == Status::degenerate);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<Vector2d> noise_uv;
  for (std::size_t i = 0; i < c.X.size(); ++i) noise_uv.push_back(Vector2d(640 * u(rng), 480 * u(rng)));
  AbsolutePoseParams capped;
  capped.ransac.max_iterations = 500;
  const AbsolutePose ro = estimate_pose(cam, noise_uv, c.X, capped);
  CHECK(ro.iterations <= 500);
  CHECK(ro.T_CW.params().allFinite());
  AbsolutePoseParams neg;
  neg.ransac.threshold = -1;
  CHECK(estimate_pose(cam, uv, c.X, neg).status == Status::invalid_input);
  AbsolutePoseParams no_rounds;
  no_rounds.refine_rounds = 0;
  CHECK(estimate_pose(cam, uv, c.X, no_rounds).status == Status::invalid_input);
  no_rounds.refine = false;  // no refinement asked for: the rounds do not matter
  CHECK(estimate_pose(cam, uv, c.X, no_rounds).status == Status::ok);
}
