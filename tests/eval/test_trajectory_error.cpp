// TUM ATE/RPE: association with jitter and gaps, the three alignments against hand-computed values, RPE.
#include <doctest/doctest.h>

#include <cmath>
#include <fstream>
#include <random>
#include <vector>

#include "support/property.hpp"
#include "rayslam/eval/trajectory_error.hpp"
#include "rayslam/io/trajectory.hpp"

using namespace rayslam;
using lie::SE3d;

namespace {
std::vector<io::StampedPose> spiral(int n, double dt, double t0 = 0) {
  std::vector<io::StampedPose> v;
  for (int i = 0; i < n; ++i) {
    const double a = 0.05 * i;
    v.push_back({t0 + dt * i, SE3d(lie::SO3d::exp(Eigen::Vector3d(0.1 * a, a, 0)),
                                   Eigen::Vector3d(std::cos(a), std::sin(a), 0.02 * i))});
  }
  return v;
}
}  // namespace

TEST_CASE("associate: nearest stamps within max_dt, each used once, jitter and gaps handled") {
  const auto gt = spiral(300, 0.01);  // 100 Hz over 3 s
  std::vector<io::StampedPose> est;
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> jitter(-0.004, 0.004);
  std::vector<int> expect;
  for (int i = 0; i < 300; i += 3) {
    if (i >= 120 && i < 180) continue;  // a 0.6 s gap
    est.push_back({gt[std::size_t(i)].timestamp + jitter(rng), gt[std::size_t(i)].T_WC});
    expect.push_back(i);
  }
  est.push_back({10.0, SE3d()});  // far outside: never associated
  const auto a = eval::associate(gt, est, 0.02);
  REQUIRE(a.size() == expect.size());
  for (std::size_t k = 0; k < a.size(); ++k) {
    CHECK(a[k].first == expect[k]);  // jitter < half the 10 ms spacing: the true stamp is the nearest
    CHECK(a[k].second == int(k));
  }
  // Two estimates competing for one ground-truth stamp: the closer one wins, the other takes the next stamp.
  const std::vector<io::StampedPose> g2 = {{0.00, SE3d()}, {0.01, SE3d()}};
  const std::vector<io::StampedPose> e2 = {{0.004, SE3d()}, {0.001, SE3d()}};
  const auto a2 = eval::associate(g2, e2, 0.02);
  REQUIRE(a2.size() == 2);
  CHECK(a2[0] == std::make_pair(0, 1));
  CHECK(a2[1] == std::make_pair(1, 0));
  CHECK(eval::associate(g2, e2, 0.0005).size() == 0);
  CHECK_THROWS_AS(eval::associate(g2, e2, -1.0), Error);
}

TEST_CASE("ATE: a known Sim(3) applied to the trajectory gives 0 after Sim(3) alignment, SE(3) and none give the "
          "hand-computed error") {
  rayslam_test::check_property("ATE under a random Sim(3)", 50, [](std::mt19937_64& rng, int) {
    const auto gt = spiral(120, 0.01);
    std::uniform_real_distribution<double> u(-1, 1);
    const lie::Sim3d S(lie::SO3d::exp(Eigen::Vector3d(u(rng), u(rng), u(rng))),
                       Eigen::Vector3d(u(rng), u(rng), u(rng)), std::exp(0.5 * u(rng)));
    std::vector<io::StampedPose> est;
    for (const auto& p : gt) est.push_back({p.timestamp, SE3d(p.T_WC.so3(), S.act(p.T_WC.translation()))});
    const auto r = eval::trajectory_ate(gt, est, eval::Alignment::sim3);
    const double err = std::max({r.error.rmse, std::abs(r.scale * S.scale() - 1.0), double(r.pairs != 120)});
    return rayslam_test::Trial{err, 1e-9, "rmse, scale·s − 1, pair count"};
  });
  // Scale only, about the centroid: e_k = c + s·(g_k − c). SE(3) alignment cannot undo it: the best rigid motion is
  // the identity and the error is |s − 1|·‖g_k − c‖ per pose.
  std::vector<io::StampedPose> gt, est;
  for (int i = 0; i < 5; ++i) gt.push_back({double(i), SE3d(lie::SO3d(), Eigen::Vector3d(i - 2.0, 0, 0))});
  const double s = 1.5;
  for (const auto& p : gt) est.push_back({p.timestamp, SE3d(lie::SO3d(), s * p.T_WC.translation())});
  const auto se3 = eval::trajectory_ate(gt, est, eval::Alignment::se3);
  // Errors 0.5·|x| for x = −2…2: {1, 0.5, 0, 0.5, 1} → RMSE √(2.5/5), mean 0.6, median 0.5, max 1.
  CHECK(se3.error.rmse == doctest::Approx(std::sqrt(0.5)).epsilon(1e-9));
  CHECK(se3.error.mean == doctest::Approx(0.6).epsilon(1e-9));
  CHECK(se3.error.median == doctest::Approx(0.5).epsilon(1e-9));
  CHECK(se3.error.max == doctest::Approx(1.0).epsilon(1e-9));
  CHECK(se3.scale == 1.0);
  CHECK(eval::trajectory_ate(gt, est, eval::Alignment::sim3).error.rmse < 1e-12);
  // No alignment: a pure offset of (0, 3, 4) gives 5 everywhere.
  std::vector<io::StampedPose> off;
  for (const auto& p : gt) off.push_back({p.timestamp, SE3d(lie::SO3d(), p.T_WC.translation() + Eigen::Vector3d(0, 3, 4))});
  const auto none = eval::trajectory_ate(gt, off, eval::Alignment::none);
  CHECK(none.error.rmse == doctest::Approx(5.0));
  CHECK(none.error.max == doctest::Approx(5.0));
  CHECK(eval::trajectory_ate(gt, off, eval::Alignment::se3).error.rmse < 1e-12);
  CHECK_THROWS_AS(eval::trajectory_ate(gt, {est[0], est[1]}, eval::Alignment::sim3), Error);
  CHECK(eval::alignment_from_string("se3") == eval::Alignment::se3);
  CHECK_THROWS_AS(eval::alignment_from_string("affine"), Error);
}

TEST_CASE("RPE: zero for a globally transformed copy, a known per-step error otherwise") {
  const auto gt = spiral(100, 0.01);
  const lie::Sim3d S(lie::SO3d::exp(Eigen::Vector3d(0.3, -0.2, 0.1)), Eigen::Vector3d(1, 2, 3), 2.0);
  std::vector<io::StampedPose> est;
  for (const auto& p : gt) {
    const lie::Sim3d T = S * lie::Sim3d(p.T_WC.so3(), p.T_WC.translation(), 1.0);
    est.push_back({p.timestamp, SE3d(T.so3(), T.translation())});
  }
  const auto r = eval::trajectory_rpe(gt, est, 1, eval::Alignment::sim3);
  CHECK(r.pairs == 99);
  CHECK(r.translation.rmse < 1e-9);
  CHECK(r.rotation.rmse < 1e-9);
  // A constant extra motion of 1 cm along x in each step's own frame: translational RPE 1 cm at delta 1.
  std::vector<io::StampedPose> drift{gt[0]};
  for (std::size_t k = 1; k < gt.size(); ++k) {
    const SE3d step = gt[k - 1].T_WC.inverse() * gt[k].T_WC;
    const SE3d extra(lie::SO3d(), Eigen::Vector3d(0.01, 0, 0));
    drift.push_back({gt[k].timestamp, drift.back().T_WC * step * extra});
  }
  const auto d = eval::trajectory_rpe(gt, drift, 1, eval::Alignment::none);
  CHECK(d.translation.rmse == doctest::Approx(0.01).epsilon(1e-9));
  CHECK(d.rotation.max < 1e-12);
  CHECK_THROWS_AS(eval::trajectory_rpe(gt, drift, 0), Error);
}

TEST_CASE("ATE and RPE agree with evo 1.38.1 on real TUM estimates") {
  // Values printed by (evo 1.38.1, pip):
  //   evo_ape tum fr1_xyz_groundtruth.txt freiburg1_xyz-rgbdslam.txt -a --t_max_diff 0.02      → rmse 0.013473, max 0.034727
  //   evo_ape tum fr1_xyz_groundtruth.txt freiburg1_xyz-ORB_kf_mono.txt -as --t_max_diff 0.01  → rmse 0.009755, median 0.007909
  //   evo_rpe tum fr1_xyz_groundtruth.txt freiburg1_xyz-rgbdslam.txt -a --t_max_diff 0.02      → rmse 0.005759
  const std::string dir = std::string(RAYSLAM_SOURCE_DIR) + "/../shared/data/trajectories/tum_rgbd/";
  if (!std::ifstream(dir + "fr1_xyz_groundtruth.txt").good()) {
    MESSAGE("skipped: ../shared/data not found");
    return;
  }
  const auto gt = io::read_trajectory(dir + "fr1_xyz_groundtruth.txt");
  const auto rgbd = io::read_trajectory(dir + "estimates_evo/freiburg1_xyz-rgbdslam.txt");
  const auto orb = io::read_trajectory(dir + "estimates_evo/freiburg1_xyz-ORB_kf_mono.txt");
  const auto a = eval::trajectory_ate(gt, rgbd, eval::Alignment::se3, 0.02);
  CHECK(a.error.rmse == doctest::Approx(0.013473).epsilon(1e-4));
  CHECK(a.error.max == doctest::Approx(0.034727).epsilon(1e-4));
  const auto b = eval::trajectory_ate(gt, orb, eval::Alignment::sim3, 0.01);
  CHECK(b.pairs == 32);
  CHECK(b.error.rmse == doctest::Approx(0.009755).epsilon(1e-4));
  CHECK(b.error.median == doctest::Approx(0.007909).epsilon(1e-4));
  const auto r = eval::trajectory_rpe(gt, rgbd, 1, eval::Alignment::se3, 0.02);
  CHECK(r.translation.rmse == doctest::Approx(0.005759).epsilon(2e-4));
}
