// The fixed-lag visual–inertial smoother (inertial/vi_smoother.hpp): exact on noise-free data through many
// marginalisations, close to the batch solution on noisy data, better than the visual edges alone along EuRoC MH_01
// (../shared/data, skipped when absent), and bad input.
#include <doctest/doctest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "inertial/euroc_splines.hpp"
#include "rayslam/inertial/vi_smoother.hpp"
#include "rayslam/synth/imu.hpp"

using namespace rayslam;
using namespace rayslam::inertial;

namespace {

const Eigen::Vector3d kGravity(0, 0, -9.81);

synth::SplineTrajectory s_curve() {
  std::vector<lie::SE3d> ctrl;
  for (int k = 0; k < 80; ++k) {
    const double s = 0.25 * k;
    ctrl.emplace_back(lie::SO3d::exp(Eigen::Vector3d(0.2 * std::sin(s), 0.1 * std::cos(1.3 * s), 0.6 * std::sin(0.5 * s))),
                      Eigen::Vector3d(std::sin(0.8 * s), 0.5 * std::cos(0.6 * s), 0.3 * std::sin(1.1 * s)));
  }
  return synth::SplineTrajectory(ctrl, 0.0, 0.25);
}

struct Run {
  std::vector<ViKeyframe> truth;      ///< per keyframe
  std::vector<ViKeyframe> newest;     ///< the smoother's newest state after each add
  std::vector<lie::SE3d> vo;          ///< the visual edges chained from the first keyframe
};

/// Keyframes every `spacing` s from t0; consecutive and skip-one relative-pose edges with the given noise; readings
/// at 200 Hz (noisy unless noise-free), biases walking from b0.
Run run(const synth::SplineTrajectory& tr, double t0, int keyframes, double spacing, int window, double rot_deg,
        double pos_m, bool noisy, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0, 1);
  const ImuNoise noise = ImuNoise::adis16448();
  ImuBias<double> b0;
  b0.accel = Eigen::Vector3d(0.03, -0.05, 0.04);
  b0.gyro = Eigen::Vector3d(0.002, -0.001, 0.0015);
  std::vector<ImuBias<double>> biases;
  const auto samples = synth::imu_samples(tr, 200.0, noise, b0, kGravity, seed, &biases, noisy);
  auto truth_at = [&](double t, long id) {
    const synth::BodyKinematics k = tr.at(t);
    ViKeyframe f;
    f.id = id, f.t = t, f.x.pose = k.T_WB, f.x.velocity = k.v_W;
    f.b = biases[std::size_t(std::lround((t - tr.t_begin()) * 200.0))];
    return f;
  };
  auto measured = [&](const lie::SE3d& A, const lie::SE3d& B, long a, long b) {
    graph::PoseEdge e;
    e.a = a, e.b = b;
    Eigen::Matrix<double, 6, 1> n;
    n << pos_m * Eigen::Vector3d(g(rng), g(rng), g(rng)), rot_deg * M_PI / 180 * Eigen::Vector3d(g(rng), g(rng), g(rng));
    e.Z = A.inverse() * B;
    if (noisy) e.Z = lie::SE3d::exp(n) * e.Z;
    Eigen::Matrix<double, 6, 1> sd;
    sd << Eigen::Vector3d::Constant(std::max(pos_m, 1e-4)), Eigen::Vector3d::Constant(std::max(rot_deg, 0.01) * M_PI / 180);
    e.information = sd.cwiseInverse().cwiseAbs2().asDiagonal();
    e.sqrt_information = sd.cwiseInverse().asDiagonal();
    return e;
  };
  ViSmootherOptions opt;
  opt.window = window;
  opt.gravity = kGravity;
  ViSmoother sm(noise, opt);
  Run out;
  out.truth.push_back(truth_at(t0, 0));
  Mat15 info = Mat15::Identity() * 1e8;  // the first state known (the gauge), biases to their walk's scale
  info.block<6, 6>(9, 9) = Eigen::Matrix<double, 6, 6>::Identity() * 1e2;
  ViKeyframe first = out.truth[0];
  first.b = ImuBias<double>();  // the biases start unknown
  sm.start(first, info);
  out.vo.push_back(first.x.pose);
  ImuIntervalOptions mid;
  mid.integration = ImuIntegration::midpoint;
  for (int k = 1; k < keyframes; ++k) {
    const double t = t0 + spacing * k;
    out.truth.push_back(truth_at(t, k));
    ImuPreintegration<double> pre(noise, sm.newest().b);
    REQUIRE(pre.integrate(samples, t - spacing, t, mid) == Status::ok);
    std::vector<graph::PoseEdge> edges{measured(out.truth[std::size_t(k - 1)].x.pose, out.truth[std::size_t(k)].x.pose, k - 1, k)};
    if (k >= 2 && window > 2)
      edges.push_back(measured(out.truth[std::size_t(k - 2)].x.pose, out.truth[std::size_t(k)].x.pose, k - 2, k));
    out.vo.push_back(out.vo.back() * edges[0].Z);
    const solve::SolveSummary s = sm.add(k, t, pre, edges);
    CHECK(s.status != Status::invalid_input);
    out.newest.push_back(sm.newest());
  }
  return out;
}

}  // namespace

TEST_CASE("vi smoother: noise-free readings and edges are tracked exactly through 35 marginalisations") {
  const Run r = run(s_curve(), 1.0, 40, 0.25, 5, 0, 0, false, 3);
  double worst_p = 0, worst_v = 0;
  for (std::size_t k = 0; k < r.newest.size(); ++k) {
    worst_p = std::max(worst_p, (r.newest[k].x.pose.translation() - r.truth[k + 1].x.pose.translation()).norm());
    worst_v = std::max(worst_v, (r.newest[k].x.velocity - r.truth[k + 1].x.velocity).norm());
  }
  MESSAGE("noise-free, window 5, 40 keyframes: worst newest-state error " << worst_p << " m, " << worst_v << " m/s");
  CHECK(worst_p < 1e-4);  // the readings' own discretisation (midpoint, 200 Hz) is ≈ 1e-5 m
  CHECK(worst_v < 1e-3);
}

TEST_CASE("vi smoother: a fixed lag of 4 stays close to the batch solution") {
  const synth::SplineTrajectory tr = s_curve();
  const Run batch = run(tr, 1.0, 30, 0.25, 100, 0.2, 0.005, true, 9);
  const Run lag = run(tr, 1.0, 30, 0.25, 4, 0.2, 0.005, true, 9);
  const Eigen::Vector3d pb = batch.newest.back().x.pose.translation(), pl = lag.newest.back().x.pose.translation();
  const Eigen::Vector3d pt = batch.truth.back().x.pose.translation();
  MESSAGE("newest position: batch error " << (pb - pt).norm() << " m, fixed-lag error " << (pl - pt).norm()
                                          << " m, fixed-lag − batch " << (pl - pb).norm() << " m");
  CHECK((pl - pb).norm() < 0.5 * (pb - pt).norm() + 2e-3);
  CHECK((pl - pt).norm() < 0.05);
}

TEST_CASE("vi smoother: along EuRoC MH_01 the IMU beats the visual edges alone") {
  for (const auto& [name, tr] : rayslam_test::imu::euroc_splines()) {
    if (name != "MH_01_easy") continue;
    const Run r = run(tr, tr.t_begin() + 40, 160, 0.25, 10, 0.3, 0.01, true, 21);  // 40 s of flight
    double e_vi = 0, e_vo = 0, e_bg = 0;
    for (std::size_t k = 0; k < r.newest.size(); ++k) {
      e_vi += (r.newest[k].x.pose.translation() - r.truth[k + 1].x.pose.translation()).squaredNorm();
      e_vo += (r.vo[k + 1].translation() - r.truth[k + 1].x.pose.translation()).squaredNorm();
    }
    e_bg = (r.newest.back().b.gyro - r.truth.back().b.gyro).norm();
    e_vi = std::sqrt(e_vi / double(r.newest.size()));
    e_vo = std::sqrt(e_vo / double(r.newest.size()));
    MESSAGE(name << ", 40 s, keyframes every 0.25 s, edges with 0.3° / 1 cm noise: position RMS (no alignment) "
                 << e_vi << " m with the IMU (window 10), " << e_vo << " m from the edges alone; gyro bias error "
                 << e_bg << " rad/s");
    CHECK(e_vi < 0.5 * e_vo);
    CHECK(e_bg < 1e-3);
  }
}

TEST_CASE("vi smoother: bad input is an error") {
  const ImuNoise noise = ImuNoise::adis16448();
  ViSmootherOptions one;
  one.window = 1;
  CHECK_THROWS_AS(ViSmoother(noise, one), Error);
  ViSmoother sm(noise);
  ImuPreintegration<double> pre(noise);
  pre.integrate(Eigen::Vector3d::Zero(), Eigen::Vector3d(0, 0, 9.81), 0.1);
  CHECK_THROWS_WITH_AS(sm.add(1, 0.1, pre), doctest::Contains("start() first"), Error);
  ViKeyframe k0;
  sm.start(k0, Mat15::Identity());
  CHECK_THROWS_WITH_AS(sm.add(0, 0.1, pre), doctest::Contains("does not follow"), Error);
  CHECK_THROWS_WITH_AS(sm.add(1, 0.2, pre), doctest::Contains("spans"), Error);
  graph::PoseEdge e;
  e.a = 7, e.b = 1;
  CHECK_THROWS_WITH_AS(sm.add(1, 0.1, pre, {e}), doctest::Contains("not between"), Error);
  CHECK(sm.keyframes().size() == 1);
  sm.add(1, 0.1, pre);
  CHECK(sm.keyframes().size() == 2);
  CHECK(sm.newest().x.pose.translation().norm() < 1e-9);  // at rest: gravity and the reading cancel
}
