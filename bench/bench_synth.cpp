// The synthetic MASt3R-like predictor at 512×384 (what every synthetic example and test waits on): ray-cast renders
// and pair / mono predictions under seq and under par on all cores, in the same run.
//   build/bin/bench_synth --benchmark_min_time=0.5
#include <benchmark/benchmark.h>

#include <random>

#include "rayslam/synth/network.hpp"
#include "support/synth_pairs.hpp"
#include "all_cores.hpp"


using namespace rayslam;

namespace {

struct Fixture {
  synth::Predictor P = rayslam_test::make_predictor(synth::NoiseModel::standard(), 512, 384);
  lie::SE3d T_WCi, T_WCj;
  synth::Render ri, rj;
  Fixture() {
    std::mt19937_64 rng(1);
    const auto pair = rayslam_test::make_pair(P, rng, 5.0, 0.08, 1);
    T_WCi = pair.T_WCi, T_WCj = pair.T_WCj, ri = pair.ri, rj = pair.rj;
  }
};

Fixture& fixture() {
  static Fixture f;
  return f;
}

template <class Policy>
void run_render(benchmark::State& st, const Policy& pol) {
  auto& f = fixture();
  for (auto _ : st) benchmark::DoNotOptimize(f.P.render(pol, f.T_WCi));
}
template <class Policy>
void run_pair(benchmark::State& st, const Policy& pol) {  // renders given (synth::Network caches them)
  auto& f = fixture();
  for (auto _ : st) benchmark::DoNotOptimize(f.P.predict_pair(pol, f.T_WCi, f.ri, f.T_WCj, f.rj, 7));
}
template <class Policy>
void run_mono(benchmark::State& st, const Policy& pol) {
  auto& f = fixture();
  for (auto _ : st) benchmark::DoNotOptimize(f.P.predict_mono(pol, f.ri, 7));
}

void BM_render_seq(benchmark::State& st) { run_render(st, exec::seq); }
void BM_render_par(benchmark::State& st) { run_render(st, exec::Par(rayslam_bench::all_cores())); }
void BM_pair_seq(benchmark::State& st) { run_pair(st, exec::seq); }
void BM_pair_par(benchmark::State& st) { run_pair(st, exec::Par(rayslam_bench::all_cores())); }
void BM_mono_seq(benchmark::State& st) { run_mono(st, exec::seq); }
void BM_mono_par(benchmark::State& st) { run_mono(st, exec::Par(rayslam_bench::all_cores())); }
/// A pair of frames never seen before, through synth::Network with the pool: both renders and both images.
void BM_network_new_pair(benchmark::State& st) {
  auto& f = fixture();
  for (auto _ : st) {
    synth::Network net(f.P, {f.T_WCi, f.T_WCj}, 1.0, &rayslam_bench::all_cores());
    benchmark::DoNotOptimize(net.pair(0, 1));
  }
}

}  // namespace

BENCHMARK(BM_render_seq)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_render_par)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_pair_seq)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_pair_par)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_mono_seq)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_mono_par)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_network_new_pair)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_MAIN();
