#pragma once
/// \file dense_backend.hpp
/// The MASt3R-SLAM backend (§5): Gauss–Newton over all keyframe poses T_WC_k ∈ Sim(3), with dense-correspondence
/// edges and the front end's residual models and robust losses.
///
/// A directed edge (i ← j) holds, for every pixel k of keyframe j, its matched pixel idx[k] in keyframe i, a match
/// flag and a confidence q. Its residual per pixel is the model's r(P, X_m) with the measurement X_m = X_i[idx[k]]
/// (pixel idx[k] of i) and P = T_ij·X_j[k], T_ij = T_WC_i⁻¹·T_WC_j. With J the Jacobian of r for a left perturbation
/// of T_ij (residual/linearize.hpp) and M = Adj(T_WC_i⁻¹), a left perturbation of the world poses gives
/// J_j = J·M and J_i = −J·M, so each edge adds Mᵀ·H·M to the (j, j) and (i, i) blocks and −Mᵀ·H·M to (i, j).
/// The 7×7 block system is solved with the sparse linear solver (CHOLMOD by default); pinned keyframes fix the
/// gauge (default: the first, all 7 DoF including scale). Both directions of an image pair are separate edges.
///
/// Options beyond the reference: sub-pixel measurement points (p_sub, interpolated as in the tracker), and a window
/// (optimise the newest K keyframes; keyframes they share edges with enter as fixed poses; the rest is left out).
#include <algorithm>
#include <cstdint>
#include <set>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/core/image.hpp"
#include "rayslam/core/status.hpp"
#include "rayslam/exec/policy.hpp"
#include "rayslam/lie/sim3.hpp"
#include "rayslam/residual/linearize.hpp"
#include "rayslam/robust/weighting.hpp"
#include "rayslam/solve/block_sparse.hpp"
#include "rayslam/solve/linear_solver.hpp"

namespace rayslam {
namespace solve {

/// A keyframe's canonical pointmap (its own frame) and average confidence C/N.
struct DenseKeyframe {
  PointmapView<const float> X;
  ImageView<const float, 1> C;
};

struct DenseEdge {
  int i = 0, j = 0;                 ///< measurement keyframe i, source keyframe j
  std::vector<std::int32_t> idx;    ///< per pixel of j: pixel in i
  std::vector<std::uint8_t> valid;  ///< per pixel of j
  std::vector<float> q;             ///< per pixel of j
  std::vector<float> p_sub;         ///< optional: sub-pixel (u, v) in i per pixel of j
};

struct DenseBackendParams {
  int max_iters = 10;
  double delta_norm = 1e-8;
  float C_conf = 0.f, Q_conf = 1.5f;
  robust::Weighting weighting = robust::Weighting::per_row;
  std::vector<int> pinned = {0};
  int window = 0;  ///< > 0: optimise only the newest `window` keyframes (highest indices)
  LinearSolverKind linear_solver = default_linear_solver();
};

struct DenseBackendResult {
  Status status = Status::ok;
  int iterations = 0;
  double initial_cost = 0, final_cost = 0;
  int used_edges = 0;  ///< edges with at least one usable correspondence
};

/// Linearises one directed edge at the current poses into the 7×7 normal equations of T_ij.
template <class Policy, class Model, class Loss>
residual::NormalEquations7<double> linearize_dense_edge(const Policy& policy, const DenseBackendParams& prm,
                                                        const Model& model, const Loss& loss,
                                                        const DenseKeyframe& Ki, const DenseKeyframe& Kj,
                                                        const DenseEdge& e, const lie::Sim3d& T_ij) {
  const int W = Kj.X.width, N = Kj.X.size(), Ni = Ki.X.size(), Wi = Ki.X.width;
  return residual::reduce_normal_equations(policy, N, [&](std::ptrdiff_t k, auto& acc) {
    if (!e.valid[std::size_t(k)] || !(e.q[std::size_t(k)] > prm.Q_conf)) return;
    const int m = e.idx[std::size_t(k)];
    if (m < 0 || m >= Ni) return;
    if (!(Ki.C.at(m)[0] > prm.C_conf) || !(Kj.C.at(int(k))[0] > prm.C_conf)) return;
    double um = m % Wi, vm = m / Wi;
    Eigen::Vector3d xm = point_at(Ki.X, m).template cast<double>();
    if (!e.p_sub.empty()) {
      um = e.p_sub[2 * std::size_t(k)];
      vm = e.p_sub[2 * std::size_t(k) + 1];
      if (!bilinear_point(Ki.X, um, vm, &xm)) return;
    }
    const Eigen::Vector3d xs = point_at(Kj.X, int(k)).template cast<double>();
    if (!xs.allFinite() || !xm.allFinite()) return;
    residual::accumulate_pose_moments(model, loss, prm.weighting, T_ij,
                                      model.prepare_source(xs, double(k % W), double(k / W)),
                                      model.prepare_measurement(xm, um, vm), um, vm, double(e.q[std::size_t(k)]), acc);
  });
}

namespace detail {

/// The free/fixed split, the active edges and the block structure of one backend problem (shared by the optimiser
/// and the covariance query).
struct DenseProblem {
  std::vector<bool> fixed;
  std::vector<const DenseEdge*> active;
  BlockSparseSystem<7> sys;
};

inline DenseProblem dense_problem(const DenseBackendParams& prm, const std::vector<DenseKeyframe>& kfs,
                                  const std::vector<const DenseEdge*>& edges, std::size_t num_poses) {
  const int n = int(kfs.size());
  RAYSLAM_CHECK(int(num_poses) == n, "dense backend: " << num_poses << " poses for " << n << " keyframes");
  for (int k = 0; k < n; ++k) kfs[std::size_t(k)].X.check("dense backend: keyframe pointmap");
  for (const DenseEdge* ep : edges) {
    RAYSLAM_CHECK(ep, "dense backend: null edge");
    const DenseEdge& e = *ep;
    RAYSLAM_CHECK(e.i >= 0 && e.i < n && e.j >= 0 && e.j < n && e.i != e.j,
                  "dense backend: edge (" << e.i << ", " << e.j << ") is not between two of the " << n << " keyframes");
    const std::size_t N = std::size_t(kfs[std::size_t(e.j)].X.size());
    RAYSLAM_CHECK(e.idx.size() == N && e.valid.size() == N && e.q.size() == N && (e.p_sub.empty() || e.p_sub.size() == 2 * N),
                  "dense backend: edge (" << e.i << ", " << e.j << ") arrays do not match keyframe " << e.j << "'s "
                                          << N << " pixels");
  }
  DenseProblem P;
  P.fixed.assign(std::size_t(n), false);
  for (int p : prm.pinned) {
    RAYSLAM_CHECK(p >= 0 && p < n, "dense backend: pinned keyframe " << p << " outside " << n);
    P.fixed[std::size_t(p)] = true;
  }
  if (prm.window > 0)
    for (int k = 0; k < n - prm.window; ++k) P.fixed[std::size_t(k)] = true;
  std::vector<std::pair<int, int>> pairs;
  for (const DenseEdge* e : edges) {
    if (P.fixed[std::size_t(e->i)] && P.fixed[std::size_t(e->j)]) continue;  // outside the window: left out
    P.active.push_back(e);
    pairs.emplace_back(e->i, e->j);
  }
  P.sys.set_structure(n, pairs, P.fixed);
  return P;
}

inline std::vector<const DenseEdge*> pointers(const std::vector<DenseEdge>& edges) {
  std::vector<const DenseEdge*> v;
  v.reserve(edges.size());
  for (const auto& e : edges) v.push_back(&e);
  return v;
}

/// Assembles H, g at T_WC; returns the cost and the number of edges with usable correspondences.
template <class Policy, class Model, class Loss>
double assemble_dense(const Policy& policy, const DenseBackendParams& prm, const Model& model, const Loss& loss,
                      const std::vector<DenseKeyframe>& kfs, const std::vector<lie::Sim3d>& T_WC, DenseProblem& P,
                      int* used_edges) {
  P.sys.clear();
  double cost = 0;
  int used = 0;
  for (const DenseEdge* e : P.active) {
    const lie::Sim3d Ti_inv = T_WC[std::size_t(e->i)].inverse();
    const lie::Sim3d T_ij = Ti_inv * T_WC[std::size_t(e->j)];
    const auto ne = linearize_dense_edge(policy, prm, model, loss, kfs[std::size_t(e->i)], kfs[std::size_t(e->j)], *e, T_ij);
    if (ne.rows == 0) continue;
    ++used;
    cost += ne.cost;
    const Eigen::Matrix<double, 7, 7> M = Ti_inv.Adj();
    const Eigen::Matrix<double, 7, 7> Hm = M.transpose() * ne.H * M;
    const Eigen::Matrix<double, 7, 1> gm = M.transpose() * ne.g;
    P.sys.add(e->j, e->j, Hm);
    P.sys.add(e->i, e->i, Hm);
    P.sys.add(e->i, e->j, -Hm);
    P.sys.add_gradient(e->j, gm);
    P.sys.add_gradient(e->i, -gm);
  }
  if (used_edges) *used_edges = used;
  return cost;
}

}  // namespace detail

/// Optimises T_WC (one Sim3 per keyframe) in place. Invalid arguments throw rayslam::Error. The edges are given by
/// pointer (they may live in any container) or as a vector.
template <class Policy, class Model, class Loss>
DenseBackendResult optimize_dense(const Policy& policy, const DenseBackendParams& prm, const Model& model,
                                  const Loss& loss, const std::vector<DenseKeyframe>& kfs,
                                  const std::vector<const DenseEdge*>& edges, std::vector<lie::Sim3d>& T_WC) {
  const int n = int(kfs.size());
  detail::DenseProblem P = detail::dense_problem(prm, kfs, edges, T_WC.size());
  DenseBackendResult res;
  if (P.sys.dim() == 0 || P.active.empty()) return res;  // one keyframe, everything pinned, or no edges: no-op

  LinearSolver solver(prm.linear_solver);
  bool analyzed = false;
  for (int it = 0; it < prm.max_iters; ++it) {
    int used = 0;
    const double cost = detail::assemble_dense(policy, prm, model, loss, kfs, T_WC, P, &used);
    if (it == 0) res.initial_cost = cost;
    res.final_cost = cost;
    res.used_edges = used;
    if (!analyzed) {
      solver.analyze(P.sys.H());
      analyzed = true;
    }
    if (!solver.factorize(P.sys.H())) {
      res.status = Status::singular;
      return res;
    }
    const Eigen::VectorXd dx = -solver.solve(P.sys.g());
    if (!dx.allFinite()) {
      res.status = Status::diverged;
      return res;
    }
    for (int k = 0; k < n; ++k) {
      const int c = P.sys.column(k);
      if (c >= 0) T_WC[std::size_t(k)] = lie::Sim3d::exp(dx.segment<7>(7 * c)) * T_WC[std::size_t(k)];
    }
    res.iterations = it + 1;
    if (dx.norm() < prm.delta_norm) break;
  }
  return res;
}

template <class Policy, class Model, class Loss>
DenseBackendResult optimize_dense(const Policy& policy, const DenseBackendParams& prm, const Model& model,
                                  const Loss& loss, const std::vector<DenseKeyframe>& kfs,
                                  const std::vector<DenseEdge>& edges, std::vector<lie::Sim3d>& T_WC) {
  return optimize_dense(policy, prm, model, loss, kfs, detail::pointers(edges), T_WC);
}

/// Marginal covariances (7×7 blocks of H⁻¹, tangent order [τ, ω, σ], left perturbation) of the keyframes `which`
/// at the poses T_WC, under the same edges, pinning and window as optimize_dense. Pinned (or windowed-out)
/// keyframes get zero; a singular H throws rayslam::Error.
template <class Policy, class Model, class Loss>
std::vector<Eigen::Matrix<double, 7, 7>> dense_marginal_covariances(
    const Policy& policy, const DenseBackendParams& prm, const Model& model, const Loss& loss,
    const std::vector<DenseKeyframe>& kfs, const std::vector<const DenseEdge*>& edges,
    const std::vector<lie::Sim3d>& T_WC, const std::vector<int>& which) {
  detail::DenseProblem P = detail::dense_problem(prm, kfs, edges, T_WC.size());
  std::vector<Eigen::Matrix<double, 7, 7>> out;
  for (int k : which) RAYSLAM_CHECK(k >= 0 && k < int(kfs.size()), "dense covariance: keyframe " << k << " out of range");
  if (P.sys.dim() == 0 || P.active.empty()) {
    out.assign(which.size(), Eigen::Matrix<double, 7, 7>::Zero());
    return out;
  }
  detail::assemble_dense(policy, prm, model, loss, kfs, T_WC, P, nullptr);
  LinearSolver solver(prm.linear_solver);
  RAYSLAM_CHECK(solver.factorize(P.sys.H()), "dense covariance: the information matrix is singular "
                                             "(a keyframe without usable edges?)");
  for (int k : which) {
    Eigen::Matrix<double, 7, 7> cov = Eigen::Matrix<double, 7, 7>::Zero();
    const int c = P.sys.column(k);
    if (c >= 0)
      for (int r = 0; r < 7; ++r) {
        Eigen::VectorXd e = Eigen::VectorXd::Zero(P.sys.dim());
        e[7 * c + r] = 1.0;
        cov.col(r) = solver.solve(e).segment<7>(7 * c);
      }
    out.push_back(0.5 * (cov + cov.transpose()));
  }
  return out;
}

template <class Policy, class Model, class Loss>
std::vector<Eigen::Matrix<double, 7, 7>> dense_marginal_covariances(
    const Policy& policy, const DenseBackendParams& prm, const Model& model, const Loss& loss,
    const std::vector<DenseKeyframe>& kfs, const std::vector<DenseEdge>& edges, const std::vector<lie::Sim3d>& T_WC,
    const std::vector<int>& which) {
  return dense_marginal_covariances(policy, prm, model, loss, kfs, detail::pointers(edges), T_WC, which);
}

}  // namespace solve
}  // namespace rayslam
