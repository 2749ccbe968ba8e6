// IMU preintegration and the IMU factor, one thread: readings at 200 Hz with rates of about 1 rad/s.
//  * BM_preintegrate: ImuPreintegration::integrate, one reading per item (mean, covariance and bias Jacobians);
//  * BM_preintegrate_interval: a 10-reading keyframe interval through the interpolating interval integration;
//  * BM_imu_residual: the 9-row residual alone and with its five Jacobians.
// GTSAM's PreintegratedImuMeasurementsManifold on the same readings: python bench/gtsam_imu.py (through its
// Python binding, one call per reading).
//   build/bin/bench_inertial --benchmark_min_time=1
#include <benchmark/benchmark.h>

#include <random>
#include <vector>

#include "rayslam/inertial/imu_factor.hpp"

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

}  // namespace

BENCHMARK(BM_preintegrate);
BENCHMARK(BM_preintegrate_interval)->Arg(0)->Arg(1);
BENCHMARK(BM_imu_residual)->Arg(0)->Arg(1);
BENCHMARK_MAIN();
