// Bundle adjustment against Ceres 2.1 on the same BAL problems, objective (BAL's squared reprojection error, every
// camera's pose, f, k1, k2 and every point free), start and stop rule (relative cost decrease 1e-10, at most 100
// iterations), one thread each, in the same run. Ceres is a benchmark-only dependency.
//   OPENBLAS_NUM_THREADS=1 build/bin/bench_ba --benchmark_repetitions=3
// Problems: synthetic rings (synth/bal_scene.hpp) of 50, 200 and 500 cameras, and the gtsam wheel's real ones when
// RAYSLAM_GTSAM_DATA points at its Data folder. Counters: final_cost, iterations. After the table, a summary prints
// per problem the median seconds per solve of every configuration, its final cost and its time over rayslam's sparse
// Schur solve's.
#include "ba/ceres_bal.hpp"  // first: glog's CHECK macros are not used below

#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include "rayslam/ba/bal_bundle.hpp"
#include "rayslam/io/bal.hpp"
#include "rayslam/io/bundler.hpp"
#include "rayslam/solve/openmp_serial.hpp"
#include "rayslam/synth/bal_scene.hpp"
#include "support/gtsam_data.hpp"

using namespace rayslam;

namespace {

constexpr double kTolerance = 1e-10;
constexpr int kMaxIterations = 100;

struct Run {
  std::vector<double> seconds;
  double final_cost = 0;
  int iterations = 0;
};
std::map<std::string, std::map<std::string, Run>>& runs() {
  static std::map<std::string, std::map<std::string, Run>> r;
  return r;
}
double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

/// The problems by name, generated or read once.
const io::BalProblem* problem(const std::string& name) {
  static std::map<std::string, io::BalProblem> cache;
  auto it = cache.find(name);
  if (it != cache.end()) return &it->second;
  io::BalProblem bp;
  if (name.rfind("ring", 0) == 0) {
    synth::BalSceneParams prm;
    prm.cameras = std::stoi(name.substr(4));
    prm.points = prm.cameras <= 50 ? 2000 : prm.cameras * 80;
    prm.consecutive_tracks = prm.cameras > 50;
    prm.occlusion = prm.cameras <= 200;
    prm.seed = 7;
    bp = synth::make_bal_scene(prm).start;
  } else if (name == "dubrovnik-3-7") {
    const std::string f = rayslam_test::gtsam_data_file("dubrovnik-3-7-pre.txt");
    if (f.empty()) return nullptr;
    bp = io::read_bal(f);
  } else if (name == "balbianello") {
    const std::string f = rayslam_test::gtsam_data_file("Balbianello.out");
    if (f.empty()) return nullptr;
    bp = io::bal_from_bundler(io::read_bundler(f));
  }
  return &cache.emplace(name, std::move(bp)).first->second;
}

enum class Ours { sparse, dense, pcg };

void BM_rayslam(benchmark::State& st, const std::string& name, Ours kind) {
  const io::BalProblem* bp = problem(name);
  if (!bp) {
    st.SkipWithError("the gtsam wheel's data is absent (RAYSLAM_GTSAM_DATA)");
    return;
  }
  ba::BalSolveOptions opt;
  opt.solver.relative_decrease = kTolerance;
  opt.solver.max_iterations = kMaxIterations;
  opt.pin_unconstrained = false;  // as Ceres: everything free
  if (kind == Ours::dense) opt.linear = solve::LinearSolverKind::dense;
  opt.iterative = kind == Ours::pcg;
  const char* label = kind == Ours::sparse ? "rayslam sparse Schur (CHOLMOD)"
                      : kind == Ours::dense ? "rayslam dense Schur"
                                            : "rayslam implicit-Schur PCG";
  for (auto _ : st) {
    const auto t0 = std::chrono::steady_clock::now();
    const ba::BalSolution s = ba::solve_bal(*bp, opt);
    const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    Run& r = runs()[name][label];
    r.seconds.push_back(dt);
    r.final_cost = s.summary.final_cost;
    r.iterations = s.summary.iterations;
    st.counters["final_cost"] = s.summary.final_cost;
    st.counters["iterations"] = s.summary.iterations;
  }
}

void BM_ceres(benchmark::State& st, const std::string& name, ceres::LinearSolverType linear) {
  const io::BalProblem* bp = problem(name);
  if (!bp) {
    st.SkipWithError("the gtsam wheel's data is absent (RAYSLAM_GTSAM_DATA)");
    return;
  }
  const char* label = linear == ceres::SPARSE_SCHUR  ? "Ceres SPARSE_SCHUR"
                      : linear == ceres::DENSE_SCHUR ? "Ceres DENSE_SCHUR"
                                                     : "Ceres ITERATIVE_SCHUR + SCHUR_JACOBI";
  for (auto _ : st) {
    const auto t0 = std::chrono::steady_clock::now();
    rayslam_test::CeresBalRun c;
    {
      const solve::ScopedOpenMPSerial serial;  // CHOLMOD's OpenMP regions serial, as rayslam runs them
      c = rayslam_test::ceres_solve_bal(*bp, linear, kTolerance, kMaxIterations);
    }
    const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    Run& r = runs()[name][label];
    r.seconds.push_back(dt);
    r.final_cost = c.summary.final_cost;
    r.iterations = int(c.summary.iterations.size()) - 1;
    st.counters["final_cost"] = c.summary.final_cost;
    st.counters["iterations"] = r.iterations;
  }
}

}  // namespace

/// The configurations of one problem (dense ones where the reduced camera system is small).
void register_problem(const std::string& tag, const std::string& name, bool dense) {
  auto add = [&](const std::string& what, auto fn, auto arg) {
    benchmark::RegisterBenchmark((tag + "/" + what).c_str(), fn, name, arg)
        ->Unit(benchmark::kMillisecond)
        ->Iterations(1);
  };
  add("rayslam_sparse", BM_rayslam, Ours::sparse);
  add("ceres_sparse_schur", BM_ceres, ceres::SPARSE_SCHUR);
  add("rayslam_pcg", BM_rayslam, Ours::pcg);
  add("ceres_iterative_schur", BM_ceres, ceres::ITERATIVE_SCHUR);
  if (dense) {
    add("rayslam_dense", BM_rayslam, Ours::dense);
    add("ceres_dense_schur", BM_ceres, ceres::DENSE_SCHUR);
  }
}

int main(int argc, char** argv) {
  register_problem("dubrovnik", "dubrovnik-3-7", true);
  register_problem("balbianello", "balbianello", true);
  register_problem("ring50", "ring50", true);
  register_problem("ring200", "ring200", true);
  register_problem("ring500", "ring500", false);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  std::printf("\nsummary: median seconds per solve; ratio = time / rayslam sparse Schur's\n");
  for (const auto& p : runs()) {
    const io::BalProblem* bp = problem(p.first);
    std::printf("%s: %zu cameras, %zu points, %zu observations\n", p.first.c_str(), bp->cameras.size(),
                bp->points.size(), bp->observations.size());
    const auto ref = p.second.find("rayslam sparse Schur (CHOLMOD)");
    const double t_ref = ref == p.second.end() ? 0.0 : median(ref->second.seconds);
    for (const auto& r : p.second) {
      const double m = median(r.second.seconds);
      std::printf("  %-40s %10.2f ms  final cost %.10e  %3d iterations  ratio %6.2f  (%zu runs)\n", r.first.c_str(),
                  1e3 * m, r.second.final_cost, r.second.iterations, t_ref > 0 ? m / t_ref : 0.0,
                  r.second.seconds.size());
    }
  }
  return 0;
}
