// The one RANSAC (geometry/ransac.hpp) on a generic estimator (a 2D line) and on Sim(3)/SE(3) alignment of 3D–3D
// correspondences: exactness without outliers, recovery at 30 % and 60 % outliers, adaptive stopping, the prior,
// determinism under a seed, the iteration cap at 100 % outliers and bad input (1000 seeded trials per property).
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include <Eigen/Eigenvalues>

#include "rayslam/geometry/point_alignment.hpp"
#include "rayslam/geometry/ransac.hpp"
#include "support/property.hpp"

using namespace rayslam;
using namespace rayslam::geometry;
using rayslam_test::check_property;
using rayslam_test::Trial;

namespace {

/// A 2D line n·x = d (‖n‖ = 1): RANSAC knows nothing of geometry, only this interface.
struct LineEstimator {
  using Model = Eigen::Vector3d;  // (n, d)
  static constexpr int sample_size = 2;
  static constexpr int max_models = 1;
  const std::vector<Eigen::Vector2d>& p;
  int num_data() const { return int(p.size()); }
  int fit_minimal(const int* s, Model* m) const {
    const Eigen::Vector2d d = p[std::size_t(s[1])] - p[std::size_t(s[0])];
    if (!(d.norm() > 1e-12)) return 0;
    const Eigen::Vector2d n = Eigen::Vector2d(-d.y(), d.x()).normalized();
    *m = Model(n.x(), n.y(), n.dot(p[std::size_t(s[0])]));
    return 1;
  }
  bool fit_nonminimal(const int* idx, int k, Model* m) const {  // total least squares
    Eigen::Vector2d c = Eigen::Vector2d::Zero();
    for (int i = 0; i < k; ++i) c += p[std::size_t(idx[i])];
    c /= k;
    Eigen::Matrix2d C = Eigen::Matrix2d::Zero();
    for (int i = 0; i < k; ++i) C += (p[std::size_t(idx[i])] - c) * (p[std::size_t(idx[i])] - c).transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(C);
    const Eigen::Vector2d n = es.eigenvectors().col(0);
    *m = Model(n.x(), n.y(), n.dot(c));
    return true;
  }
  double squared_residual(const Model& m, int i) const {
    const double r = m.head<2>().dot(p[std::size_t(i)]) - m.z();
    return r * r;
  }
};
static_assert(is_ransac_estimator_v<LineEstimator> && is_ransac_estimator_v<PointAlignmentEstimator>,
              "the estimators satisfy the RANSAC concept");

struct AlignmentCase {
  lie::Sim3d T;
  std::vector<Eigen::Vector3d> a, b;
  std::vector<bool> outlier;
};

template <class Rng>
AlignmentCase alignment_case(Rng& rng, int n, double outliers, double sigma, bool with_scale) {
  std::uniform_real_distribution<double> u(-1, 1), sc(0.2, 5);
  std::normal_distribution<double> g(0, 1);
  AlignmentCase c;
  c.T = lie::Sim3d(lie::SO3d::exp(Eigen::Vector3d(u(rng), u(rng), u(rng)) * 3), Eigen::Vector3d(u(rng), u(rng), u(rng)) * 10,
                   with_scale ? sc(rng) : 1.0);
  const int n_out = int(std::round(outliers * n));
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector3d a = Eigen::Vector3d(u(rng), u(rng), u(rng)) * 5;
    c.a.push_back(a);
    const bool out = k < n_out;
    c.outlier.push_back(out);
    c.b.push_back(out ? Eigen::Vector3d(u(rng), u(rng), u(rng)) * 30
                      : Eigen::Vector3d(c.T.act(a) + sigma * Eigen::Vector3d(g(rng), g(rng), g(rng))));
  }
  return c;
}

double pose_error(const lie::Sim3d& A, const lie::Sim3d& B) {
  return (A.inverse() * B).log().norm();
}

}  // namespace

TEST_CASE("ransac: a 2D line through 50 % outliers, plain and MSAC scoring") {
  for (auto scoring : {RansacScoring::plain, RansacScoring::msac}) {
    check_property(std::string("line, ") + (scoring == RansacScoring::msac ? "msac" : "plain"), 1000,
                   [&](auto& rng, int) {
                     std::uniform_real_distribution<double> u(-10, 10), ang(0, M_PI);
                     std::normal_distribution<double> g(0, 0.01);
                     const double th = ang(rng), d = u(rng);
                     const Eigen::Vector2d n(std::cos(th), std::sin(th)), dir(-n.y(), n.x());
                     std::vector<Eigen::Vector2d> p;
                     // Half inliers (σ = 0.01 about the line), half outliers at least 0.25 (5 thresholds) from it:
                     // a random point that lands within the threshold is an inlier of the true line.
                     for (int k = 0; k < 100; ++k) {
                       Eigen::Vector2d q;
                       if (k % 2) {
                         do {
                           const double x = u(rng);
                           q = Eigen::Vector2d(x, u(rng));
                         } while (std::abs(n.dot(q) - d) < 0.25);
                       } else {
                         const double s = u(rng);
                         q = d * n + s * dir + g(rng) * n;
                       }
                       p.push_back(q);
                     }
                     RansacParams prm;
                     prm.threshold = 0.05;
                     prm.scoring = scoring;
                     const auto r = ransac(LineEstimator{p}, prm);
                     const double e = r.status == Status::ok ? std::min((r.model.head<2>() - n).norm() + std::abs(r.model.z() - d),
                                                                        (r.model.head<2>() + n).norm() + std::abs(r.model.z() + d))
                                                             : 1.0;
                     return Trial{e, 0.02, "line error"};
                   });
  }
}

TEST_CASE("ransac: Sim(3) and SE(3) alignment exact without outliers, stopping after a few samples") {
  for (bool with_scale : {true, false}) {
    check_property(std::string("alignment, no outliers, ") + (with_scale ? "sim3" : "se3"), 1000, [&](auto& rng, int) {
      const auto c = alignment_case(rng, 20, 0.0, 0.0, with_scale);
      RansacParams prm;
      prm.threshold = 1e-6;
      const auto r = align_points_ransac(c.a, c.b, with_scale, prm);
      if (r.status != Status::ok || r.num_inliers != 20) return Trial{1, 0, "status or inliers"};
      // w = 1: one all-inlier sample settles it.
      return Trial{std::max(pose_error(r.model, c.T), r.iterations > 1 ? 1.0 : 0.0), 1e-9, "pose / iterations"};
    });
  }
}

TEST_CASE("ransac: Sim(3) alignment through 30 % and 60 % outliers with noise") {
  for (double outliers : {0.3, 0.6}) {
    int failures = 0;
    check_property("alignment, outliers " + std::to_string(outliers), 1000, [&](auto& rng, int) {
      const auto c = alignment_case(rng, 100, outliers, 0.01, true);
      RansacParams prm;
      prm.threshold = 0.06;  // 6 σ of the 3D residual norm: a true inlier beyond it once in 1e7
      const auto r = align_points_ransac(c.a, c.b, true, prm);
      int missed = 0, wrong = 0;
      for (std::size_t k = 0; k < c.a.size(); ++k) {
        missed += !c.outlier[k] && !r.inliers[k];
        wrong += c.outlier[k] && r.inliers[k];
      }
      const bool ok = r.status == Status::ok && missed == 0 && wrong <= 1;
      failures += !ok;
      // σ = 1 cm on 70 or 40 points spread over 10 m: the Sim(3) tangent error to about 1e-2.
      return Trial{ok ? pose_error(r.model, c.T) : 1.0, 3e-2,
                   "missed " + std::to_string(missed) + ", wrong " + std::to_string(wrong)};
    });
    CHECK(failures == 0);
  }
}

TEST_CASE("ransac: a correct prior wins at once, the seed fixes the result, 100 % outliers hit the cap") {
  std::mt19937_64 rng(11);
  const auto c = alignment_case(rng, 60, 0.5, 0.001, true);
  RansacParams prm;
  prm.threshold = 0.01;
  const auto with_prior = align_points_ransac(c.a, c.b, true, prm, &c.T);
  CHECK(with_prior.status == Status::ok);
  CHECK(with_prior.from_prior);
  CHECK(with_prior.iterations <= 52);  // w = 0.5 from the start: log(0.001)/log(1 − 0.125) = 52 samples
  const auto r1 = align_points_ransac(c.a, c.b, true, prm), r2 = align_points_ransac(c.a, c.b, true, prm);
  CHECK(r1.iterations == r2.iterations);
  CHECK(r1.inliers == r2.inliers);
  CHECK(pose_error(r1.model, r2.model) == 0.0);
  // Every correspondence an outlier: ends at the cap without an answer it believes.
  std::vector<Eigen::Vector3d> a, b;
  std::uniform_real_distribution<double> u(-1, 1);
  for (int k = 0; k < 50; ++k) a.push_back(Eigen::Vector3d(u(rng), u(rng), u(rng))), b.push_back(Eigen::Vector3d(u(rng), u(rng), u(rng)) * 100);
  prm.max_iterations = 500;
  const auto none = align_points_ransac(a, b, true, prm);
  CHECK(none.iterations == 500);
  CHECK(none.status == Status::too_few_matches);
}

TEST_CASE("ransac: too few points, colinear points and bad parameters are statuses") {
  RansacParams prm;
  const std::vector<Eigen::Vector3d> two = {{0, 0, 0}, {1, 0, 0}};
  CHECK(align_points_ransac(two, two, true, prm).status == Status::too_few_matches);
  std::vector<Eigen::Vector3d> line;
  for (int k = 0; k < 10; ++k) line.push_back(Eigen::Vector3d(k, 2 * k, 0));
  const auto r = align_points_ransac(line, line, true, prm);
  CHECK(r.status == Status::degenerate);
  CHECK(r.iterations == prm.max_iterations);
  std::vector<Eigen::Vector3d> pts = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  for (double bad : {0.0, -1.0, std::numeric_limits<double>::quiet_NaN()}) {
    RansacParams p;
    p.threshold = bad;
    CHECK(align_points_ransac(pts, pts, true, p).status == Status::invalid_input);
  }
  RansacParams p;
  p.confidence = 1.0;
  CHECK(align_points_ransac(pts, pts, true, p).status == Status::invalid_input);
  // A NaN correspondence is an outlier, never a model.
  std::vector<Eigen::Vector3d> b = pts;
  b.push_back(Eigen::Vector3d(std::numeric_limits<double>::quiet_NaN(), 0, 0));
  std::vector<Eigen::Vector3d> a = pts;
  a.push_back(Eigen::Vector3d(1, 1, 1));
  const auto rn = align_points_ransac(a, b, false, prm);
  CHECK(rn.status == Status::ok);
  CHECK(rn.num_inliers == 4);
  CHECK(rn.inliers.back() == 0);
  CHECK_THROWS_AS(PointAlignmentEstimator(pts, two, true), Error);
}
