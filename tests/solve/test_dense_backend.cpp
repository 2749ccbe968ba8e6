// The dense keyframe backend: noise-free convergence for both residual models, the gauge, Hessian blocks and the
// world-pose mapping against finite differences, degenerate graphs, the window.
#include <doctest/doctest.h>

#include <random>

#include "rayslam/residual/models.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/solve/dense_backend.hpp"
#include "support/synth_pairs.hpp"

using namespace rayslam;
using lie::Sim3d;

namespace {

struct Graph {
  std::vector<synth::ImagePrediction> pred;
  std::vector<solve::DenseKeyframe> kfs;
  std::vector<solve::DenseEdge> edges;
  std::vector<Sim3d> truth;
  camera::Pinholed cam;
};

Graph make_graph(const synth::Predictor& P, int n, std::uint64_t seed,
                 const std::vector<std::pair<int, int>>& pairs) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Graph g;
  const auto& im = P.camera();
  g.cam = camera::Pinholed::make(im.fx, im.fy, im.cx, im.cy, im.width, im.height);
  std::vector<lie::SE3d> T;
  std::vector<synth::Render> R;
  for (int k = 0; k < n; ++k) {
    T.emplace_back(lie::SO3d::exp(Eigen::Vector3d(0.05 * u(rng), 0.4 * k / n + 0.05 * u(rng), 0.05 * u(rng))),
                   Eigen::Vector3d(0.1 * k + 0.03 * u(rng), 0.03 * u(rng), 0.05 * u(rng)));
    R.push_back(P.render(T.back()));
    auto p = P.predict_mono(T.back(), std::uint64_t(k));
    const double s = std::exp(0.2 * u(rng));
    for (auto& x : p.X) x = float(x / s);
    g.truth.emplace_back(T.back().so3(), T.back().translation(), s);
    g.pred.push_back(std::move(p));
  }
  for (const auto& p : g.pred) g.kfs.push_back({p.points(), p.conf()});
  const int N = im.width * im.height;
  for (const auto& pr : pairs) {
    for (int dir = 0; dir < 2; ++dir) {
      const int i = dir ? pr.second : pr.first, j = dir ? pr.first : pr.second;
      solve::DenseEdge e;
      e.i = i;
      e.j = j;
      e.idx.assign(N, 0);
      e.valid.assign(N, 0);
      e.q.assign(N, 0.f);
      e.p_sub.assign(2 * N, 0.f);
      for (int k = 0; k < N; ++k) {
        Eigen::Vector2d p;
        if (!P.true_match(T[i], R[i], R[j], k, &p)) continue;
        const int m = int(std::lround(p.x())) + im.width * int(std::lround(p.y()));
        e.idx[k] = m;
        e.valid[k] = 1;
        e.q[k] = std::sqrt(g.pred[i].Q[m] * g.pred[j].Q[k]);
        e.p_sub[2 * k] = float(p.x());
        e.p_sub[2 * k + 1] = float(p.y());
      }
      g.edges.push_back(std::move(e));
    }
  }
  return g;
}

double pose_error(const Sim3d& a, const Sim3d& b) {
  return std::max({(a.so3().inverse() * b.so3()).log().norm(), (a.translation() - b.translation()).norm(),
                   std::abs(std::log(a.scale() / b.scale()))});
}

/// On planes the sub-pixel measurement points are interpolated exactly (core/image.hpp); curved surfaces and
/// creases leave a few correspondences slightly inconsistent, which Huber absorbs.
template <class Model>
void check_convergence(const Model& model, const char* name, double tol) {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::none(), 256, 192);
  Graph g = make_graph(P, 4, 11, {{0, 1}, {1, 2}, {2, 3}, {0, 2}});
  std::vector<Sim3d> T = g.truth;
  std::mt19937_64 rng(2);
  std::normal_distribution<double> nd(0.0, 0.02);
  for (size_t k = 1; k < T.size(); ++k) {
    Sim3d::Tangent d;
    for (int c = 0; c < 7; ++c) d[c] = nd(rng);
    T[k] = Sim3d::exp(d) * T[k];
  }
  solve::DenseBackendParams prm;
  prm.max_iters = 20;
  const auto r = solve::optimize_dense(exec::seq, prm, model, robust::Huber<double>{}, g.kfs, g.edges, T);
  INFO(std::string(name) << ": " << r.iterations << " iterations, cost " << r.initial_cost << " -> " << r.final_cost);
  REQUIRE(r.status == Status::ok);
  CHECK(r.final_cost < r.initial_cost);
  CHECK(T[0].params() == g.truth[0].params());  // the gauge keyframe is untouched
  double worst = 0;
  for (size_t k = 0; k < T.size(); ++k) worst = std::max(worst, pose_error(T[k], g.truth[k]));
  CHECK(worst < tol);
}

}  // namespace

TEST_CASE("dense backend: a perturbed noise-free keyframe graph converges to the truth, both residual models") {
  check_convergence(residual::RayDistance<double>{}, "ray", 1e-5);
  residual::PixelLogDepth<double> calib;
  calib.cam = camera::Pinholed::make(0.8 * 256, 0.8 * 256, 127.5, 95.5, 256, 192);
  check_convergence(calib, "calibrated", 1e-5);
}

TEST_CASE("dense backend: edge Hessian and the world-pose mapping equal finite differences") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::none(), 32, 24);
  Graph g = make_graph(P, 2, 5, {{0, 1}});
  const auto& e = g.edges[0];  // (0 ← 1)
  solve::DenseBackendParams prm;
  const residual::RayDistance<double> model;
  const robust::NoLoss<double> loss;
  std::vector<Sim3d> T = g.truth;
  T[1] = Sim3d::exp(0.01 * Sim3d::Tangent::Ones()) * T[1];  // off the optimum: non-zero gradient
  auto cost_at = [&](const std::vector<Sim3d>& TT) {
    return solve::linearize_dense_edge(exec::seq, prm, model, loss, g.kfs[0], g.kfs[1], e, TT[0].inverse() * TT[1]).cost;
  };
  const Sim3d Tij = T[0].inverse() * T[1];
  const auto ne = solve::linearize_dense_edge(exec::seq, prm, model, loss, g.kfs[0], g.kfs[1], e, Tij);
  REQUIRE(ne.rows > 50);
  // Gradient with respect to left perturbations of each world pose, by central differences of the cost.
  const Eigen::Matrix<double, 7, 7> M = T[0].inverse().Adj();
  const Eigen::Matrix<double, 7, 1> g_j = M.transpose() * ne.g, g_i = -g_j;
  for (int which = 0; which < 2; ++which) {
    Eigen::Matrix<double, 7, 1> num;
    for (int c = 0; c < 7; ++c) {
      Sim3d::Tangent d = Sim3d::Tangent::Zero();
      d[c] = 1e-6;
      auto Tp = T, Tm = T;
      Tp[which] = Sim3d::exp(d) * T[which];
      Tm[which] = Sim3d::exp(-d) * T[which];
      num[c] = (cost_at(Tp) - cost_at(Tm)) / 2e-6;
    }
    const auto& an = which == 0 ? g_i : g_j;
    CHECK((num - an).norm() < 1e-5 * std::max(1.0, an.norm()));
  }
  // Hessian of T_ij: the Gauss–Newton JᵀWJ equals the finite-difference gradient's Jacobian where residuals vanish.
  const Sim3d Tstar = g.truth[0].inverse() * g.truth[1];
  const auto H0 = solve::linearize_dense_edge(exec::seq, prm, model, loss, g.kfs[0], g.kfs[1], e, Tstar).H;
  Eigen::Matrix<double, 7, 7> Hn;
  for (int c = 0; c < 7; ++c) {
    Sim3d::Tangent d = Sim3d::Tangent::Zero();
    d[c] = 1e-6;
    const auto gp = solve::linearize_dense_edge(exec::seq, prm, model, loss, g.kfs[0], g.kfs[1], e, Sim3d::exp(d) * Tstar).g;
    const auto gm = solve::linearize_dense_edge(exec::seq, prm, model, loss, g.kfs[0], g.kfs[1], e, Sim3d::exp(-d) * Tstar).g;
    Hn.col(c) = (gp - gm) / 2e-6;
  }
  CHECK((0.5 * (Hn + Hn.transpose()) - H0).norm() < 1e-3 * H0.norm());
}

TEST_CASE("dense backend: one keyframe, an edge without matches, a disconnected keyframe, bad input") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::none(), 32, 24);
  Graph g = make_graph(P, 3, 7, {{0, 1}});
  solve::DenseBackendParams prm;
  const residual::RayDistance<double> model;
  const robust::Huber<double> loss;
  SUBCASE("one keyframe: a clean no-op") {
    std::vector<Sim3d> T = {g.truth[0]};
    const auto r = solve::optimize_dense(exec::seq, prm, model, loss, {g.kfs[0]}, std::vector<solve::DenseEdge>{}, T);
    CHECK(r.status == Status::ok);
    CHECK(r.iterations == 0);
  }
  SUBCASE("keyframe 2 has no edge: singular, poses unchanged") {
    std::vector<Sim3d> T = g.truth;
    const auto r = solve::optimize_dense(exec::seq, prm, model, loss, g.kfs, g.edges, T);
    CHECK(r.status == Status::singular);
    for (size_t k = 0; k < T.size(); ++k) CHECK(T[k].params() == g.truth[k].params());
  }
  SUBCASE("an edge with zero valid matches contributes nothing; the window leaves keyframe 2 out") {
    auto edges = g.edges;
    solve::DenseEdge empty = edges[0];
    std::fill(empty.valid.begin(), empty.valid.end(), 0);
    empty.i = 2;
    empty.j = 1;
    edges.push_back(empty);
    std::vector<Sim3d> T = g.truth;
    T[1] = Sim3d::exp(0.01 * Sim3d::Tangent::Ones()) * T[1];
    prm.pinned = {0, 2};
    const auto r = solve::optimize_dense(exec::seq, prm, model, loss, g.kfs, edges, T);
    CHECK(r.status == Status::ok);
    CHECK(r.used_edges == 2);
    CHECK(pose_error(T[1], g.truth[1]) < 1e-3);
    prm.pinned = {0};
    prm.window = 1;  // only keyframe 2 would be free, and it has no usable edge: singular
    std::vector<Sim3d> T2 = g.truth;
    CHECK(solve::optimize_dense(exec::seq, prm, model, loss, g.kfs, edges, T2).status == Status::singular);
  }
  SUBCASE("bad input throws rayslam::Error") {
    std::vector<Sim3d> T = g.truth;
    auto edges = g.edges;
    edges[0].idx.resize(3);
    CHECK_THROWS_AS(solve::optimize_dense(exec::seq, prm, model, loss, g.kfs, edges, T), Error);
    edges = g.edges;
    edges[0].j = 9;
    CHECK_THROWS_AS(solve::optimize_dense(exec::seq, prm, model, loss, g.kfs, edges, T), Error);
    std::vector<Sim3d> short_T = {g.truth[0]};
    CHECK_THROWS_AS(solve::optimize_dense(exec::seq, prm, model, loss, g.kfs, g.edges, short_T), Error);
  }
}

TEST_CASE("dense backend: edges over the caller's int64 arrays, the last step, the iteration hook, the final cost") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::none(), 128, 96);
  Graph g = make_graph(P, 3, 5, {{0, 1}, {1, 2}});
  std::vector<Sim3d> T0 = g.truth;
  for (size_t k = 1; k < T0.size(); ++k) {
    Sim3d::Tangent d;
    d << 0.01, -0.02, 0.01, 0.01, 0.0, -0.01, 0.02;
    T0[k] = Sim3d::exp(double(k) * d) * T0[k];
  }
  // The same edges as views: int64 indices, the valid and q arrays of the owning edges, no p_sub.
  std::vector<std::vector<std::int64_t>> idx64;
  std::vector<solve::DenseEdge> owned, views;
  for (const auto& e : g.edges) {
    solve::DenseEdge o = e;
    o.p_sub.clear();
    owned.push_back(o);
    idx64.emplace_back(e.idx.begin(), e.idx.end());
  }
  for (size_t k = 0; k < owned.size(); ++k) {
    DenseMatchesView m;
    m.idx64 = idx64[k].data();
    m.valid = owned[k].valid.data();
    m.q = owned[k].q.data();
    views.push_back(solve::DenseEdge::viewing(owned[k].i, owned[k].j, m));
  }
  solve::DenseBackendParams prm;
  std::vector<solve::IterationStats> hook_log;
  std::vector<Eigen::VectorXd> steps;
  prm.on_iteration = [&](const solve::IterationStats& st, const Eigen::VectorXd& dx) {
    hook_log.push_back(st);
    steps.push_back(dx);
    return true;
  };
  const residual::RayDistance<double> model;
  std::vector<Sim3d> Ta = T0, Tb = T0;
  const auto ra = solve::optimize_dense(exec::seq, prm, model, robust::Huber<double>{}, g.kfs, owned, Ta);
  const auto rb = solve::optimize_dense(exec::seq, prm, model, robust::Huber<double>{}, g.kfs, views, Tb);
  REQUIRE(ra.status == Status::ok);
  for (size_t k = 0; k < Ta.size(); ++k) CHECK(Ta[k].params() == Tb[k].params());  // the same bits
  CHECK(ra.final_cost == rb.final_cost);
  CHECK(int(hook_log.size()) == ra.iterations + rb.iterations);
  REQUIRE(ra.last_step.size() == 14);  // two free keyframes
  CHECK(ra.last_step == steps[std::size_t(ra.iterations) - 1]);
  // final_cost is the cost at the returned poses: another run from there starts at it.
  solve::DenseBackendParams one;
  one.max_iters = 0;
  std::vector<Sim3d> Tc = Ta;
  const auto rc = solve::optimize_dense(exec::seq, one, model, robust::Huber<double>{}, g.kfs, owned, Tc);
  CHECK(rc.initial_cost == doctest::Approx(ra.final_cost).epsilon(1e-12));
  // Without it, final_cost is the cost at the last linearisation (the reference's behaviour).
  solve::DenseBackendParams lazy;
  lazy.final_cost_at_result = false;
  lazy.max_iters = 1;
  std::vector<Sim3d> Td = T0;
  const auto rd = solve::optimize_dense(exec::seq, lazy, model, robust::Huber<double>{}, g.kfs, owned, Td);
  CHECK(rd.final_cost == rd.initial_cost);
  CHECK(rd.initial_cost > ra.final_cost);
  // The hook stops the run: one iteration, Status::ok.
  solve::DenseBackendParams stop;
  stop.on_iteration = [](const solve::IterationStats&, const Eigen::VectorXd&) { return false; };
  std::vector<Sim3d> Te = T0;
  const auto re = solve::optimize_dense(exec::seq, stop, model, robust::Huber<double>{}, g.kfs, owned, Te);
  CHECK(re.status == Status::ok);
  CHECK(re.iterations == 1);
  // An out-of-range int64 index (beyond 2³¹) is an unusable pixel, not a wrapped one.
  idx64[0][0] = (std::int64_t(1) << 32) + owned[0].idx[0];
  std::vector<Sim3d> Tf = T0;
  CHECK_NOTHROW(solve::optimize_dense(exec::seq, prm, model, robust::Huber<double>{}, g.kfs, views, Tf));
  // A view without its arrays is refused.
  std::vector<solve::DenseEdge> broken = {solve::DenseEdge::viewing(0, 1, DenseMatchesView{nullptr, owned[0].valid.data(), nullptr})};
  CHECK_THROWS_AS(solve::optimize_dense(exec::seq, prm, model, robust::Huber<double>{}, g.kfs, broken, Tf), Error);
}
