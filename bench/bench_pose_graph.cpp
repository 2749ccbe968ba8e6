// Pose-graph optimisation against Ceres 2.1 on the same files, objective (g2o's error, information as given) and
// start (the file's initial values), in the same run. Ceres is a benchmark-only dependency.
//   build/bin/bench_pose_graph --benchmark_repetitions=3
// Counters: final_chi2 (g2o chi2 at the solution), iterations. After the Google Benchmark table, a summary prints the
// median time per solve of each configuration and the ratio Ceres / rayslam GN per graph.
// Ceres runs twice: with CHOLMOD's internal OpenMP regions serial, as rayslam runs them (the like-for-like peer, used
// for the ratio), and as installed (Debian's CHOLMOD then opens 4-thread regions per supernode; see openmp_serial.hpp).
#include <benchmark/benchmark.h>
#include <ceres/ceres.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <string>

#include "rayslam/graph/pose_graph.hpp"
#include "rayslam/io/g2o.hpp"
#include "rayslam/solve/openmp_serial.hpp"
#include "rayslam/solve/pose_graph_solver.hpp"

using namespace rayslam;

namespace {

std::string data(const std::string& f) { return std::string(RAYSLAM_SOURCE_DIR) + "/../shared/data/posegraph/" + f; }

/// Seconds per solve of every timed run, by configuration name ("graph/solver").
std::map<std::string, std::vector<double>>& times() {
  static std::map<std::string, std::vector<double>> t;
  return t;
}
double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

const graph::PoseGraph& load(const std::string& f) {
  static std::map<std::string, graph::PoseGraph> cache;
  auto it = cache.find(f);
  if (it == cache.end()) it = cache.emplace(f, io::to_pose_graph(io::read_g2o(data(f)))).first;
  return it->second;
}

/// g2o's error e = S·[t(D), vec(q(D))], D = Z⁻¹A⁻¹B, for Ceres autodiff.
struct G2oCost {
  Eigen::Vector3d tz;
  Eigen::Quaterniond qz;
  Eigen::Matrix<double, 6, 6> S;
  template <class T>
  bool operator()(const T* ta, const T* qa, const T* tb, const T* qb, T* res) const {
    Eigen::Map<const Eigen::Matrix<T, 3, 1>> pa(ta), pb(tb);
    Eigen::Map<const Eigen::Quaternion<T>> Qa(qa), Qb(qb);
    const Eigen::Quaternion<T> qzi = qz.conjugate().cast<T>();
    const Eigen::Quaternion<T> qd = qzi * Qa.conjugate() * Qb;
    const Eigen::Matrix<T, 3, 1> td = qzi * (Qa.conjugate() * (pb - pa) - tz.cast<T>());
    Eigen::Matrix<T, 6, 1> e;
    e.template head<3>() = td;
    e.template tail<3>() = (qd.w() < T(0) ? T(-1) : T(1)) * qd.vec();
    Eigen::Map<Eigen::Matrix<T, 6, 1>> out(res);
    out = S.cast<T>() * e;
    return true;
  }
};

void BM_ceres(benchmark::State& st, const std::string& file, bool dogleg, bool serial_cholmod) {
  const auto& g = load(file);
  double chi2 = 0;
  int iters = 0;
  for (auto _ : st) {
    st.PauseTiming();
    std::vector<Eigen::Vector3d> t(g.initial.size());
    std::vector<Eigen::Quaterniond> q(g.initial.size());
    for (size_t i = 0; i < g.initial.size(); ++i) {
      t[i] = g.initial[i].translation();
      q[i] = g.initial[i].quaternion();
    }
    ceres::Problem problem;
    for (const auto& e : g.edges) {
      auto* c = new ceres::AutoDiffCostFunction<G2oCost, 6, 3, 4, 3, 4>(
          new G2oCost{e.Z.translation(), Eigen::Quaterniond(e.Z.quaternion()), e.sqrt_information});
      problem.AddResidualBlock(c, nullptr, t[e.a].data(), q[e.a].coeffs().data(), t[e.b].data(), q[e.b].coeffs().data());
    }
    for (size_t i = 0; i < q.size(); ++i) problem.SetManifold(q[i].coeffs().data(), new ceres::EigenQuaternionManifold);
    problem.SetParameterBlockConstant(t[0].data());
    problem.SetParameterBlockConstant(q[0].coeffs().data());
    ceres::Solver::Options opt;
    opt.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    opt.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
    opt.trust_region_strategy_type = dogleg ? ceres::DOGLEG : ceres::LEVENBERG_MARQUARDT;
    opt.max_num_iterations = 200;
    opt.num_threads = 1;
    ceres::Solver::Summary sum;
    st.ResumeTiming();
    const auto t0 = std::chrono::steady_clock::now();
    {
      const solve::ScopedOpenMPSerial serial(serial_cholmod);
      ceres::Solve(opt, &problem, &sum);
    }
    const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    st.PauseTiming();
    times()[file + "/ceres " + (dogleg ? "dog-leg" : "LM") + (serial_cholmod ? "" : " (CHOLMOD as installed)")].push_back(dt);
    std::vector<lie::SE3d> T(g.initial.size());
    for (size_t i = 0; i < T.size(); ++i) T[i] = lie::SE3d(q[i], t[i]);
    chi2 = graph::g2o_chi2(g, T);
    iters = int(sum.iterations.size());
    st.ResumeTiming();
  }
  st.counters["final_chi2"] = chi2;
  st.counters["iterations"] = iters;
}

void BM_rayslam(benchmark::State& st, const std::string& file, solve::Method m) {
  const auto& g = load(file);
  double chi2 = 0;
  int iters = 0;
  for (auto _ : st) {
    solve::PoseGraphOptions opt;
    opt.method = m;
    const auto t0 = std::chrono::steady_clock::now();
    solve::PoseGraphSolver<residual::G2oError> s(g, opt);
    const auto r = s.solve(g.initial);
    const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    st.PauseTiming();
    times()[file + std::string("/rayslam ") + (m == solve::Method::gauss_newton ? "GN" : "LM")].push_back(dt);
    chi2 = graph::g2o_chi2(g, r.poses);
    iters = r.iterations;
    st.ResumeTiming();
  }
  st.counters["final_chi2"] = chi2;
  st.counters["iterations"] = iters;
}

}  // namespace

#define RAYSLAM_PG_BENCH(name, file)                                                                              \
  BENCHMARK_CAPTURE(BM_rayslam, name##_gn, std::string(file), solve::Method::gauss_newton)                          \
      ->Unit(benchmark::kMillisecond)->Iterations(3);                                                               \
  BENCHMARK_CAPTURE(BM_rayslam, name##_lm, std::string(file), solve::Method::levenberg_marquardt)                   \
      ->Unit(benchmark::kMillisecond)->Iterations(3);                                                               \
  BENCHMARK_CAPTURE(BM_ceres, name##_lm, std::string(file), false, true)->Unit(benchmark::kMillisecond)->Iterations(3); \
  BENCHMARK_CAPTURE(BM_ceres, name##_dogleg, std::string(file), true, true)                                         \
      ->Unit(benchmark::kMillisecond)->Iterations(3);                                                               \
  BENCHMARK_CAPTURE(BM_ceres, name##_lm_cholmod_as_installed, std::string(file), false, false)                      \
      ->Unit(benchmark::kMillisecond)->Iterations(3);                                                               \
  BENCHMARK_CAPTURE(BM_ceres, name##_dogleg_cholmod_as_installed, std::string(file), true, false)                   \
      ->Unit(benchmark::kMillisecond)->Iterations(3);

RAYSLAM_PG_BENCH(sphere2500, "sphere2500.g2o")
RAYSLAM_PG_BENCH(garage, "parking-garage.g2o")

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  std::printf("OpenMP runtime found for the CHOLMOD serial guard: %s\n",
              solve::ScopedOpenMPSerial::available() ? "yes" : "no");
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  std::printf("\nsummary: median seconds per solve over all timed runs; ratio = time / rayslam GN's\n");
  for (const char* f : {"sphere2500.g2o", "parking-garage.g2o"}) {
    const double ref = median(times()[std::string(f) + "/rayslam GN"]);
    for (const auto& kv : times()) {
      if (kv.first.rfind(f, 0) != 0) continue;
      const double m = median(kv.second);
      std::printf("  %-55s %9.1f ms  ratio %5.2f  (%zu runs)\n", kv.first.c_str(), 1e3 * m, ref > 0 ? m / ref : 0.0,
                  kv.second.size());
    }
  }
  return 0;
}
