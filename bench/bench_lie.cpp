// Sim(3), SE(3) and SO(3) Exp and Log in double, one core: generic tangents (θ ~ 0.5 rad) and small-angle ones
// (θ < 0.5, the series branch), with and without Jacobians.
//   build/bin/bench_lie --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <random>
#include <vector>

#include "rayslam/lie.hpp"

using namespace rayslam::lie;

namespace {

template <class G>
std::vector<typename G::Tangent> tangents(double angle_scale) {
  std::mt19937_64 rng(1);
  std::normal_distribution<double> g;
  std::vector<typename G::Tangent> v(1024);
  for (auto& x : v) {
    for (int i = 0; i < x.size(); ++i) x[i] = g(rng);
    if constexpr (G::DoF == 7) {
      x.template segment<3>(3) *= angle_scale;
      x[6] *= 0.3;
    } else if constexpr (G::DoF == 6) {
      x.template tail<3>() *= angle_scale;
    } else {
      x *= angle_scale;
    }
  }
  return v;
}

template <class G>
void BM_exp(benchmark::State& st, double angle_scale) {
  const auto v = tangents<G>(angle_scale);
  std::size_t i = 0;
  for (auto _ : st) benchmark::DoNotOptimize(G::exp(v[i++ & 1023]));
}
template <class G>
void BM_exp_jacobian(benchmark::State& st, double angle_scale) {
  const auto v = tangents<G>(angle_scale);
  typename G::Jacobian J;
  std::size_t i = 0;
  for (auto _ : st) {
    benchmark::DoNotOptimize(G::exp(v[i++ & 1023], &J));
    benchmark::DoNotOptimize(J.data());
  }
}
template <class G>
void BM_log(benchmark::State& st, double angle_scale) {
  std::vector<G> T;
  for (const auto& x : tangents<G>(angle_scale)) T.push_back(G::exp(x));
  std::size_t i = 0;
  for (auto _ : st) benchmark::DoNotOptimize(T[i++ & 1023].log());
}

}  // namespace

#define RAYSLAM_LIE_BENCH(fn, G, tag, scale)                                  \
  void fn##_##G##_##tag(benchmark::State& st) { fn<G>(st, scale); }            \
  BENCHMARK(fn##_##G##_##tag)

RAYSLAM_LIE_BENCH(BM_exp, Sim3d, generic, 0.5);
RAYSLAM_LIE_BENCH(BM_exp, Sim3d, small_angle, 0.1);
RAYSLAM_LIE_BENCH(BM_exp_jacobian, Sim3d, generic, 0.5);
RAYSLAM_LIE_BENCH(BM_log, Sim3d, generic, 0.5);
RAYSLAM_LIE_BENCH(BM_log, Sim3d, small_angle, 0.1);
RAYSLAM_LIE_BENCH(BM_exp, SE3d, generic, 0.5);
RAYSLAM_LIE_BENCH(BM_exp, SE3d, small_angle, 0.1);
RAYSLAM_LIE_BENCH(BM_log, SE3d, generic, 0.5);
RAYSLAM_LIE_BENCH(BM_exp, SO3d, generic, 0.5);
RAYSLAM_LIE_BENCH(BM_log, SO3d, generic, 0.5);
BENCHMARK_MAIN();
