// Front-end benchmarks at 512×384 (MASt3R's resolution): matching (projection + refinement) and tracking to
// convergence, seq against par on the same machine in the same run.
//   build/bin/bench_frontend --benchmark_min_time=0.5
#include <benchmark/benchmark.h>

#include <memory>
#include <random>

#include "rayslam/match/match.hpp"
#include "rayslam/residual/models.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/track/tracker.hpp"
#include "support/synth_pairs.hpp"
#include "all_cores.hpp"


using namespace rayslam;

namespace {

struct Fixture {
  synth::Predictor P = rayslam_test::make_predictor(synth::NoiseModel::standard(), 512, 384);
  rayslam_test::SynthPair pair;
  match::MatchResult m;  // frame f = image 1, keyframe = image 2
  synth::ImagePrediction kf, fr;
  std::vector<float> q;
  Fixture() {
    std::mt19937_64 rng(1);
    pair = rayslam_test::make_pair(P, rng, 5.0, 0.08, 1);
    m = match::match(exec::seq, match::MatchParams{}, pair.pred.ii.points(), pair.pred.ji.points(),
                     pair.pred.ii.desc(), pair.pred.ji.desc());
    fr = P.predict_mono(pair.T_WCi, 1);
    kf = P.predict_mono(pair.T_WCj, 2);
    q.resize(m.idx.size());
    for (size_t n = 0; n < q.size(); ++n) q[n] = std::sqrt(pair.pred.ii.Q[m.idx[n]] * pair.pred.ji.Q[n]);
  }
  track::TrackInput input() const {
    track::TrackInput in;
    in.X_frame = fr.points();
    in.X_kf = kf.points();
    in.C_frame = fr.conf();
    in.C_kf = kf.conf();
    in.idx = m.idx.data();
    in.valid = m.valid.data();
    in.q = q.data();
    return in;
  }
};

Fixture& fixture() {
  static Fixture f;
  return f;
}

template <class Policy>
void run_match(benchmark::State& st, const Policy& pol, bool simd = true) {
  auto& f = fixture();
  match::MatchParams prm;
  prm.simd = simd;
  const int N = f.pair.pred.ii.width * f.pair.pred.ii.height;
  std::vector<std::int32_t> idx(N);
  std::vector<std::uint8_t> valid(N);
  match::MatchWorkspace ws;
  for (auto _ : st) {
    match::match_into(pol, prm, f.pair.pred.ii.points(), f.pair.pred.ji.points(),
                      f.pair.pred.ii.desc(), f.pair.pred.ji.desc(), nullptr, idx.data(), valid.data(), nullptr, ws);
    benchmark::DoNotOptimize(idx.data());
  }
  st.counters["pixels"] = N;
}

template <class Policy>
void run_track(benchmark::State& st, const Policy& pol, bool simd = true) {
  auto& f = fixture();
  track::TrackWorkspace ws;
  track::TrackParams prm;
  prm.simd = simd;
  int iters = 0;
  for (auto _ : st) {
    const auto r = track::track(pol, prm, residual::RayDistance<double>{}, robust::Huber<double>{}, f.input(),
                                lie::Sim3d(), &ws);
    iters = r.iterations;
    benchmark::DoNotOptimize(r.T_kf.data());
  }
  st.counters["gn_iterations"] = iters;
}

void BM_match_seq(benchmark::State& st) { run_match(st, exec::seq); }
void BM_match_par(benchmark::State& st) { run_match(st, exec::Par(rayslam_bench::all_cores())); }
/// MatchParams::simd off: the portable refinement loop (the peer of the AVX2 path, same run).
void BM_match_seq_portable(benchmark::State& st) { run_match(st, exec::seq, false); }
void BM_match_par_portable(benchmark::State& st) { run_match(st, exec::Par(rayslam_bench::all_cores()), false); }
void BM_track_seq(benchmark::State& st) { run_track(st, exec::seq); }
void BM_track_par(benchmark::State& st) { run_track(st, exec::Par(rayslam_bench::all_cores())); }
/// TrackParams::simd off: the portable per-correspondence accumulation (the peer of the AVX2 lanes, same run).
void BM_track_seq_portable(benchmark::State& st) { run_track(st, exec::seq, false); }
void BM_track_par_portable(benchmark::State& st) { run_track(st, exec::Par(rayslam_bench::all_cores()), false); }

}  // namespace

BENCHMARK(BM_match_seq)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_match_par)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_match_seq_portable)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_match_par_portable)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_track_seq)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_track_par)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_track_seq_portable)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_track_par_portable)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_MAIN();
