// The fundamental matrix (7- and 8-point on pixels), the homography (4-point, DLT, decomposition) and two-view
// initialisation with ORB-SLAM's model selection — noise-free exactness, RANSAC through outliers, graceful
// degradation with noise, and the degenerate configurations (planar scenes for F, colinear points for H, pure
// rotation, ambiguous planes, bad input) reported (1000 seeded trials per property).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "geometry/two_view_case.hpp"
#include "rayslam/core/error.hpp"
#include "rayslam/geometry/fundamental.hpp"
#include "rayslam/geometry/homography.hpp"
#include "rayslam/geometry/two_view_init.hpp"
#include "support/property.hpp"

using namespace rayslam;
using namespace rayslam::geometry;
using namespace rayslam_test;
using Eigen::Matrix3d;
using Eigen::Vector2d;
using Eigen::Vector3d;

namespace {

/// A pinhole (f = 500 px, 640×480) for the pixel-based models.
const Matrix3d& K() {
  static const Matrix3d k = (Matrix3d() << 500, 0, 320, 0, 500, 240, 0, 0, 1).finished();
  return k;
}
Vector2d pixel(const Vector3d& f) { return (K() * f).hnormalized(); }
std::vector<Vector2d> pixels(const std::vector<Vector3d>& f) {
  std::vector<Vector2d> x;
  for (const Vector3d& b : f) x.push_back(pixel(b));
  return x;
}

Matrix3d true_fundamental(const SE3d& T) {
  const Matrix3d F = K().inverse().transpose() * true_essential(T) * K().inverse();
  return F / F.norm();
}

/// The largest Sampson error (px) of the correspondences under F.
double max_sampson_px(const Matrix3d& F, const std::vector<Vector2d>& x1, const std::vector<Vector2d>& x2) {
  double e = 0;
  for (std::size_t i = 0; i < x1.size(); ++i) e = std::max(e, std::sqrt(fundamental_sampson_error2(F, x1[i], x2[i])));
  return e;
}

/// The largest transfer error (px, either way) of the correspondences under H.
double max_transfer_px(const Matrix3d& H, const std::vector<Vector2d>& x1, const std::vector<Vector2d>& x2) {
  HomographyModel m;
  if (!make_homography_model(H, x1[0], x2[0], &m)) return 1e9;
  double e = 0;
  for (std::size_t i = 0; i < x1.size(); ++i) {
    double f, b;
    homography_transfer_errors2(m, x1[i], x2[i], &f, &b);
    e = std::max(e, std::sqrt(std::max(f, b)));
  }
  return e;
}

/// Replaces a fraction `out` of the second view's points by random pixels at least `min_px` off the true model
/// (residual(i) measures that); returns the outlier flags.
template <class Residual>
std::vector<std::uint8_t> corrupt(std::mt19937_64& rng, double out, double min_px, std::vector<Vector2d>& x2,
                                  Residual residual) {
  const std::size_t n = x2.size();
  std::vector<std::uint8_t> is_out(n, 0);
  std::fill(is_out.begin(), is_out.begin() + std::lround(out * double(n)), 1);
  std::shuffle(is_out.begin(), is_out.end(), rng);
  std::uniform_real_distribution<double> u(0, 640), v(0, 480);
  for (std::size_t i = 0; i < n; ++i) {
    if (!is_out[i]) continue;
    const Vector2d exact = x2[i];
    int k = 0;
    do x2[i] = Vector2d(u(rng), v(rng)); while (residual(i) < min_px && ++k < 1000);
    if (k == 1000) is_out[i] = 0, x2[i] = exact;  // no such pixel (a point at the epipole): it stays an inlier
  }
  return is_out;
}

int missed_inliers(const std::vector<std::uint8_t>& is_out, const std::vector<std::uint8_t>& found) {
  int m = 0;
  for (std::size_t i = 0; i < is_out.size(); ++i) m += !is_out[i] && !found[i];
  return m;
}

}  // namespace

TEST_CASE("7-point: noise-free samples give the true fundamental matrix among at most three") {
  check_property("fundamental 7pt", 1000, [](std::mt19937_64& rng, int) {
    const TwoViewCase c = make_case(rng, 40);
    const std::vector<Vector2d> x1 = pixels(c.f1), x2 = pixels(c.f2);
    Matrix3d F[3];
    const int n = fundamental_7pt(x1.data(), x2.data(), F);
    double best = 1e9;
    for (int k = 0; k < n; ++k) best = std::min(best, max_sampson_px(F[k], x1, x2));  // all 40, not just the 7
    return Trial{best, 1e-7, "solutions " + std::to_string(n)};
  });
}

TEST_CASE("Eight-point: exact without noise on pixels, a planar scene and coincident points are degenerate") {
  check_property("fundamental 8pt", 1000, [](std::mt19937_64& rng, int) {
    const int n = std::uniform_int_distribution<int>(8, 200)(rng);
    const TwoViewCase c = make_case(rng, n);
    const std::vector<Vector2d> x1 = pixels(c.f1), x2 = pixels(c.f2);
    Matrix3d F;
    if (fundamental_8pt(x1.data(), x2.data(), n, &F) != Status::ok) return Trial{1e9, 0, "status"};
    const double e = std::min((F - true_fundamental(c.T_21)).norm(), (F + true_fundamental(c.T_21)).norm());
    return Trial{std::max(e, max_sampson_px(F, x1, x2)), 1e-9, "n " + std::to_string(n)};
  });
  std::mt19937_64 rng(3);
  TwoViewCase c = make_case(rng, 30);
  Vector3d nrm;
  double d;
  put_on_plane(rng, c, 30, &nrm, &d);
  const std::vector<Vector2d> x1 = pixels(c.f1), x2 = pixels(c.f2);
  Matrix3d F;
  CHECK(fundamental_8pt(x1.data(), x2.data(), 30, &F) == Status::degenerate);
  CHECK(fundamental_8pt(x1.data(), x2.data(), 7, &F) == Status::too_few_matches);
  std::vector<Vector2d> same(10, x1[0]);
  CHECK(fundamental_8pt(same.data(), x2.data(), 10, &F) == Status::degenerate);
  Matrix3d F3[3];
  CHECK(fundamental_7pt(same.data(), x2.data(), F3) == 0);
  std::vector<Vector2d> bad = x1;
  bad[2].y() = std::nan("");
  CHECK(fundamental_8pt(bad.data(), x2.data(), 30, &F) == Status::invalid_input);
  CHECK(fundamental_7pt(bad.data(), x2.data(), F3) == 0);
}

TEST_CASE("RANSAC fundamental: exact without noise through 0, 30 and 50 % outliers, every true inlier found") {
  for (double out : {0.0, 0.3, 0.5}) {
    // (7-point samples at 50 % outliers need ≈ 880 draws: fewer trials there keep the suite short.)
    check_property("fundamental ransac " + std::to_string(out), out > 0.4 ? 200 : 1000, [&](std::mt19937_64& rng, int) {
      const int n = std::uniform_int_distribution<int>(30, 100)(rng);
      const TwoViewCase c = make_case(rng, n);
      const std::vector<Vector2d> x1 = pixels(c.f1);
      std::vector<Vector2d> x2 = pixels(c.f2);
      const Matrix3d Ft = true_fundamental(c.T_21);
      const std::vector<std::uint8_t> is_out = corrupt(rng, out, 10, x2, [&](std::size_t i) {
        return std::sqrt(fundamental_sampson_error2(Ft, x1[i], x2[i]));
      });
      RansacParams prm;
      prm.threshold = 1.0;
      prm.seed = rng();
      const RansacResult<Matrix3d> r = estimate_fundamental(x1, x2, prm);
      if (r.status != Status::ok) return Trial{1e9, 0, std::string("status ") + to_string(r.status)};
      std::vector<Vector2d> in1, in2;
      for (int i = 0; i < n; ++i)
        if (!is_out[std::size_t(i)]) in1.push_back(x1[std::size_t(i)]), in2.push_back(x2[std::size_t(i)]);
      const int missed = missed_inliers(is_out, r.inliers);
      return Trial{max_sampson_px(r.model, in1, in2) + missed, 1e-9, "n " + std::to_string(n) + " missed " +
                                                                      std::to_string(missed)};
    });
  }
  // NaN pixels are outliers; 100 % outliers end at the cap with a finite model.
  std::mt19937_64 rng(5);
  const TwoViewCase c = make_case(rng, 40);
  const std::vector<Vector2d> x1 = pixels(c.f1);
  std::vector<Vector2d> x2 = pixels(c.f2);
  x2[3].x() = std::nan("");
  RansacParams prm;
  const RansacResult<Matrix3d> rn = estimate_fundamental(x1, x2, prm);
  REQUIRE(rn.status == Status::ok);
  CHECK(rn.num_inliers == 39);
  CHECK(!rn.inliers[3]);
  std::uniform_real_distribution<double> u(0, 640);
  for (auto& x : x2) x = Vector2d(u(rng), u(rng));
  prm.max_iterations = 200;
  const RansacResult<Matrix3d> ro = estimate_fundamental(x1, x2, prm);
  CHECK(ro.iterations <= 200);
  CHECK(ro.model.allFinite());
  CHECK_THROWS_AS(estimate_fundamental(x1, std::vector<Vector2d>(3), prm), Error);
}

TEST_CASE("Homography: 4-point and DLT exact without noise, colinear points are degenerate") {
  check_property("homography 4pt + dlt", 1000, [](std::mt19937_64& rng, int) {
    TwoViewCase c = make_case(rng, 1);
    Vector3d nrm;
    double d;
    const int n = std::uniform_int_distribution<int>(8, 100)(rng);
    put_on_plane(rng, c, std::max(n, 20), &nrm, &d);
    const std::vector<Vector2d> x1 = pixels(c.f1), x2 = pixels(c.f2);
    Matrix3d H4, Hd;
    if (!homography_4pt(x1.data(), x2.data(), &H4)) return Trial{1e9, 0, "4pt rejected a valid sample"};
    if (homography_dlt(x1.data(), x2.data(), n, &Hd) != Status::ok) return Trial{1e9, 0, "dlt status"};
    // The 4-point model extrapolates from its sample to every other point of the plane.
    double e = std::max(max_transfer_px(H4, x1, x2) / 100, max_transfer_px(Hd, x1, x2));
    // On bearings: the calibrated homography R + t·nᵀ/d itself, up to scale.
    const Matrix3d Ht = geometry::detail::unit_frobenius(c.T_21.rotation_matrix() + c.T_21.translation() / d * nrm.transpose());
    Matrix3d B4, Bd;
    if (!homography_4pt(c.f1.data(), c.f2.data(), &B4)) return Trial{1e9, 0, "4pt on bearings rejected a valid sample"};
    if (homography_dlt(c.f1.data(), c.f2.data(), n, &Bd) != Status::ok) return Trial{1e9, 0, "dlt on bearings"};
    for (const Matrix3d& B : {B4, Bd}) e = std::max(e, std::min((B - Ht).norm(), (B + Ht).norm()));
    return Trial{e, 1e-9, "n " + std::to_string(n)};
  });
  std::vector<Vector2d> line = {{0, 0}, {1, 1}, {2, 2}, {5, 1}, {3, 3}}, other = {{0, 0}, {1, 0}, {0, 1}, {1, 1}, {2, 3}};
  Matrix3d H;
  CHECK(!homography_4pt(line.data(), other.data(), &H));        // three of the four colinear
  CHECK(homography_dlt(line.data(), line.data(), 3, &H) == Status::too_few_matches);
  std::vector<Vector2d> l5 = {{0, 0}, {1, 1}, {2, 2}, {3, 3}, {4, 4}};
  CHECK(homography_dlt(l5.data(), l5.data(), 5, &H) == Status::degenerate);
  // A sample whose fourth point lands on the other side of a line no scene in front of both cameras could give.
  std::vector<Vector2d> sq = {{0, 0}, {1, 0}, {0, 1}, {1, 1}}, flipped = {{0, 0}, {1, 0}, {0, 1}, {-1, -1}};
  CHECK(!homography_4pt(sq.data(), flipped.data(), &H));
  CHECK(homography_4pt(sq.data(), sq.data(), &H));
}

TEST_CASE("Homography decomposition: the true motion and plane are among the eight, to 1e-9") {
  check_property("homography decomposition", 1000, [](std::mt19937_64& rng, int) {
    TwoViewCase c = make_case(rng, 1, std::uniform_real_distribution<double>(0.05, 2)(rng));
    Vector3d nrm;
    double d;
    put_on_plane(rng, c, 1, &nrm, &d);
    const double scale = std::uniform_real_distribution<double>(-3, 3)(rng);
    const Matrix3d H = scale * (c.T_21.rotation_matrix() + c.T_21.translation() / d * nrm.transpose());
    HomographyMotion m[8];
    const int k = decompose_homography(H, m);
    double best = 1e9;
    for (int i = 0; i < k; ++i)
      best = std::min(best, (m[i].R - c.T_21.rotation_matrix()).norm() + (m[i].t - c.T_21.translation() / d).norm() +
                                (m[i].n - nrm).norm());
    return Trial{std::abs(scale) < 1e-3 ? 0 : best, 1e-9, "solutions " + std::to_string(k)};
  });
  // A rotation up to scale: one motion without translation.
  HomographyMotion m[8];
  const Matrix3d R = Eigen::AngleAxisd(0.3, Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  REQUIRE(decompose_homography(-2.5 * R, m) == 1);
  CHECK((m[0].R - R).norm() < 1e-12);
  CHECK(m[0].t.norm() == 0);
  CHECK(decompose_homography(Matrix3d::Zero(), m) == 0);
  CHECK(decompose_homography(Matrix3d::Constant(std::nan("")), m) == 0);
}

TEST_CASE("RANSAC homography: exact without noise through 0, 30 and 60 % outliers, every true inlier found") {
  for (double out : {0.0, 0.3, 0.6}) {
    check_property("homography ransac " + std::to_string(out), 1000, [&](std::mt19937_64& rng, int) {
      TwoViewCase c = make_case(rng, 1);
      Vector3d nrm;
      double d;
      const int n = std::uniform_int_distribution<int>(20, 100)(rng);
      put_on_plane(rng, c, n, &nrm, &d);
      const std::vector<Vector2d> x1 = pixels(c.f1);
      std::vector<Vector2d> x2 = pixels(c.f2);
      const std::vector<Vector2d> exact = x2;
      const Matrix3d Ht = K() * (c.T_21.rotation_matrix() + c.T_21.translation() / d * nrm.transpose()) * K().inverse();
      HomographyModel mt;
      make_homography_model(Ht, x1[0], x2[0], &mt);
      const std::vector<std::uint8_t> is_out = corrupt(rng, out, 10, x2, [&](std::size_t i) {
        double f, b;
        homography_transfer_errors2(mt, x1[i], x2[i], &f, &b);
        return std::sqrt(std::max(f, b));
      });
      RansacParams prm;
      prm.threshold = 1.0;
      prm.seed = rng();
      const RansacResult<HomographyModel> r = estimate_homography(x1, x2, prm);
      if (r.status != Status::ok) return Trial{1e9, 0, std::string("status ") + to_string(r.status)};
      std::vector<Vector2d> in1, in2;
      for (int i = 0; i < n; ++i)
        if (!is_out[std::size_t(i)]) in1.push_back(x1[std::size_t(i)]), in2.push_back(exact[std::size_t(i)]);
      const int missed = missed_inliers(is_out, r.inliers);
      return Trial{max_transfer_px(r.model.H, in1, in2) + missed, 1e-9, "missed " + std::to_string(missed)};
    });
  }
}

TEST_CASE("Two-view initialisation picks the epipolar model for a 3D scene and the homography for a plane") {
  for (TwoViewModel epi : {TwoViewModel::essential, TwoViewModel::fundamental}) {
    check_property(std::string("init 3D scene ") + to_string(epi), 1000, [&](std::mt19937_64& rng, int) {
      const TwoViewCase c = make_case(rng, std::uniform_int_distribution<int>(40, 150)(rng));
      TwoViewInitParams prm;
      prm.epipolar = epi;
      prm.seed = rng();
      const TwoViewInitialisation r = initialize_two_view(c.f1, c.f2, prm);
      if (r.pose.status != Status::ok) return Trial{1e9, 0, std::string("status ") + to_string(r.pose.status)};
      if (r.model != epi) return Trial{1e9, 0, "R_H " + std::to_string(r.homography_ratio)};
      double depth_err = 0;
      for (std::size_t i = 0; i < c.X.size(); ++i)
        depth_err = std::max(depth_err, r.pose.inliers[i] ? (r.pose.points[i] - c.X[i]).norm() / c.X[i].norm() : 1.0);
      const double e = rotation_error(r.pose.T_21, c.T_21) + direction_error(r.pose.T_21, c.T_21) + depth_err;
      return Trial{e, 1e-8, "R_H " + std::to_string(r.homography_ratio)};
    });
  }
  int ok = 0, ambiguous = 0;
  check_property("init planar scene", 1000, [&](std::mt19937_64& rng, int) {
    TwoViewCase c = make_case(rng, 1, 1.0, 0.9);
    Vector3d nrm;
    double d;
    put_on_plane(rng, c, std::uniform_int_distribution<int>(40, 150)(rng), &nrm, &d, 0.9);
    TwoViewInitParams prm;
    prm.seed = rng();
    const TwoViewInitialisation r = initialize_two_view(c.f1, c.f2, prm);
    if (r.model != TwoViewModel::homography) return Trial{1e9, 0, "R_H " + std::to_string(r.homography_ratio)};
    // ‖t‖ = 1 fixes the scale: the plane's distance is d over the baseline.
    const auto error = [&](const SE3d& T, const Vector3d& n) {
      return rotation_error(T, c.T_21) + direction_error(T, c.T_21) + (n - nrm).norm();
    };
    if (r.pose.status == Status::degenerate) {  // two decompositions fit: the truth is one of them
      ++ambiguous;
      const double e = std::min(error(r.pose.T_21, r.plane_normal), error(r.alternative_T_21, r.alternative_plane_normal));
      return Trial{r.second_best_front > prm.max_ambiguity * r.pose.num_inliers ? e : 1.0, 1e-8, "ambiguity"};
    }
    if (r.pose.status != Status::ok) return Trial{1e9, 0, std::string("status ") + to_string(r.pose.status)};
    ++ok;
    const double e = error(r.pose.T_21, r.plane_normal) + std::abs(r.plane_distance - d / c.T_21.translation().norm());
    return Trial{e, 1e-8, "R_H " + std::to_string(r.homography_ratio)};
  });
  MESSAGE("planar scenes: " << ok << " initialised, " << ambiguous << " ambiguous");
  CHECK(ok > 250);  // measured: about a third of random planes resolve from two views
}

TEST_CASE("Two-view initialisation with noise: errors within a few σ, pure rotation reported") {
  check_property("init noise", 1000, [](std::mt19937_64& rng, int) {
    const bool planar = rng() % 2;
    TwoViewCase c = make_case(rng, 120, 1.0, 0.9);
    Vector3d nrm;
    double d;
    if (planar) put_on_plane(rng, c, 120, &nrm, &d, 0.9);
    std::normal_distribution<double> g(0, 1);
    const double sigma = 1e-3;  // ≈ 0.5 px at f = 500
    for (auto& f : c.f2) f = (f + sigma * Vector3d(g(rng), g(rng), g(rng))).normalized();
    TwoViewInitParams prm;
    prm.sigma = sigma;
    prm.seed = rng();
    const TwoViewInitialisation r = initialize_two_view(c.f1, c.f2, prm);
    if (r.pose.status == Status::degenerate && planar) return Trial{0, 0, "ambiguous plane"};
    if (r.pose.status != Status::ok) return Trial{1e9, 0, std::string("status ") + to_string(r.pose.status)};
    const double e = std::max(rotation_error(r.pose.T_21, c.T_21), direction_error(r.pose.T_21, c.T_21) / 10);
    return Trial{e, 0.02, std::string(planar ? "plane " : "3D ") + to_string(r.model) + " H " + std::to_string(r.homography_inliers) + " E " + std::to_string(r.epipolar_inliers) + " RH " + std::to_string(r.homography_ratio)};
  });
  std::mt19937_64 rng(9);
  TwoViewCase c = make_case(rng, 60);
  for (std::size_t i = 0; i < c.X.size(); ++i) c.f2[i] = c.T_21.so3().act(c.X[i]).normalized();
  const TwoViewInitialisation r = initialize_two_view(c.f1, c.f2);
  CHECK(r.model == TwoViewModel::homography);
  CHECK(r.pose.status == Status::low_parallax);
  CHECK(rotation_error(r.pose.T_21, SE3d(c.T_21.so3(), Vector3d::Zero())) < 1e-6);
}

TEST_CASE("Two-view initialisation on bad input") {
  std::mt19937_64 rng(4);
  TwoViewCase c = make_case(rng, 40);
  CHECK(initialize_two_view(std::vector<Vector3d>(c.f1.begin(), c.f1.begin() + 7),
                            std::vector<Vector3d>(c.f2.begin(), c.f2.begin() + 7)).pose.status == Status::too_few_matches);
  CHECK_THROWS_AS(initialize_two_view(c.f1, std::vector<Vector3d>(c.f2.begin(), c.f2.begin() + 5)), Error);
  TwoViewInitParams prm;
  prm.sigma = 0;
  CHECK(initialize_two_view(c.f1, c.f2, prm).pose.status == Status::invalid_input);
  prm = {};
  prm.epipolar = TwoViewModel::homography;
  CHECK(initialize_two_view(c.f1, c.f2, prm).pose.status == Status::invalid_input);
  // NaN bearings are outliers.
  TwoViewCase bad = c;
  for (int i = 0; i < 5; ++i) bad.f2[std::size_t(i)].y() = std::nan("");
  const TwoViewInitialisation rn = initialize_two_view(bad.f1, bad.f2);
  REQUIRE(rn.pose.status == Status::ok);
  CHECK(rn.pose.num_inliers == 35);
  CHECK(rotation_error(rn.pose.T_21, c.T_21) < 1e-9);
  // Every correspondence the same: neither model.
  std::vector<Vector3d> same1(20, c.f1[0]), same2(20, c.f2[0]);
  CHECK(initialize_two_view(same1, same2).pose.status == Status::degenerate);
  // 100 % outliers: a status and a finite pose, within the caps.
  std::uniform_real_distribution<double> u(-0.6, 0.6);
  for (auto& f : c.f2) f = Vector3d(u(rng), u(rng), 1).normalized();
  prm = {};
  prm.max_iterations = 300;
  const TwoViewInitialisation ro = initialize_two_view(c.f1, c.f2, prm);
  CHECK(ro.pose.iterations <= 600);
  CHECK(ro.pose.T_21.params().allFinite());
}
