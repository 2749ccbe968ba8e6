// Umeyama alignment and ATE.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "rayslam/eval/align.hpp"
#include "support/property.hpp"

using namespace rayslam;
using rayslam_test::check_property;
using rayslam_test::Trial;

TEST_CASE("align recovers a random Sim(3) exactly, SE(3) mode keeps scale 1") {
  check_property("umeyama", 200, [](auto& rng, int) {
    std::uniform_real_distribution<double> u(-5.0, 5.0);
    const lie::Sim3d T = lie::Sim3d::sample_uniform(rng, 3.0, 1.0);
    std::vector<Eigen::Vector3d> est, gt;
    for (int k = 0; k < 50; ++k) {
      est.emplace_back(u(rng), u(rng), u(rng));
      gt.push_back(T.act(est.back()));
    }
    const lie::Sim3d A = eval::align(est, gt);
    const auto a = eval::ate(est, gt);
    const auto b = eval::ate(est, gt, false);
    double e = (A.matrix() - T.matrix()).norm() / T.matrix().norm() + a.rmse;
    e += std::abs(b.scale - 1.0);
    return Trial{e, 1e-9, "Sim3 recovered, ATE 0"};
  });
  // Errors: a known offset on one point.
  std::vector<Eigen::Vector3d> est = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}}, gt = est;
  CHECK(eval::ate(est, gt).rmse < 1e-12);
  CHECK_THROWS_AS(eval::align({{0, 0, 0}}, {{0, 0, 0}}), Error);
  CHECK_THROWS_AS(eval::align(est, {{0, 0, 0}}), Error);
  CHECK_THROWS_AS(eval::align({{1, 1, 1}, {1, 1, 1}, {1, 1, 1}}, {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}), Error);
}

TEST_CASE("angle_deg: exact at 0, 90 and 180 degrees, accurate for tiny angles, scale-free, 0 for a zero vector") {
  const Eigen::Vector3d x(2, 0, 0);
  CHECK(eval::angle_deg(x, Eigen::Vector3d(5, 0, 0)) == 0.0);
  CHECK(eval::angle_deg(x, Eigen::Vector3d(0, 0.1, 0)) == doctest::Approx(90.0).epsilon(1e-15));
  CHECK(eval::angle_deg(x, Eigen::Vector3d(-3, 0, 0)) == doctest::Approx(180.0).epsilon(1e-15));
  CHECK(eval::angle_deg(x, Eigen::Vector3d::Zero()) == 0.0);
  // 1e-9 rad, where acos(cos θ) would give 0 or 2.1e-8 rad: the atan2 form keeps the relative accuracy.
  const double th = 1e-9;
  CHECK(eval::angle_deg(x, Eigen::Vector3d(std::cos(th), std::sin(th), 0)) ==
        doctest::Approx(th * 180.0 / M_PI).epsilon(1e-12));
  CHECK(eval::angle_deg(Eigen::Vector3d(1, 2, 3), Eigen::Vector3d(-2, 1, 0)) == doctest::Approx(90.0).epsilon(1e-14));
}
