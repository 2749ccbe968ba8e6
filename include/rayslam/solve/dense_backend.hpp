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
/// A keyframe's canonical map and confidence (views). uid ≠ 0 (core/uid.hpp) with a version lets device policies
/// keep their copy between optimisations: the same (uid, version) promises the same data.
struct DenseKeyframe {
  PointmapView<const float> X;
  ImageView<const float, 1> C;
  std::uint64_t uid = 0, version = 0;
};

/// A directed dense edge. uid ≠ 0 (core/uid.hpp) promises that the arrays stay as they are while the edge keeps
/// it (device policies then keep their copy between optimisations); give an edited edge a new uid.
struct DenseEdge {
  std::uint64_t uid = 0;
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

/// Pixel k of source keyframe j in the edge (i ← j): the prepared source and measurement points and the
/// measurement pixel, or false when the pixel gives no usable correspondence. Device-callable; the edge's arrays
/// are raw pointers (p_sub may be null) so CPU and GPU share it.
template <class Model>
RAYSLAM_HD inline bool dense_edge_correspondence(const Model& model, float C_conf, float Q_conf,
                                                 const PointmapView<const float>& Xi, const ImageView<const float, 1>& Ci,
                                                 const PointmapView<const float>& Xj, const ImageView<const float, 1>& Cj,
                                                 const std::int32_t* idx, const std::uint8_t* valid, const float* q,
                                                 const float* p_sub, int k, Eigen::Vector3d& xs_out,
                                                 Eigen::Vector3d& xm_out, double& um, double& vm) {
  if (!valid[k] || !(q[k] > Q_conf)) return false;
  const int m = idx[k], Ni = Xi.size(), Wi = Xi.width, W = Xj.width;
  if (m < 0 || m >= Ni) return false;
  if (!(Ci.at(m)[0] > C_conf) || !(Cj.at(k)[0] > C_conf)) return false;
  um = m % Wi;
  vm = m / Wi;
  Eigen::Vector3d xm = point_at(Xi, m).template cast<double>();
  if (p_sub) {
    um = p_sub[2 * k];
    vm = p_sub[2 * k + 1];
    if (!bilinear_point(Xi, um, vm, &xm)) return false;
  }
  const Eigen::Vector3d xs = point_at(Xj, k).template cast<double>();
  if (!sm::all_finite(xs) || !sm::all_finite(xm)) return false;
  xs_out = model.prepare_source(xs, double(k % W), double(k / W));
  xm_out = model.prepare_measurement(xm, um, vm);
  return true;
}

/// Linearises one directed edge at the current poses into the 7×7 normal equations of T_ij.
template <class Policy, class Model, class Loss>
residual::NormalEquations7<double> linearize_dense_edge(const Policy& policy, const DenseBackendParams& prm,
                                                        const Model& model, const Loss& loss,
                                                        const DenseKeyframe& Ki, const DenseKeyframe& Kj,
                                                        const DenseEdge& e, const lie::Sim3d& T_ij) {
  const int N = Kj.X.size();
  const float* p_sub = e.p_sub.empty() ? nullptr : e.p_sub.data();
  return residual::reduce_normal_equations(policy, N, [&](std::ptrdiff_t k, auto& acc) {
    Eigen::Vector3d xs, xm;
    double um, vm;
    if (!dense_edge_correspondence(model, prm.C_conf, prm.Q_conf, Ki.X, Ki.C, Kj.X, Kj.C, e.idx.data(), e.valid.data(),
                                   e.q.data(), p_sub, int(k), xs, xm, um, vm))
      return;
    residual::accumulate_pose_moments(model, loss, prm.weighting, T_ij, xs, xm, um, vm, double(e.q[std::size_t(k)]), acc);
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

/// The CPU policies' edge linearizer: one policy-parallel reduction per active edge.
template <class Policy>
struct HostDenseLinearizer {
  const Policy& policy;
  const DenseBackendParams& prm;
  const std::vector<DenseKeyframe>& kfs;
  const std::vector<const DenseEdge*>& active;

  template <class Model, class Loss>
  std::vector<residual::EdgeBlocks<double>> linearize(const Model& model, const Loss& loss,
                                                      const std::vector<lie::Sim3d>& T_WC) const {
    std::vector<residual::EdgeBlocks<double>> out;
    out.reserve(active.size());
    for (const DenseEdge* e : active) {
      const lie::Sim3d Ti_inv = T_WC[std::size_t(e->i)].inverse();
      const lie::Sim3d T_ij = Ti_inv * T_WC[std::size_t(e->j)];
      const auto ne = linearize_dense_edge(policy, prm, model, loss, kfs[std::size_t(e->i)], kfs[std::size_t(e->j)], *e, T_ij);
      out.push_back(residual::edge_blocks(ne, Ti_inv.Adj()));
    }
    return out;
  }
};

/// The linearizer of the active edges for `policy`. Device policies get theirs from device_dense_linearizer (found
/// by argument-dependent lookup), which uploads the keyframes and edges once; kfs and edges must not change while
/// it lives (one optimisation or covariance query).
template <class Policy>
auto make_dense_linearizer(const Policy& policy, const DenseBackendParams& prm, const std::vector<DenseKeyframe>& kfs,
                           const std::vector<const DenseEdge*>& active) {
  if constexpr (exec::is_device_policy<Policy>::value) {
    return device_dense_linearizer(policy, prm, kfs, active);
  } else {
    return HostDenseLinearizer<Policy>{policy, prm, kfs, active};
  }
}

/// Assembles H, g at T_WC from the linearizer's per-edge blocks; returns the cost and the number of edges with
/// usable correspondences.
template <class Linearizer, class Model, class Loss>
double assemble_dense(const Linearizer& lin, const Model& model, const Loss& loss, const std::vector<lie::Sim3d>& T_WC,
                      DenseProblem& P, int* used_edges) {
  P.sys.clear();
  const std::vector<residual::EdgeBlocks<double>> blocks = lin.linearize(model, loss, T_WC);
  double cost = 0;
  int used = 0;
  for (std::size_t k = 0; k < P.active.size(); ++k) {
    const DenseEdge* e = P.active[k];
    const residual::EdgeBlocks<double>& b = blocks[k];
    if (b.rows == 0) continue;
    ++used;
    cost += b.cost;
    P.sys.add(e->j, e->j, b.Hm);
    P.sys.add(e->i, e->i, b.Hm);
    P.sys.add(e->i, e->j, -b.Hm);
    P.sys.add_gradient(e->j, b.gm);
    P.sys.add_gradient(e->i, -b.gm);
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

  const auto lin = detail::make_dense_linearizer(policy, prm, kfs, P.active);
  LinearSolver solver(prm.linear_solver);
  bool analyzed = false;
  for (int it = 0; it < prm.max_iters; ++it) {
    int used = 0;
    const double cost = detail::assemble_dense(lin, model, loss, T_WC, P, &used);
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
  detail::assemble_dense(detail::make_dense_linearizer(policy, prm, kfs, P.active), model, loss, T_WC, P, nullptr);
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
