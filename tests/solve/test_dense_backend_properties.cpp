// Property-based tests of the nonlinear least-squares driver on the dense keyframe problem (rapidcheck), for both
// dense residual models (uncalibrated RayDistance, calibrated PixelLogDepth): random keyframe graphs over a planar
// scene seen by a small pinhole (10×8 pixels), where sub-pixel measurements are interpolated exactly, so noise-free
// problems have the true poses as their exact optimum (up to the float pointmaps). Properties: exact recovery; a
// stationary point, and Levenberg–Marquardt never raising the cost; invariance to a global Sim(3) of the start, to
// edge order and to keyframe relabelling; every linear solver giving the same answer; a redescending loss (per
// block) leaving the inlier solution unchanged by outlier edges. The Monte-Carlo covariance check is in the
// pose-graph suite: here every pixel is the source of one edge and the measurement of another, so the residuals'
// noise is correlated and H⁻¹ is not the estimate's covariance.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <random>

#include "rayslam/residual/models.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/solve/dense_backend.hpp"
#include "solve/solver_properties.hpp"

using namespace rayslam;
using lie::Sim3d;
using rayslam_test::Topology;

namespace {

constexpr int W = 10, H = 8;
const camera::Pinholed kCam = camera::Pinholed::make(9.0, 9.0, 4.5, 3.5, W, H);

/// Keyframes looking at the plane z = 4 + 0.1x − 0.05y, their pointmaps (in each keyframe's own Sim(3) frame) and the
/// dense edges of the topology in both directions, with exact sub-pixel matches.
struct DenseCase {
  std::vector<Sim3d> truth, start;
  std::vector<std::vector<float>> X, C;
  std::vector<solve::DenseKeyframe> kfs;
  std::vector<solve::DenseEdge> edges;

  DenseCase(const Topology& top, double depth_noise, double start_sigma) {
    std::mt19937_64 rng(top.seed);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    std::normal_distribution<double> nd(0.0, 1.0);
    for (int k = 0; k < top.n; ++k)
      truth.emplace_back(lie::SO3d::exp(Eigen::Vector3d(0.05 * u(rng), 0.05 * u(rng), 0.05 * u(rng))),
                         Eigen::Vector3d(0.3 * u(rng), 0.3 * u(rng), 0.2 * u(rng)), std::exp(0.2 * u(rng)));
    const Eigen::Vector3d n(-0.1, 0.05, 1.0);  // plane n·X = 4
    X.resize(std::size_t(top.n));
    C.resize(std::size_t(top.n));
    for (int k = 0; k < top.n; ++k) {
      const Sim3d& T = truth[std::size_t(k)];
      for (int v = 0; v < H; ++v)
        for (int uu = 0; uu < W; ++uu) {
          const Eigen::Vector3d d = T.so3() * Eigen::Vector3d((uu - kCam.cx) / kCam.fx, (v - kCam.cy) / kCam.fy, 1.0);
          const double lambda = (4.0 - n.dot(T.translation())) / n.dot(d);
          Eigen::Vector3d Xc = T.inverse().act(Eigen::Vector3d(T.translation() + lambda * d));
          Xc *= 1.0 + depth_noise * nd(rng);
          for (int c = 0; c < 3; ++c) X[std::size_t(k)].push_back(float(Xc[c]));
          C[std::size_t(k)].push_back(2.f);
        }
    }
    for (int k = 0; k < top.n; ++k)
      kfs.push_back({PointmapView<const float>(X[std::size_t(k)].data(), W, H),
                     ImageView<const float, 1>(C[std::size_t(k)].data(), W, H)});
    for (const auto& e : top.edges()) {
      edges.push_back(edge(e.first, e.second, 0.0));
      edges.push_back(edge(e.second, e.first, 0.0));
    }
    start = truth;
    for (std::size_t k = 1; k < start.size(); ++k) {
      Sim3d::Tangent d;
      for (int c = 0; c < 7; ++c) d[c] = start_sigma * nd(rng);
      start[k] = Sim3d::exp(d) * truth[k];
    }
  }

  /// The edge (i ← j): pixel k of j matched to its true projection in i, moved by `offset` pixels in u and v.
  solve::DenseEdge edge(int i, int j, double offset) const {
    solve::DenseEdge e;
    e.i = i;
    e.j = j;
    const int N = W * H;
    e.idx.assign(N, 0);
    e.valid.assign(N, 0);
    e.q.assign(N, 0.f);
    e.p_sub.assign(2 * N, 0.f);
    const Sim3d Tij = truth[std::size_t(i)].inverse() * truth[std::size_t(j)];
    for (int k = 0; k < N; ++k) {
      const Eigen::Vector3d Xj(X[std::size_t(j)][3 * k], X[std::size_t(j)][3 * k + 1], X[std::size_t(j)][3 * k + 2]);
      const Eigen::Vector3d P = Tij.act(Xj);
      if (P.z() <= 0) continue;
      const double pu = kCam.fx * P.x() / P.z() + kCam.cx + offset, pv = kCam.fy * P.y() / P.z() + kCam.cy + offset;
      if (!(pu >= 0 && pv >= 0 && pu <= W - 1 && pv <= H - 1)) continue;
      e.idx[std::size_t(k)] = int(std::lround(pu)) + W * int(std::lround(pv));
      e.valid[std::size_t(k)] = 1;
      e.q[std::size_t(k)] = 2.f;
      e.p_sub[2 * std::size_t(k)] = float(pu);
      e.p_sub[2 * std::size_t(k) + 1] = float(pv);
    }
    return e;
  }
};

residual::PixelLogDepth<double> calibrated() {
  residual::PixelLogDepth<double> m;
  m.cam = kCam;
  return m;
}

solve::DenseBackendParams tight(solve::Method m) {
  solve::DenseBackendParams p;
  p.method = m;
  p.max_iters = 60;
  p.delta_norm = 1e-12;
  p.relative_decrease = 1e-15;
  return p;
}

template <class Model, class Loss = robust::NoLoss<double>>
std::vector<Sim3d> solve_case(const std::vector<solve::DenseKeyframe>& kfs,
                              const std::vector<solve::DenseEdge>& edges, std::vector<Sim3d> T,
                              const solve::DenseBackendParams& prm, const Model& model, Status* status = nullptr,
                              std::vector<solve::IterationStats>* log = nullptr, const Loss& loss = {}) {
  const auto r = solve::optimize_dense(exec::seq, prm, model, loss, kfs, edges, T, log);
  if (status) *status = r.status;
  return T;
}

template <class Model>
double gradient_norm(const DenseCase& c, const std::vector<Sim3d>& T, const Model& model) {
  const solve::DenseBackendParams prm;
  const auto ptrs = solve::detail::pointers(c.edges);
  solve::DenseKeyframeProblem<exec::Seq, Model, robust::NoLoss<double>> p(exec::seq, prm, model, {}, c.kfs, ptrs,
                                                                          T.size());
  solve::BlockSparseSystem<7> sys;
  p.structure(sys);
  p.linearize(T, sys);
  return sys.g().norm();
}

template <class Body>
void for_a_model(Body&& body) {
  if (*rc::gen::inRange(0, 2) == 0) body(residual::RayDistance<double>{});
  else body(calibrated());
}

constexpr int kTrials = 1000;

}  // namespace

TEST_CASE("dense backend properties: noise-free keyframe graphs are solved exactly (GN and LM, both models)") {
  rayslam_test::rc_property("dense exact", kTrials, [] {
    const Topology top = *rayslam_test::gen_topology(2, 5, 3);
    const DenseCase c(top, 0.0, 0.01);
    for_a_model([&](const auto& model) {
      for (auto m : {solve::Method::gauss_newton, solve::Method::levenberg_marquardt}) {
        Status st;
        const auto T = solve_case(c.kfs, c.edges, c.start, tight(m), model, &st);
        RC_ASSERT(st == Status::ok);
        RC_ASSERT(rayslam_test::absolute_distance(T, c.truth) < 2e-5);
      }
    });
  });
}

TEST_CASE("dense backend properties: a stationary point, and LM never raises the cost") {
  rayslam_test::rc_property("dense stationary", kTrials, [] {
    const Topology top = *rayslam_test::gen_topology(2, 5, 3);
    const DenseCase c(top, 1e-3, 0.01);
    for_a_model([&](const auto& model) {
      const double g0 = gradient_norm(c, c.start, model);
      for (auto m : {solve::Method::gauss_newton, solve::Method::levenberg_marquardt}) {
        Status st;
        std::vector<solve::IterationStats> log;
        const auto T = solve_case(c.kfs, c.edges, c.start, tight(m), model, &st, &log);
        RC_ASSERT(st == Status::ok);
        RC_ASSERT(gradient_norm(c, T, model) <= 1e-5 * g0 + 1e-6);
        if (m == solve::Method::levenberg_marquardt)
          rayslam_test::assert_accepted_costs_non_increasing(log, std::numeric_limits<double>::infinity());
      }
    });
  });
}

TEST_CASE("dense backend properties: invariant to a global Sim(3) of the start, edge order and keyframe labels") {
  rayslam_test::rc_property("dense invariance", kTrials, [] {
    const Topology top = *rayslam_test::gen_topology(2, 5, 3);
    const DenseCase c(top, 1e-3, 0.01);
    for_a_model([&](const auto& model) {
      const auto prm = tight(solve::Method::gauss_newton);
      const auto base = solve_case(c.kfs, c.edges, c.start, prm, model);
      std::mt19937_64 rng(top.seed + 3);
      const Sim3d G = Sim3d::sample_uniform(rng, 3.0, 0.5);
      std::vector<Sim3d> moved = c.start;
      for (auto& T : moved) T = G * T;
      RC_ASSERT(rayslam_test::relative_distance(solve_case(c.kfs, c.edges, moved, prm, model), base) < 1e-7);
      auto shuffled = c.edges;
      std::shuffle(shuffled.begin(), shuffled.end(), rng);
      RC_ASSERT(rayslam_test::absolute_distance(solve_case(c.kfs, shuffled, c.start, prm, model), base) < 1e-8);
      const std::vector<int> perm = rayslam_test::permutation_fixing_zero(top.n, rng);
      std::vector<solve::DenseKeyframe> kfs(c.kfs.size());
      std::vector<Sim3d> x0(c.start.size());
      for (std::size_t k = 0; k < kfs.size(); ++k) {
        kfs[std::size_t(perm[k])] = c.kfs[k];
        x0[std::size_t(perm[k])] = c.start[k];
      }
      auto relabelled = c.edges;
      for (auto& e : relabelled) {
        e.i = perm[std::size_t(e.i)];
        e.j = perm[std::size_t(e.j)];
      }
      const auto rl = solve_case(kfs, relabelled, x0, prm, model);
      std::vector<Sim3d> back(rl.size());
      for (std::size_t k = 0; k < rl.size(); ++k) back[k] = rl[std::size_t(perm[k])];
      RC_ASSERT(rayslam_test::absolute_distance(back, base) < 1e-8);
    });
  });
}

TEST_CASE("dense backend properties: every linear solver gives the same answer") {
  rayslam_test::rc_property("dense linear solvers", kTrials, [] {
    const Topology top = *rayslam_test::gen_topology(2, 5, 3);
    const DenseCase c(top, 1e-3, 0.01);
    const auto method = *rc::gen::element(solve::Method::gauss_newton, solve::Method::levenberg_marquardt);
    for_a_model([&](const auto& model) {
      std::vector<std::vector<Sim3d>> sols;
      for (auto kind : rayslam_test::linear_solver_kinds()) {
        auto prm = tight(method);
        prm.linear_solver = kind;
        sols.push_back(solve_case(c.kfs, c.edges, c.start, prm, model));
      }
      for (const auto& s : sols) RC_ASSERT(rayslam_test::absolute_distance(s, sols.front()) < 1e-8);
    });
  });
}

TEST_CASE("dense backend properties: a redescending loss leaves the inlier solution unchanged by outlier edges") {
  rayslam_test::rc_property("dense outliers", kTrials, [] {
    const Topology top = *rayslam_test::gen_topology(2, 5, 3);
    const DenseCase c(top, 1e-4, 0.002);
    const double offset = *rc::gen::element(3.0, -3.0, 4.0);
    for_a_model([&](const auto& model) {
      auto prm = tight(solve::Method::gauss_newton);
      prm.weighting = robust::Weighting::per_block;  // a wrong match is one outlier block (its rows together)
      const robust::Tukey<double> tukey{};
      auto bad = c.edges;
      for (const auto& e : top.edges()) bad.push_back(c.edge(e.second, e.first, offset));  // matches off by 3–4 px
      Status s1, s2;
      const auto a = solve_case(c.kfs, c.edges, c.start, prm, model, &s1, nullptr, tukey);
      const auto b = solve_case(c.kfs, bad, c.start, prm, model, &s2, nullptr, tukey);
      RC_ASSERT(s1 == Status::ok);
      RC_ASSERT(s2 == Status::ok);
      RC_ASSERT(rayslam_test::absolute_distance(a, b) < 1e-8);
    });
  });
}
