// Property-based tests of the nonlinear least-squares driver on pose-graph problems (rapidcheck): random
// topologies and sizes, noise levels and outlier edges, SE(3) with each of its three residual models and Sim(3).
// For each: exact recovery without noise; a stationary point, and Levenberg–Marquardt never raising the cost;
// invariance to a global transform of the start, to edge order and to vertex relabelling; every linear solver
// giving the same answer; marginal covariances against a Monte-Carlo estimate; a redescending loss leaving the
// inlier solution unchanged by outlier edges. Failing cases shrink to a minimal graph and print their seed.
#include <doctest/doctest.h>

#include <cmath>
#include <random>
#include <type_traits>

#include "rayslam/graph/pose_graph.hpp"
#include "rayslam/solve/pose_graph_solver.hpp"
#include "solve/solver_properties.hpp"

using namespace rayslam;
using rayslam_test::Topology;

namespace rayslam {
inline void showValue(Status s, std::ostream& os) { os << to_string(s); }
namespace solve {
inline void showValue(Method m, std::ostream& os) { os << to_string(m); }
}  // namespace solve
}  // namespace rayslam

namespace {

template <class G>
typename G::Tangent gaussian_tangent(std::mt19937_64& rng, double sigma) {
  std::normal_distribution<double> n(0.0, sigma);
  typename G::Tangent d;
  for (int k = 0; k < G::DoF; ++k) d[k] = n(rng);
  return d;
}

/// A pose graph on `top` with true poses (from top.seed), measurements Z = T_a⁻¹T_b·Exp(ξ), ξ ~ N(0, σ²I) (σ = 0: noise-free) and
/// information 1/σ² (1e4 when noise-free), and a start perturbed by Exp(N(0, start²)) on every vertex but 0.
template <class Model>
struct Case {
  using G = typename Model::Group;
  using Graph = typename Model::Graph;
  static constexpr int D = G::DoF;
  Graph g;
  std::vector<G> truth, start;
  std::vector<std::pair<int, int>> edges;

  Case(const Topology& top, double sigma, double start_sigma, std::uint64_t salt = 0, double info_override = 0)
      : edges(top.edges()) {
    std::mt19937_64 poses(top.seed);  // the truth depends on the topology's seed alone
    for (int i = 0; i < top.n; ++i) {
      if constexpr (D == 7) truth.push_back(G::sample_uniform(poses, 3.0, 0.3));
      else truth.push_back(G::sample_uniform(poses, 3.0));
    }
    std::mt19937_64 rng(top.seed * 7919ull + salt + 1);  // noise and start: one stream per salt
    const double info = info_override > 0 ? info_override : sigma > 0 ? 1.0 / (sigma * sigma) : 1e4;
    for (const auto& e : edges) add_edge(e.first, e.second, truth[std::size_t(e.first)].inverse() * truth[std::size_t(e.second)] *
                                                            G::exp(gaussian_tangent<G>(rng, sigma)),
                                         info);
    start = truth;
    for (std::size_t i = 1; i < start.size(); ++i) start[i] = G::exp(gaussian_tangent<G>(rng, start_sigma)) * truth[i];
    g.initial = start;
  }

  void add_edge(int a, int b, const G& Z, double info) {
    if constexpr (D == 7) {
      g.edges.push_back({a, b, Z, std::sqrt(info) * Eigen::Matrix<double, 7, 7>::Identity()});
    } else {
      graph::PoseEdge e;
      e.a = a;
      e.b = b;
      e.Z = Z;
      e.information = info * graph::Mat6::Identity();
      e.sqrt_information = std::sqrt(info) * graph::Mat6::Identity();
      e.kappa = e.tau = info;
      g.edges.push_back(e);
    }
  }
};

template <class Model, class Loss = robust::NoLoss<double>>
solve::PoseGraphResult<typename Model::Group> run(const typename Model::Graph& g, const std::vector<typename Model::Group>& x0,
                                                  solve::PoseGraphOptions opt, Loss loss = {}) {
  return solve::PoseGraphSolver<Model, Loss>(g, opt, Model{}, loss).solve(x0);
}

solve::PoseGraphOptions tight(solve::Method m) {
  solve::PoseGraphOptions o;
  o.method = m;
  o.max_iterations = 200;
  o.relative_decrease = 1e-14;
  o.step_norm = 1e-13;
  return o;
}

/// The gradient norm at x (a fresh linearisation).
template <class Model>
double gradient_norm(const typename Model::Graph& g, const std::vector<typename Model::Group>& x) {
  solve::PoseGraphProblem<Model> p(g, {0});
  solve::BlockSparseSystem<Model::Group::DoF> sys;
  p.structure(sys);
  p.linearize(x, sys);
  return sys.g().norm();
}

/// Runs body<Model>() for the residual model picked by rapidcheck (shrinks towards the first).
template <class Body>
void for_a_model(Body&& body) {
  switch (*rc::gen::inRange(0, 4)) {
    case 0: body(residual::LogError{}); break;
    case 1: body(residual::G2oError{}); break;
    case 2: body(residual::Chordal{}); break;
    default: body(residual::Sim3LogError{}); break;
  }
}

constexpr int kTrials = 1000;

}  // namespace

TEST_CASE("pose-graph properties: noise-free graphs are solved exactly (GN and LM, every model)") {
  rayslam_test::rc_property("pgo exact", kTrials, [] {
    const Topology top = *rayslam_test::gen_topology(2, 14, 12);
    for_a_model([&](auto model) {
      using M = decltype(model);
      const Case<M> c(top, 0.0, 0.05);
      for (auto m : {solve::Method::gauss_newton, solve::Method::levenberg_marquardt}) {
        const auto r = run<M>(c.g, c.start, tight(m));
        RC_ASSERT(r.status == Status::ok);
        RC_ASSERT(rayslam_test::absolute_distance(r.poses, c.truth) < 1e-8);
      }
    });
  });
}

TEST_CASE("pose-graph properties: the result is a stationary point and LM never raises the cost") {
  rayslam_test::rc_property("pgo stationary", kTrials, [] {
    const Topology top = *rayslam_test::gen_topology(2, 14, 12);
    const double sigma = *rc::gen::element(0.001, 0.01, 0.05);
    for_a_model([&](auto model) {
      using M = decltype(model);
      const Case<M> c(top, sigma, 0.05);
      const double g0 = gradient_norm<M>(c.g, c.start);
      for (auto m : {solve::Method::gauss_newton, solve::Method::levenberg_marquardt}) {
        const auto r = run<M>(c.g, c.start, tight(m));
        RC_ASSERT(r.status == Status::ok);
        RC_ASSERT(r.final_cost <= r.initial_cost);
        RC_ASSERT(gradient_norm<M>(c.g, r.poses) <= 1e-6 * g0 + 1e-9);
        if (m == solve::Method::levenberg_marquardt)
          rayslam_test::assert_accepted_costs_non_increasing(r.log, r.initial_cost);
      }
    });
  });
}

TEST_CASE("pose-graph properties: invariant to a global transform of the start, edge order and vertex labels") {
  rayslam_test::rc_property("pgo invariance", kTrials, [] {
    const Topology top = *rayslam_test::gen_topology(2, 14, 12);
    for_a_model([&](auto model) {
      using M = decltype(model);
      using G = typename M::Group;
      const Case<M> c(top, 0.01, 0.05);
      const auto base = run<M>(c.g, c.start, tight(solve::Method::gauss_newton));
      RC_ASSERT(base.status == Status::ok);
      std::mt19937_64 rng(top.seed);
      // Gauge: the whole start moved by one transform (the pinned vertex too).
      G Gw;
      if constexpr (G::DoF == 7) Gw = G::sample_uniform(rng, 5.0, 0.5);
      else Gw = G::sample_uniform(rng, 5.0);
      std::vector<G> moved = c.start;
      for (auto& T : moved) T = Gw * T;
      const auto rg = run<M>(c.g, moved, tight(solve::Method::gauss_newton));
      RC_ASSERT(rg.status == Status::ok);
      RC_ASSERT(rayslam_test::relative_distance(rg.poses, base.poses) < 1e-7);
      // Edge order.
      auto shuffled = c.g;
      std::shuffle(shuffled.edges.begin(), shuffled.edges.end(), rng);
      const auto re = run<M>(shuffled, c.start, tight(solve::Method::gauss_newton));
      RC_ASSERT(rayslam_test::absolute_distance(re.poses, base.poses) < 1e-7);
      // Vertex relabelling: vertex i becomes perm[i] (0, the gauge, stays).
      const std::vector<int> perm = rayslam_test::permutation_fixing_zero(top.n, rng);
      auto relabelled = c.g;
      std::vector<G> x0(c.start.size());
      for (std::size_t i = 0; i < c.start.size(); ++i) x0[std::size_t(perm[i])] = c.start[i];
      relabelled.initial = x0;
      for (auto& e : relabelled.edges) {
        e.a = perm[std::size_t(e.a)];
        e.b = perm[std::size_t(e.b)];
      }
      const auto rl = run<M>(relabelled, x0, tight(solve::Method::gauss_newton));
      std::vector<G> back(c.start.size());
      for (std::size_t i = 0; i < c.start.size(); ++i) back[i] = rl.poses[std::size_t(perm[i])];
      RC_ASSERT(rayslam_test::absolute_distance(back, base.poses) < 1e-7);
    });
  });
}

TEST_CASE("pose-graph properties: every linear solver gives the same answer") {
  rayslam_test::rc_property("pgo linear solvers", kTrials, [] {
    const Topology top = *rayslam_test::gen_topology(2, 14, 12);
    const auto method = *rc::gen::element(solve::Method::gauss_newton, solve::Method::levenberg_marquardt);
    for_a_model([&](auto model) {
      using M = decltype(model);
      const Case<M> c(top, 0.02, 0.05);
      std::vector<std::vector<typename M::Group>> sols;
      for (auto kind : rayslam_test::linear_solver_kinds()) {
        auto opt = tight(method);
        opt.linear_solver = kind;
        const auto r = run<M>(c.g, c.start, opt);
        RC_ASSERT(r.status == Status::ok);
        sols.push_back(r.poses);
      }
      for (const auto& s : sols) RC_ASSERT(rayslam_test::absolute_distance(s, sols.front()) < 1e-7);
    });
  });
}

TEST_CASE("pose-graph properties: a redescending loss leaves the inlier solution unchanged by outlier edges") {
  rayslam_test::rc_property("pgo outliers", kTrials, [] {
    const Topology top = *rayslam_test::gen_topology(2, 14, 12);
    const int outliers = *rc::gen::inRange(1, 6);
    for_a_model([&](auto model) {
      using M = decltype(model);
      using G = typename M::Group;
      // Inliers well inside Tukey's scale (whitened error ≲ 0.5 per row at the start, also for vertices a few metres
      // from their neighbours), so no inlier edge loses its weight.
      const Case<M> c(top, 0.003, 0.001, 0, 1e3);
      const robust::Tukey<double> tukey{};  // ρ′ = 0 beyond k = 4.685: an outlier edge has no weight at all
      const auto inl = run<M>(c.g, c.start, tight(solve::Method::gauss_newton), tukey);
      RC_ASSERT(inl.status == Status::ok);
      Case<M> bad = c;
      std::mt19937_64 rng(top.seed + 17);
      std::uniform_int_distribution<int> v(0, top.n - 1);
      for (int k = 0; k < outliers; ++k) {
        const int a = v(rng), b = (a + 1 + v(rng) % std::max(1, top.n - 1)) % top.n;
        if (a == b) continue;
        // A measurement ≥ 2 rad and ≥ 10 m from the truth: whitened residual ≫ k at any start near the truth.
        typename G::Tangent d = G::Tangent::Zero();
        d.template head<3>() = Eigen::Vector3d(10.0, -10.0, 10.0);
        d.template segment<3>(3) = Eigen::Vector3d(2.0, 0.5, -0.3);
        bad.add_edge(a, b, c.truth[std::size_t(a)].inverse() * c.truth[std::size_t(b)] * G::exp(d), 1e4);
      }
      for (auto m : {solve::Method::gauss_newton, solve::Method::levenberg_marquardt}) {
        const auto rin = run<M>(c.g, c.start, tight(m), tukey);
        const auto rout = run<M>(bad.g, c.start, tight(m), tukey);
        RC_ASSERT(rout.status == Status::ok);
        RC_ASSERT(rayslam_test::absolute_distance(rout.poses, rin.poses) < 1e-7);
      }
      RC_ASSERT(rayslam_test::absolute_distance(inl.poses, c.truth) < 0.2);
    });
  });
}

TEST_CASE("pose-graph properties: marginal covariances agree with a Monte-Carlo estimate") {
  // Per graph: 400 noisy instances solved from the truth; the estimate's error δ_i = Log(T̂_i·T_i⁻¹) (the left
  // perturbation) against the marginal covariance Σ_i of one instance. E[δᵀΣ⁻¹δ] = DoF with sampling standard
  // deviation √(2·DoF/N); the check allows 4 of them plus 5 % for the linearisation.
  rayslam_test::rc_property("pgo covariance", 12, [] {
    const Topology top = *rayslam_test::gen_topology(3, 8, 4);
    for_a_model([&](auto model) {
      using M = decltype(model);
      using G = typename M::Group;
      constexpr int D = G::DoF;
      // The chordal and g2o errors are not the tangent noise's whitened value; the Log models are (Ω = I/σ²).
      if (std::is_same<M, residual::Chordal>::value || std::is_same<M, residual::G2oError>::value) return;
      const int N = 400;
      const int which = 1 + int(top.seed % std::uint32_t(top.n - 1));
      Eigen::Matrix<double, D, D> Sigma = Eigen::Matrix<double, D, D>::Identity();
      double mahal = 0;
      for (int s = 0; s < N; ++s) {
        const Case<M> c(top, 0.01, 0.0, std::uint64_t(s) + 1);  // the same truth, fresh noise
        solve::PoseGraphSolver<M> solver(c.g, tight(solve::Method::gauss_newton));
        const auto r = solver.solve(c.truth);
        RC_ASSERT(r.status == Status::ok);
        if (s == 0) Sigma = solver.marginal_covariance(which);
        const Eigen::Matrix<double, D, 1> d = (r.poses[std::size_t(which)] * c.truth[std::size_t(which)].inverse()).log();
        mahal += d.dot(Sigma.ldlt().solve(d));
      }
      mahal /= N;
      RC_ASSERT(std::abs(mahal - D) <= 4.0 * std::sqrt(2.0 * D / N) + 0.05 * D);
    });
  });
}
