// IMU preintegration and the IMU factor, one thread: readings at 200 Hz with rates of about 1 rad/s.
//  * BM_preintegrate: ImuPreintegration::integrate, one reading per item (mean, covariance and bias Jacobians);
//  * BM_preintegrate_interval: a 10-reading keyframe interval through the interpolating interval integration;
//  * BM_imu_residual: the 9-row residual alone and with its five Jacobians;
//  * BM_vi_smoother_update: one ViSmoother::add on a full window of 10 keyframes 0.25 s apart (an IMU factor and two
//    relative-pose edges per keyframe): the solve (LM, 10 iterations at most) and the marginalisation of the oldest.
// GTSAM's PreintegratedImuMeasurementsManifold on the same readings: python bench/gtsam_imu.py (through its
// Python binding, one call per reading).
//   build/bin/bench_inertial --benchmark_min_time=1
#include <benchmark/benchmark.h>

#include <cmath>
#include <random>
#include <vector>

#include "rayslam/inertial/imu_factor.hpp"
#include "rayslam/inertial/vi_smoother.hpp"

using namespace rayslam;
using namespace rayslam::inertial;

namespace {

std::vector<ImuSample<double>> readings(int n) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> g(0, 1);
  std::vector<ImuSample<double>> s(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) {
    s[std::size_t(k)].t = 0.005 * k;
    s[std::size_t(k)].gyro = Eigen::Vector3d(g(rng), g(rng), g(rng));
    s[std::size_t(k)].accel = Eigen::Vector3d(g(rng), g(rng), 9.81 + g(rng));
  }
  return s;
}

void BM_preintegrate(benchmark::State& state) {
  const auto s = readings(1000);
  ImuPreintegration<double> pre(ImuNoise::adis16448());
  for (auto _ : state) {
    pre.reset(ImuBias<double>());
    for (const auto& r : s) pre.integrate(r.gyro, r.accel, 0.005);
    benchmark::DoNotOptimize(pre.covariance().data());
  }
  state.SetItemsProcessed(state.iterations() * std::int64_t(s.size()));
}

void BM_preintegrate_interval(benchmark::State& state) {
  const auto s = readings(12);
  ImuIntervalOptions opt;
  opt.integration = state.range(0) ? ImuIntegration::midpoint : ImuIntegration::euler;
  ImuPreintegration<double> pre(ImuNoise::adis16448());
  for (auto _ : state) {
    pre.reset(ImuBias<double>());
    benchmark::DoNotOptimize(pre.integrate(s, 0.0021, 0.0521, opt));
  }
  state.SetItemsProcessed(state.iterations() * 10);
}

void BM_imu_residual(benchmark::State& state) {
  const auto s = readings(20);
  ImuPreintegration<double> pre(ImuNoise::adis16448());
  for (const auto& r : s) pre.integrate(r.gyro, r.accel, 0.005);
  NavState<double> xi, xj;
  xi.pose = lie::SE3d(lie::SO3d::exp(Eigen::Vector3d(0.1, 0.2, 0.3)), Eigen::Vector3d(1, 2, 3));
  xj = pre.predict(xi, ImuBias<double>(), Eigen::Vector3d(0, 0, -9.81));
  xj.velocity += Eigen::Vector3d(0.01, 0, 0);
  Eigen::Matrix<double, 9, 6> A, B, C;
  Eigen::Matrix<double, 9, 3> D, E;
  ImuFactorJacobians<double> J;
  if (state.range(0)) J.J_r_Ti = &A, J.J_r_Tj = &B, J.J_r_bi = &C, J.J_r_vi = &D, J.J_r_vj = &E;
  for (auto _ : state)
    benchmark::DoNotOptimize(imu_residual(pre, xi, xj, ImuBias<double>(), Eigen::Vector3d(0, 0, -9.81), J));
  state.SetItemsProcessed(state.iterations());
}

/// A circle at 1 m/s, yawing, keyframes every 0.25 s; readings at 200 Hz with the ADIS16448's noise, edges with
/// 0.2° / 5 mm.
void BM_vi_smoother_update(benchmark::State& state) {
  const ImuNoise noise = ImuNoise::adis16448();
  std::mt19937_64 rng(3);
  std::normal_distribution<double> n01(0, 1);
  auto n3 = [&] { return Eigen::Vector3d(n01(rng), n01(rng), n01(rng)); };
  const Eigen::Vector3d g(0, 0, -9.81);
  auto truth = [](double t) {
    NavState<double> x;
    x.pose = lie::SE3d(lie::SO3d::exp(Eigen::Vector3d(0, 0, t)), Eigen::Vector3d(std::cos(t), std::sin(t), 0));
    x.velocity = Eigen::Vector3d(-std::sin(t), std::cos(t), 0);
    return x;
  };
  auto pre_between = [&](double t0, double t1) {
    ImuPreintegration<double> pre(noise);
    for (double t = t0; t < t1 - 1e-9; t += 0.005) {
      const double tm = t + 0.0025;  // body: rate (0, 0, 1); acceleration −(cos, sin, 0) in the world
      const Eigen::Matrix3d R = lie::SO3d::exp(Eigen::Vector3d(0, 0, tm)).matrix();
      const double sg = noise.gyro_noise_density / std::sqrt(0.005), sa = noise.accel_noise_density / std::sqrt(0.005);
      pre.integrate(Eigen::Vector3d(0, 0, 1) + sg * n3(),
                    R.transpose() * (Eigen::Vector3d(-std::cos(tm), -std::sin(tm), 0) - g) + sa * n3(), 0.005,
                    ImuIntegration::midpoint);
    }
    return pre;
  };
  auto edge = [&](long a, long b) {
    graph::PoseEdge e;
    e.a = a, e.b = b;
    Eigen::Matrix<double, 6, 1> xi;
    xi << 0.005 * n3(), 0.2 * M_PI / 180 * n3();
    e.Z = lie::SE3d::exp(xi) * truth(0.25 * double(a)).pose.inverse() * truth(0.25 * double(b)).pose;
    Eigen::Matrix<double, 6, 1> w;
    w << Eigen::Vector3d::Constant(1 / 0.005), Eigen::Vector3d::Constant(180 / (0.2 * M_PI));
    e.sqrt_information = w.asDiagonal();
    e.information = e.sqrt_information * e.sqrt_information;
    return e;
  };
  ViSmoother sm(noise);
  ViKeyframe k0;
  k0.x = truth(0);
  sm.start(k0, Mat15::Identity() * 1e6);
  long id = 0;
  auto step = [&] {
    ++id;
    const double t = 0.25 * double(id);
    std::vector<graph::PoseEdge> e{edge(id - 1, id)};
    if (id >= 2) e.push_back(edge(id - 2, id));
    return sm.add(id, t, pre_between(t - 0.25, t), e);
  };
  for (int k = 0; k < 12; ++k) step();  // a full window
  for (auto _ : state) {
    state.PauseTiming();
    const double t = 0.25 * double(id + 1);
    const ImuPreintegration<double> pre = pre_between(t - 0.25, t);
    std::vector<graph::PoseEdge> e{edge(id, id + 1), edge(id - 1, id + 1)};
    state.ResumeTiming();
    ++id;
    benchmark::DoNotOptimize(sm.add(id, t, pre, e));
  }
  state.SetItemsProcessed(state.iterations());
}

}  // namespace

BENCHMARK(BM_vi_smoother_update)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_preintegrate);
BENCHMARK(BM_preintegrate_interval)->Arg(0)->Arg(1);
BENCHMARK(BM_imu_residual)->Arg(0)->Arg(1);
BENCHMARK_MAIN();
