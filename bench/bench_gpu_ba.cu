// Bundle adjustment on exec::Cuda beside exec::par (every hardware thread) and exec::seq, in the same run, on a
// synthetic BAL ring of 1000 cameras (synth/bal_scene.hpp: 80 000 points on tracks along the ring, 2 % outliers,
// Huber): one linearisation of the Schur system (the per-observation work the policies share), and a whole
// Levenberg–Marquardt solve of 5 iterations (structure, analysis, the reduced camera system factorised by the host's
// CHOLMOD, or on the device by cuda/dense_cholesky.cuh); and the device's dense Cholesky alone at the ring's order
// (9 000) and below; and the phases of one solve's setup and step, timed alone.
//   build/bin/bench_gpu_ba --benchmark_repetitions=3 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <chrono>
#include <cstdio>
#include <map>
#include <random>
#include <string>
#include <vector>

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
void solve(benchmark::State& st, const Policy& policy,
           solve::LinearSolverKind kind = solve::default_linear_solver()) {
  const io::BalProblem& bp = ring(int(st.range(0)));
  ba::BalSolveOptions opt;
  opt.solver.max_iterations = 5;
  opt.linear = kind;
  ba::BalSolution r;
  for (auto _ : st) r = ba::solve_bal(bp, opt, huber(), policy);
  st.counters["final_cost"] = r.summary.final_cost;
  st.counters["iterations"] = r.summary.iterations;
  // Where a solve's time goes, summed over its LM steps (the log's linearisation and linear-solve times).
  double lin = 0, sol = 0;
  for (const auto& it : r.summary.log) lin += it.linearize_s, sol += it.solve_s;
  st.counters["linearize_ms"] = 1e3 * lin;
  st.counters["linear_solve_ms"] = 1e3 * sol;
  st.counters["rest_ms"] = 1e3 * (r.time_s - lin - sol);  // structure, analysis, the first linearisation, rejected steps' costs
}

/// Where a solve's setup goes: each step of one LM iteration of solve_bal timed alone, as counters (ms), the system
/// and solver made fresh per iteration as solve_bal makes them.
template <class Policy>
void phases(benchmark::State& st, const Policy& policy, solve::LinearSolverKind kind) {
  using clock = std::chrono::steady_clock;
  const io::BalProblem& bp = ring(int(st.range(0)));
  const ba::BalBundle b = ba::bundle_from_bal(bp);
  const std::vector<bool> fixed_c(bp.cameras.size(), false), fixed_p(bp.points.size(), false);
  std::map<std::string, double> ms;
  auto lap = [&](clock::time_point& t, const char* what) {
    const clock::time_point now = clock::now();
    ms[what] += 1e3 * std::chrono::duration<double>(now - t).count();
    t = now;
  };
  for (auto _ : st) {
    clock::time_point t = clock::now();
    ba::BundleProblem<ba::BalCameraModel, robust::Huber<double>, 3, Policy> problem(
        int(bp.cameras.size()), b.observations, fixed_c, fixed_p, huber(), ba::bal_intrinsics(), {}, policy);
    problem.check_validity = false;
    lap(t, "a_problem");
    typename decltype(problem)::System sys;
    problem.structure(sys);
    lap(t, "b_structure");
    solve::SchurSolver<9, Policy> solver(kind, policy);
    solver.analyze(sys);
    lap(t, "c_analyze");
    problem.linearize(b.state, sys);
    lap(t, "d_first_linearize");
    problem.linearize(b.state, sys);
    lap(t, "e_linearize");
    const Eigen::VectorXd old = sys.damp(1e-4);
    lap(t, "f_damp");
    benchmark::DoNotOptimize(solver.factorize(sys));
    lap(t, "g_factorize");
    const Eigen::VectorXd dx = solver.solve(sys, sys.g());
    lap(t, "h_solve");
    sys.undo_damping(old);
    auto x = b.state;
    problem.retract(x, dx, sys);
    lap(t, "i_retract");
    benchmark::DoNotOptimize(problem.cost(x));
    lap(t, "j_cost");
  }
  for (const auto& m : ms) st.counters[m.first] = m.second / double(st.iterations());
}

void BM_ba_phases_gpu_dense(benchmark::State& st) { phases(st, exec::Cuda(context()), solve::LinearSolverKind::dense); }
void BM_ba_phases_par(benchmark::State& st) {
  phases(st, exec::Par(rayslam_bench::all_cores()), solve::default_linear_solver());
}

void BM_ba_linearize_seq(benchmark::State& st) { linearize(st, exec::seq); }
void BM_ba_linearize_par(benchmark::State& st) { linearize(st, exec::Par(rayslam_bench::all_cores())); }
void BM_ba_linearize_gpu(benchmark::State& st) { linearize(st, exec::Cuda(context())); }
void BM_ba_solve_par(benchmark::State& st) { solve(st, exec::Par(rayslam_bench::all_cores())); }
void BM_ba_solve_gpu(benchmark::State& st) { solve(st, exec::Cuda(context())); }
void BM_ba_solve_gpu_dense(benchmark::State& st) {
  solve(st, exec::Cuda(context()), solve::LinearSolverKind::dense);
}

/// The device's dense Cholesky of an SPD matrix of order n (diagonally dominant, so SPD by Gershgorin): the matrix
/// copied in on the device, factorised; GFLOP/s counts n³/3.
void BM_dense_cholesky_gpu(benchmark::State& st) {
  const int n = int(st.range(0));
  std::vector<double> A(std::size_t(n) * std::size_t(n));
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int c = 0; c < n; ++c)
    for (int r = c; r < n; ++r) A[std::size_t(c) * n + r] = A[std::size_t(r) * n + c] = r == c ? n : u(rng);
  cuda::DeviceBuffer<double> pristine;
  cuda::DenseCholesky chol;
  cuda::Context& ctx = context();
  const cudaStream_t s = ctx.stream();
  pristine.upload(A, s);
  for (auto _ : st) {
    chol.reset(n, s);
    RAYSLAM_CUDA_CHECK(cudaMemcpy2DAsync(chol.data(), chol.ld() * sizeof(double), pristine.data(),
                                         std::size_t(n) * sizeof(double), std::size_t(n) * sizeof(double),
                                         std::size_t(n), cudaMemcpyDeviceToDevice, s));
    chol.factorize(s);
    ctx.synchronize();
  }
  if (chol.failed()) st.SkipWithError("the factorisation failed");
  st.counters["GFLOP/s"] = benchmark::Counter(double(n) * n * n / 3 * 1e-9 * double(st.iterations()),
                                              benchmark::Counter::kIsRate);
}

}  // namespace

BENCHMARK(BM_ba_linearize_seq)->Arg(1000)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ba_linearize_par)->Arg(1000)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_ba_linearize_gpu)->Arg(1000)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_ba_solve_par)->Arg(1000)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);
BENCHMARK(BM_ba_solve_gpu)->Arg(1000)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);
BENCHMARK(BM_ba_solve_gpu_dense)->Arg(1000)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);
BENCHMARK(BM_ba_phases_par)->Arg(1000)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(2);
BENCHMARK(BM_ba_phases_gpu_dense)->Arg(1000)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(3);
BENCHMARK(BM_dense_cholesky_gpu)->Arg(1000)->Arg(4000)->Arg(9000)->Unit(benchmark::kMillisecond)->UseRealTime();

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
