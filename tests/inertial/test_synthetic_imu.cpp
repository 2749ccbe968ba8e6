// Synthetic IMU along real trajectories (synth/imu.hpp): the spline's velocity, acceleration and body rate against
// central differences of its poses, and its readings preintegrated between 10 Hz keyframes of EuRoC MH_01 / V1_01
// (../shared/data, skipped when absent): noise-free they reproduce the spline's motion (midpoint to second order),
// noisy they give whitened IMU costs with the χ²(9) mean.
#include <doctest/doctest.h>

#include <random>
#include <string>
#include <vector>

#include "rayslam/inertial/imu_factor.hpp"
#include "inertial/euroc_splines.hpp"
#include "rayslam/synth/imu.hpp"
#include "support/property.hpp"

using namespace rayslam;
using rayslam_test::check_property;
using rayslam_test::Trial;

namespace {

synth::SplineTrajectory random_spline(std::mt19937_64& rng) {
  std::normal_distribution<double> g(0, 1);
  std::vector<lie::SE3d> ctrl;
  lie::SE3d T;
  for (int k = 0; k < 8; ++k) {
    Eigen::Matrix<double, 6, 1> xi;
    for (int c = 0; c < 6; ++c) xi[c] = 0.3 * g(rng);
    T = T * lie::SE3d::exp(xi);
    ctrl.push_back(T);
  }
  return synth::SplineTrajectory(ctrl, 10.0 * g(rng), 0.05 + 0.2 * std::abs(g(rng)));
}

/// The spline's state at t as a navigation state.
inertial::NavState<double> state_at(const synth::SplineTrajectory& tr, double t) {
  const synth::BodyKinematics k = tr.at(t);
  inertial::NavState<double> x;
  x.pose = k.T_WB;
  x.velocity = k.v_W;
  return x;
}

const Eigen::Vector3d kGravity(0, 0, -9.81);

}  // namespace

TEST_CASE("synthetic imu: the spline's derivatives equal central differences of its poses") {
  check_property("spline derivatives", 1000, [](std::mt19937_64& rng, int) {
    const synth::SplineTrajectory tr = random_spline(rng);
    std::uniform_real_distribution<double> u(tr.t_begin() + 1e-3, tr.t_end() - 1e-3);
    const double t = u(rng), h = 1e-5;
    const synth::BodyKinematics k = tr.at(t), kp = tr.at(t + h), km = tr.at(t - h);
    const Eigen::Vector3d v = (kp.T_WB.translation() - km.T_WB.translation()) / (2 * h);
    const Eigen::Vector3d a = (kp.v_W - km.v_W) / (2 * h);
    const Eigen::Vector3d w = (lie::SO3d(km.T_WB.so3()).inverse().compose(kp.T_WB.so3())).log() / (2 * h);
    const double scale = 1.0 + k.v_W.norm() + k.a_W.norm() + k.omega_B.norm();
    const double err = std::max({(v - k.v_W).norm(), (a - k.a_W).norm(), (w - k.omega_B).norm()}) / scale;
    return Trial{err, 1e-6, "t = " + std::to_string(t)};
  });
  // Continuity across a knot (C²: the acceleration and the body rate too; a jump would be of their own size).
  std::mt19937_64 rng(3);
  std::normal_distribution<double> g(0, 1);
  std::vector<lie::SE3d> ctrl;
  for (int k = 0; k < 6; ++k)
    ctrl.emplace_back(lie::SO3d::exp(Eigen::Vector3d(g(rng), g(rng), g(rng))), Eigen::Vector3d(g(rng), g(rng), g(rng)));
  const synth::SplineTrajectory tr(ctrl, 0.0, 0.1);
  const synth::BodyKinematics a = tr.at(0.3 - 1e-9), b = tr.at(0.3 + 1e-9), c = tr.at(0.3);
  CHECK((a.a_W - b.a_W).norm() < 1e-5 * c.a_W.norm());
  CHECK((a.omega_B - b.omega_B).norm() < 1e-6 * c.omega_B.norm());
  CHECK_THROWS_AS(tr.at(tr.t_end() + 1), Error);
  CHECK_THROWS_AS(synth::SplineTrajectory(std::vector<lie::SE3d>(3), 0.0, 0.1), Error);
}

TEST_CASE("synthetic imu: EuRoC readings preintegrate to the spline's motion, and noisy ones to a chi-square cost") {
  for (const auto& [name, tr] : rayslam_test::imu::euroc_splines()) {
    const inertial::ImuNoise noise = inertial::ImuNoise::adis16448();
    inertial::ImuBias<double> zero;
    // Noise-free at 200 Hz: the deltas over 0.1 s keyframe intervals against the spline's states.
    double worst[2] = {0, 0};
    for (int mode = 0; mode < 2; ++mode) {
      const auto s = synth::imu_samples(tr, 200.0, noise, zero, kGravity, 1, nullptr, false);
      inertial::ImuIntervalOptions opt;
      opt.integration = mode ? inertial::ImuIntegration::midpoint : inertial::ImuIntegration::euler;
      for (double t = tr.t_begin(); t + 0.1 <= tr.t_end() - 0.01; t += 0.1) {
        inertial::ImuPreintegration<double> pre(noise);
        REQUIRE(pre.integrate(s, t, t + 0.1, opt) == Status::ok);
        const auto r = inertial::imu_residual(pre, state_at(tr, t), state_at(tr, t + 0.1), zero, kGravity);
        worst[mode] = std::max(worst[mode], r.tail<3>().norm());  // velocity error, m/s
      }
    }
    MESSAGE(name << ": noise-free 200 Hz readings over 0.1 s keyframe intervals, worst velocity error "
                 << worst[0] << " m/s (euler), " << worst[1] << " m/s (midpoint)");
    CHECK(worst[1] < 1e-4);
    CHECK(worst[1] < 0.01 * worst[0]);

    // Noisy, biases walking from a constant offset, midpoint steps (euler's discretisation error above is 10× the
    // ADIS16448's velocity noise over 0.1 s): the whitened cost at the true states and the true bias at the
    // interval's start has the χ²(9) mean (the bias walks within an interval, a second-order effect at 0.1 s).
    inertial::ImuBias<double> b0;
    b0.accel = Eigen::Vector3d(0.05, -0.02, 0.08);
    b0.gyro = Eigen::Vector3d(0.002, -0.001, 0.003);
    std::vector<inertial::ImuBias<double>> truth;
    const auto s = synth::imu_samples(tr, 200.0, noise, b0, kGravity, 7, &truth);
    double sum = 0;
    int n = 0;
    for (double t = tr.t_begin(); t + 0.1 <= tr.t_end() - 0.01; t += 0.1) {
      const std::size_t k = std::size_t(std::lround((t - tr.t_begin()) * 200.0));
      inertial::ImuPreintegration<double> pre(noise, truth[k]);
      inertial::ImuIntervalOptions mid;
      mid.integration = inertial::ImuIntegration::midpoint;
      REQUIRE(pre.integrate(s, t, t + 0.1, mid) == Status::ok);
      const auto r = inertial::imu_residual(pre, state_at(tr, t), state_at(tr, t + 0.1), truth[k], kGravity);
      sum += r.dot(pre.covariance().ldlt().solve(r));
      ++n;
    }
    MESSAGE(name << ": " << n << " noisy intervals, mean whitened IMU cost " << sum / n << " (χ²(9) mean 9)");
    CHECK(sum / n == doctest::Approx(9.0).epsilon(0.15));
  }
}
