// Visual–inertial initialisation (inertial/vi_alignment.hpp) on synthetic IMU readings along EuRoC MH_01 and V1_01
// (../shared/data, skipped when absent): an up-to-scale visual map in an arbitrary world frame, with pose noise, and
// biased, noisy ADIS16448 readings give the scale within 1 %, gravity within 0.5° and the biases; motion without
// acceleration or rotation is reported degenerate; bad input is an error.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "rayslam/inertial/vi_alignment.hpp"
#include "inertial/euroc_splines.hpp"
#include "rayslam/synth/euroc_rig.hpp"
#include "rayslam/synth/imu.hpp"

using namespace rayslam;
using namespace rayslam::inertial;

namespace {

const Eigen::Vector3d kGravity(0, 0, -9.81);

struct Case {
  ViAlignmentInput in;
  double scale = 1;
  lie::SO3d R_vw;  ///< metric world → visual world
  std::vector<Eigen::Vector3d> v_true;  ///< in the visual world's axes
  ImuBias<double> bias0;
};

/// Keyframes every `spacing` seconds over `span` seconds from t0 along the spline; the visual map is the camera
/// trajectory in a rotated, shifted world divided by `scale`, with pose noise; readings at 200 Hz.
Case make_case(const synth::SplineTrajectory& tr, double t0, double span, double spacing, double scale,
               double rot_noise_deg, double pos_noise_m, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0, 1);
  Case c;
  c.scale = scale;
  c.R_vw = lie::SO3d::exp(Eigen::Vector3d(0.7, -0.4, 2.1));
  const Eigen::Vector3d t_vw(3, -1, 0.5);
  c.bias0.accel = Eigen::Vector3d(0.05, -0.08, 0.1);
  c.bias0.gyro = Eigen::Vector3d(0.003, -0.002, 0.004);
  const ImuNoise noise = ImuNoise::adis16448();
  const auto samples = synth::imu_samples(tr, 200.0, noise, c.bias0, kGravity, seed);
  const lie::SE3d T_BC = synth::euroc_T_BC(0);
  c.in.T_CB = T_BC.inverse();
  ImuIntervalOptions mid;
  mid.integration = ImuIntegration::midpoint;
  for (double t = t0; t <= t0 + span + 1e-9; t += spacing) {
    const synth::BodyKinematics k = tr.at(t);
    const lie::SE3d T_WC = k.T_WB * T_BC;
    const lie::SO3d R = c.R_vw.compose(lie::SO3d::exp(rot_noise_deg * M_PI / 180 * Eigen::Vector3d(g(rng), g(rng), g(rng))))
                            .compose(T_WC.so3());
    const Eigen::Vector3d p = (c.R_vw.act(T_WC.translation() + pos_noise_m * Eigen::Vector3d(g(rng), g(rng), g(rng))) + t_vw) / scale;
    c.in.T_WC.emplace_back(R, p);
    c.v_true.push_back(c.R_vw.act(k.v_W));
    if (c.in.T_WC.size() > 1) {
      ImuPreintegration<double> pre(noise);
      REQUIRE(pre.integrate(samples, t - spacing, t, mid) == Status::ok);
      c.in.imu.push_back(pre);
    }
  }
  return c;
}

double angle_deg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b)) * 180 / M_PI;
}

}  // namespace

TEST_CASE("vi alignment: scale, gravity, velocities and biases along EuRoC from an up-to-scale visual map") {
  // Windows of 10 s every 20 s, keyframes every 0.25 s (41), the visual map at scale 0.37 with 0.1° / 2 mm of pose
  // noise (given to the alignment as its priors), biased ADIS16448 readings at 200 Hz.
  for (const auto& [name, tr] : rayslam_test::imu::euroc_splines()) {
    std::vector<double> scale_err, gravity_err;
    double worst_z = 0, worst_bg = 0, worst_v = 0;
    int still = 0;
    for (double t0 = tr.t_begin() + 1; t0 + 11 < tr.t_end(); t0 += 20) {
      double a2 = 0;  // the window's RMS acceleration (gravity aside)
      for (double t = t0; t < t0 + 10; t += 0.05) a2 += tr.at(t).a_W.squaredNorm() / 200;
      const Case c = make_case(tr, t0, 10.0, 0.25, 0.37, 0.1, 0.002, 17 + std::uint64_t(scale_err.size() + still));
      ViAlignmentOptions o;
      o.visual_position_sigma = 0.002 / 0.37;
      o.visual_rotation_sigma = 0.1 * M_PI / 180;
      const ViAlignment a = align_visual_inertial(c.in, o);
      const double es = a.scale / c.scale - 1, eg = angle_deg(a.gravity_W, c.R_vw.act(kGravity));
      MESSAGE(name << " at " << t0 - tr.t_begin() << " s, acceleration RMS " << std::sqrt(a2) << " m/s²: "
                   << std::string(to_string(a.status)) << ", scale error " << 100 * es << " % (std "
                   << 100 * a.scale_std / a.scale << " %), gravity " << eg << "° (std " << a.gravity_std_deg
                   << "°), accel bias error " << (a.bias.accel - c.bias0.accel).norm() << " m/s², gyro bias error "
                   << (a.bias.gyro - c.bias0.gyro).norm() << " rad/s");
      if (std::sqrt(a2) < 0.05) {  // hovering: the scale is not observable
        CHECK(a.status == Status::degenerate);
        ++still;
        continue;
      }
      REQUIRE(a.status == Status::ok);
      scale_err.push_back(std::abs(es));
      gravity_err.push_back(eg);
      // Consistent: the errors within a few of the reported standard deviations.
      worst_z = std::max({worst_z, std::abs(es) * a.scale / a.scale_std, eg / a.gravity_std_deg});
      worst_bg = std::max(worst_bg, (a.bias.gyro - c.bias0.gyro).norm());
      double v2 = 0;
      for (std::size_t k = 0; k < c.v_true.size(); ++k) v2 += (a.velocities[k] - c.v_true[k]).squaredNorm();
      worst_v = std::max(worst_v, std::sqrt(v2 / double(c.v_true.size())));
      CHECK(angle_deg(a.R_gW().act(a.gravity_W), kGravity) < 1e-9);  // the metric world has gravity along −z
    }
    if (scale_err.empty()) continue;
    auto median = [](std::vector<double> v) {
      std::nth_element(v.begin(), v.begin() + long(v.size() / 2), v.end());
      return v[v.size() / 2];
    };
    const double ms = median(scale_err), mg = median(gravity_err);
    const double ws = *std::max_element(scale_err.begin(), scale_err.end());
    const double wg = *std::max_element(gravity_err.begin(), gravity_err.end());
    MESSAGE(name << ": " << scale_err.size() << " moving windows (" << still << " hovering, degenerate): scale error "
                 << "median " << 100 * ms << " %, worst " << 100 * ws << " %; gravity median " << mg << "°, worst "
                 << wg << "°; worst error / std " << worst_z << "; gyro bias " << worst_bg
                 << " rad/s; velocity RMS " << worst_v << " m/s");
    CHECK(scale_err.size() >= 5);
    CHECK(ms < 0.01);
    CHECK(mg < 0.5);
    CHECK(ws < 0.03);
    CHECK(wg < 1.5);
    CHECK(worst_z < 5);
    CHECK(worst_bg < 1e-3);
    CHECK(worst_v < 0.03);
  }
}

TEST_CASE("vi alignment: metric poses keep scale 1, no acceleration and no rotation is degenerate, bad input is an error") {
  // A slow S-curve with turns: metric visual poses (stereo), scale not estimated.
  std::vector<lie::SE3d> ctrl;
  for (int k = 0; k < 80; ++k) {
    const double s = 0.25 * k;
    ctrl.emplace_back(lie::SO3d::exp(Eigen::Vector3d(0.2 * std::sin(s), 0.1 * std::cos(1.3 * s), 0.6 * std::sin(0.5 * s))),
                      Eigen::Vector3d(std::sin(0.8 * s), 0.5 * std::cos(0.6 * s), 0.3 * std::sin(1.1 * s)));
  }
  const synth::SplineTrajectory curve(ctrl, 0.0, 0.25);
  const Case c = make_case(curve, 1.0, 10.0, 0.25, 1.0, 0.05, 0.001, 5);
  ViAlignmentOptions metric;
  metric.estimate_scale = false;
  const ViAlignment a = align_visual_inertial(c.in, metric);
  CHECK(a.status == Status::ok);
  CHECK(a.scale == 1.0);
  CHECK(angle_deg(a.gravity_W, c.R_vw.act(kGravity)) < 0.5);

  // Straight and level at constant speed: the accelerometer sees gravity only, so the scale is not observable.
  std::vector<lie::SE3d> line;
  for (int k = 0; k < 80; ++k) line.emplace_back(lie::SO3d(), Eigen::Vector3d(0.5 * 0.25 * k, 0, 0));
  const synth::SplineTrajectory straight(line, 0.0, 0.25);
  const Case d = make_case(straight, 1.0, 10.0, 0.25, 0.37, 0.0, 0.0, 6);
  const ViAlignment b = align_visual_inertial(d.in);
  MESSAGE("constant velocity: " << std::string(to_string(b.status)) << ", scale std " << b.scale_std << " (scale " << b.scale
                                << "), gravity std " << b.gravity_std_deg << "°");
  CHECK(b.status == Status::degenerate);

  ViAlignmentInput bad = c.in;
  bad.imu.pop_back();
  CHECK_THROWS_WITH_AS(align_visual_inertial(bad), doctest::Contains("preintegrations"), Error);
  bad = c.in;
  bad.imu[3] = ImuPreintegration<double>(ImuNoise::adis16448());
  CHECK_THROWS_WITH_AS(align_visual_inertial(bad), doctest::Contains("holds no readings"), Error);
  bad = c.in;
  bad.T_WC[2] = lie::SE3d(lie::SO3d(), Eigen::Vector3d(std::nan(""), 0, 0));
  CHECK_THROWS_AS(align_visual_inertial(bad), Error);
  ViAlignmentInput two;
  two.T_WC.assign(c.in.T_WC.begin(), c.in.T_WC.begin() + 2);
  two.imu.assign(c.in.imu.begin(), c.in.imu.begin() + 1);
  CHECK(align_visual_inertial(two).status == Status::degenerate);
}
