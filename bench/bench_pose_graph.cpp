// Pose-graph optimisation against Ceres 2.1 on the same files, objective (g2o's error, information as given) and
// start (the file's initial values), in the same run. Ceres is a benchmark-only dependency.
//   build/bin/bench_pose_graph --benchmark_repetitions=3
// Counters: final_chi2 (g2o chi2 at the solution), iterations.
#include <benchmark/benchmark.h>
#include <ceres/ceres.h>

#include <fstream>
#include <map>
#include <string>

#include "rayslam/graph/pose_graph.hpp"
#include "rayslam/io/g2o.hpp"
#include "rayslam/solve/pose_graph_solver.hpp"

using namespace rayslam;

namespace {

std::string data(const std::string& f) { return std::string(RAYSLAM_SOURCE_DIR) + "/../shared/data/posegraph/" + f; }

const graph::PoseGraph& load(const std::string& f) {
  static std::map<std::string, graph::PoseGraph> cache;
  auto it = cache.find(f);
  if (it == cache.end()) it = cache.emplace(f, graph::from_file(io::read_g2o(data(f)))).first;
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

void BM_ceres(benchmark::State& st, const std::string& file, bool dogleg) {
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
    ceres::Solve(opt, &problem, &sum);
    st.PauseTiming();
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
    solve::PoseGraphSolver<residual::G2oError> s(g, opt);
    const auto r = s.solve(g.initial);
    st.PauseTiming();
    chi2 = graph::g2o_chi2(g, r.poses);
    iters = r.iterations;
    st.ResumeTiming();
  }
  st.counters["final_chi2"] = chi2;
  st.counters["iterations"] = iters;
}

}  // namespace

BENCHMARK_CAPTURE(BM_rayslam, sphere2500_gn, std::string("sphere2500.g2o"), solve::Method::gauss_newton)
    ->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK_CAPTURE(BM_rayslam, sphere2500_lm, std::string("sphere2500.g2o"), solve::Method::levenberg_marquardt)
    ->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK_CAPTURE(BM_ceres, sphere2500_lm, std::string("sphere2500.g2o"), false)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK_CAPTURE(BM_ceres, sphere2500_dogleg, std::string("sphere2500.g2o"), true)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK_CAPTURE(BM_rayslam, garage_gn, std::string("parking-garage.g2o"), solve::Method::gauss_newton)
    ->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK_CAPTURE(BM_rayslam, garage_lm, std::string("parking-garage.g2o"), solve::Method::levenberg_marquardt)
    ->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK_CAPTURE(BM_ceres, garage_lm, std::string("parking-garage.g2o"), false)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK_CAPTURE(BM_ceres, garage_dogleg, std::string("parking-garage.g2o"), true)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK_MAIN();
