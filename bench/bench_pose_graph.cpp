// Pose-graph optimisation against Ceres 2.1 on the same files, objective (g2o's error, information as given) and
// start (the file's initial values), in the same run; rayslam also with its automatic start (rayslam-pgo's default:
// chordal initialisation included in the time). Two synthetic hard starts (synth/pose_graph_scene.hpp: a
// sphere_bignoise-like sphere and a torus3D-like torus, their dead-reckoned odometry as the file's poses) compare the
// automatic start with every solver from the odometry and Ceres from the same chordal start. GTSAM runs from
// bench/gtsam_pose_graph.py on the same files. Ceres is a benchmark-only dependency.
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

#include "rayslam/graph/chordal_init.hpp"
#include "rayslam/graph/pose_graph.hpp"
#include "rayslam/io/g2o.hpp"
#include "rayslam/solve/openmp_serial.hpp"
#include "rayslam/solve/pose_graph_solver.hpp"
#include "rayslam/synth/pose_graph_scene.hpp"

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

constexpr const char* kSphereBig = "synthetic sphere, big noise";
constexpr const char* kTorus = "synthetic torus";

/// A file of ../shared/data/posegraph, or one of the synthetic graphs by name.
const graph::PoseGraph& load(const std::string& f) {
  static std::map<std::string, graph::PoseGraph> cache;
  auto it = cache.find(f);
  if (it == cache.end()) {
    graph::PoseGraph g;
    if (f == kSphereBig) g = synth::sphere_graph(50, 50, 100, {0.5, 0.2}, 1).graph;  // 2500 poses, 4949 edges
    else if (f == kTorus) g = synth::torus_graph(100, 50, 30, 10, {0.3, 0.15}, 2).graph;  // 5000 poses, 10001 edges
    else g = io::to_pose_graph(io::read_g2o(data(f)));
    it = cache.emplace(f, std::move(g)).first;
  }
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

/// Ceres from the file's poses, or (from_chordal) from rayslam's chordal initialisation computed outside the timing.
void BM_ceres(benchmark::State& st, const std::string& file, bool dogleg, bool serial_cholmod, bool from_chordal) {
  const auto& g = load(file);
  const std::vector<lie::SE3d> start = from_chordal ? graph::chordal_initialization(g) : g.initial;
  double chi2 = 0;
  int iters = 0;
  for (auto _ : st) {
    st.PauseTiming();
    std::vector<Eigen::Vector3d> t(start.size());
    std::vector<Eigen::Quaterniond> q(start.size());
    for (size_t i = 0; i < start.size(); ++i) {
      t[i] = start[i].translation();
      q[i] = start[i].quaternion();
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
    times()[file + "/ceres " + (dogleg ? "dog-leg" : "LM") + (serial_cholmod ? "" : " (CHOLMOD as installed)") +
            (from_chordal ? " from chordal" : "")]
        .push_back(dt);
    std::vector<lie::SE3d> T(g.initial.size());
    for (size_t i = 0; i < T.size(); ++i) T[i] = lie::SE3d(q[i], t[i]);
    chi2 = graph::g2o_chi2(g, T);
    iters = int(sum.iterations.size());
    st.ResumeTiming();
  }
  st.counters["final_chi2"] = chi2;
  st.counters["iterations"] = iters;
}

const char* method_name(solve::Method m) {
  return m == solve::Method::gauss_newton ? "GN" : m == solve::Method::levenberg_marquardt ? "LM" : "auto";
}

/// rayslam with the method and start given; InitialEstimate::automatic includes the chordal initialisation's time.
void BM_rayslam(benchmark::State& st, const std::string& file, solve::Method m, solve::InitialEstimate init,
                solve::LinearSolverKind kind = solve::default_linear_solver()) {
  const auto& g = load(file);
  double chi2 = 0;
  int iters = 0;
  for (auto _ : st) {
    solve::PoseGraphOptions opt;
    opt.method = m;
    opt.linear_solver = kind;
    opt.max_iterations = 200;
    const auto t0 = std::chrono::steady_clock::now();
    solve::PoseGraphSolver<residual::G2oError> s(g, opt);
    const auto r = s.solve(init);
    const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    st.PauseTiming();
    times()[file + "/rayslam " + method_name(m) +
            (init == solve::InitialEstimate::given ? "" : std::string(", ") + solve::to_string(init) + " start") +
            (kind == solve::default_linear_solver() ? "" : std::string(", ") + solve::to_string(kind))]
        .push_back(dt);
    chi2 = graph::g2o_chi2(g, r.poses);
    iters = r.iterations;
    st.ResumeTiming();
  }
  st.counters["final_chi2"] = chi2;
  st.counters["iterations"] = iters;
}

}  // namespace

#define RAYSLAM_PG_RAYSLAM(name, file, method, init)                                                            \
  BENCHMARK_CAPTURE(BM_rayslam, name, std::string(file), solve::Method::method, solve::InitialEstimate::init)      \
      ->Unit(benchmark::kMillisecond)->Iterations(3);
#define RAYSLAM_PG_RAYSLAM_SOLVER(name, file, method, init, kind)                                               \
  BENCHMARK_CAPTURE(BM_rayslam, name, std::string(file), solve::Method::method, solve::InitialEstimate::init,      \
                    solve::LinearSolverKind::kind)                                                                \
      ->Unit(benchmark::kMillisecond)->Iterations(3);
#define RAYSLAM_PG_CERES(name, file, dogleg, serial, chordal)                                                     \
  BENCHMARK_CAPTURE(BM_ceres, name, std::string(file), dogleg, serial, chordal)->Unit(benchmark::kMillisecond)->Iterations(3);
#define RAYSLAM_PG_BENCH(name, file)                                                                              \
  RAYSLAM_PG_RAYSLAM(name##_gn, file, gauss_newton, given)                                                        \
  RAYSLAM_PG_RAYSLAM(name##_lm, file, levenberg_marquardt, given)                                                 \
  RAYSLAM_PG_RAYSLAM(name##_auto_start, file, automatic, automatic)                                               \
  RAYSLAM_PG_RAYSLAM_SOLVER(name##_gn_simplicial, file, gauss_newton, given, cholmod_simplicial)                  \
  RAYSLAM_PG_RAYSLAM_SOLVER(name##_auto_start_simplicial, file, automatic, automatic, cholmod_simplicial)         \
  RAYSLAM_PG_CERES(name##_lm, file, false, true, false)                                                           \
  RAYSLAM_PG_CERES(name##_dogleg, file, true, true, false)                                                        \
  RAYSLAM_PG_CERES(name##_lm_cholmod_as_installed, file, false, false, false)                                     \
  RAYSLAM_PG_CERES(name##_dogleg_cholmod_as_installed, file, true, false, false)
#define RAYSLAM_PG_HARD(name, file)                                                                               \
  RAYSLAM_PG_RAYSLAM(name##_auto_start, file, automatic, automatic)                                               \
  RAYSLAM_PG_RAYSLAM(name##_auto_from_file, file, automatic, given)                                               \
  RAYSLAM_PG_RAYSLAM(name##_lm_from_file, file, levenberg_marquardt, given)                                       \
  RAYSLAM_PG_CERES(name##_dogleg_from_file, file, true, true, false)                                              \
  RAYSLAM_PG_CERES(name##_dogleg_from_chordal, file, true, true, true)                                            \
  RAYSLAM_PG_CERES(name##_lm_from_chordal, file, false, true, true)

RAYSLAM_PG_BENCH(sphere2500, "sphere2500.g2o")
RAYSLAM_PG_BENCH(garage, "parking-garage.g2o")
RAYSLAM_PG_HARD(sphere_bignoise_synthetic, kSphereBig)
RAYSLAM_PG_HARD(torus_synthetic, kTorus)

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  std::printf("OpenMP runtime found for the CHOLMOD serial guard: %s\n",
              solve::ScopedOpenMPSerial::available() ? "yes" : "no");
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  std::printf("\nsummary: median seconds per solve over all timed runs; ratio = time / rayslam GN's (files) or "
              "rayslam's automatic start's (synthetic)\n");
  for (const char* f : {"sphere2500.g2o", "parking-garage.g2o", kSphereBig, kTorus}) {
    const bool file = std::string(f).find(".g2o") != std::string::npos;
    const double ref = median(times()[std::string(f) + (file ? "/rayslam GN" : "/rayslam auto, auto start")]);
    for (const auto& kv : times()) {
      if (kv.first.rfind(f, 0) != 0) continue;
      const double m = median(kv.second);
      std::printf("  %-55s %9.1f ms  ratio %5.2f  (%zu runs)\n", kv.first.c_str(), 1e3 * m, ref > 0 ? m / ref : 0.0,
                  kv.second.size());
    }
  }
  return 0;
}
