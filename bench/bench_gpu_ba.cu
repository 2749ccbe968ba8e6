// Bundle adjustment on exec::Cuda beside exec::par (every hardware thread) and exec::seq, in the same run, on a
// synthetic BAL ring of 1000 cameras (synth/bal_scene.hpp: 80 000 points on tracks along the ring, 2 % outliers,
// Huber): one linearisation of the Schur system (the per-observation work the policies share), and a whole
// Levenberg–Marquardt solve of 5 iterations (structure, analysis, the reduced camera system on the host's CHOLMOD).
//   build/bin/bench_gpu_ba --benchmark_repetitions=3 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <cstdio>
#include <map>

#include "all_cores.hpp"
#include "rayslam/ba/bal_bundle.hpp"
#include "rayslam/cuda.cuh"
#include "rayslam/synth/bal_scene.hpp"

using namespace rayslam;

namespace {

cuda::Context& context() {
  static cuda::Context ctx;
  return ctx;
}

const io::BalProblem& ring(int cameras) {
  static std::map<int, io::BalProblem> cache;
  auto it = cache.find(cameras);
  if (it != cache.end()) return it->second;
  synth::BalSceneParams prm;
  prm.cameras = cameras;
  prm.points = cameras * 80;
  prm.consecutive_tracks = true;
  prm.occlusion = false;
  prm.outlier_fraction = 0.02;
  prm.seed = 7;
  return cache.emplace(cameras, synth::make_bal_scene(prm).start).first->second;
}

robust::Huber<double> huber() {
  robust::Huber<double> h;
  h.k = 2.0;
  return h;
}

template <class Policy>
void linearize(benchmark::State& st, const Policy& policy) {
  const io::BalProblem& bp = ring(int(st.range(0)));
  const ba::BalBundle b = ba::bundle_from_bal(bp);
  const std::vector<bool> fixed_c(bp.cameras.size(), false), fixed_p(bp.points.size(), false);
  ba::BundleProblem<ba::BalCameraModel, robust::Huber<double>, 3, Policy> problem(
      int(bp.cameras.size()), b.observations, fixed_c, fixed_p, huber(), ba::bal_intrinsics(), {}, policy);
  problem.check_validity = false;
  typename decltype(problem)::System sys;
  problem.structure(sys);
  double F = 0;
  for (auto _ : st) benchmark::DoNotOptimize(F = problem.linearize(b.state, sys));
  st.counters["cost"] = F;
  st.counters["observations"] = double(b.observations.size());
}

template <class Policy>
void solve(benchmark::State& st, const Policy& policy) {
  const io::BalProblem& bp = ring(int(st.range(0)));
  ba::BalSolveOptions opt;
  opt.solver.max_iterations = 5;
  ba::BalSolution r;
  for (auto _ : st) r = ba::solve_bal(bp, opt, huber(), policy);
  st.counters["final_cost"] = r.summary.final_cost;
  st.counters["iterations"] = r.summary.iterations;
  // Where a solve's time goes, summed over its LM steps (the log's linearisation and linear-solve times).
  double lin = 0, sol = 0;
  for (const auto& it : r.summary.log) lin += it.linearize_s, sol += it.solve_s;
  st.counters["linearize_ms"] = 1e3 * lin;
  st.counters["linear_solve_ms"] = 1e3 * sol;
}

void BM_ba_linearize_seq(benchmark::State& st) { linearize(st, exec::seq); }
void BM_ba_linearize_par(benchmark::State& st) { linearize(st, exec::Par(rayslam_bench::all_cores())); }
void BM_ba_linearize_gpu(benchmark::State& st) { linearize(st, exec::Cuda(context())); }
void BM_ba_solve_par(benchmark::State& st) { solve(st, exec::Par(rayslam_bench::all_cores())); }
void BM_ba_solve_gpu(benchmark::State& st) { solve(st, exec::Cuda(context())); }

}  // namespace

BENCHMARK(BM_ba_linearize_seq)->Arg(1000)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ba_linearize_par)->Arg(1000)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_ba_linearize_gpu)->Arg(1000)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_ba_solve_par)->Arg(1000)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);
BENCHMARK(BM_ba_solve_gpu)->Arg(1000)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);

int main(int argc, char** argv) {
  if (!cuda::device_available()) {
    std::printf("SKIPPED: no CUDA device\n");
    return 77;
  }
  std::printf("device: %s, %d host threads for exec::par\n", context().name().c_str(),
              rayslam_bench::all_cores().size());
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  return 0;
}
