#pragma once
/// \file dense_problem.hpp
/// The MASt3R-SLAM backend (§5) as a problem of the nonlinear least-squares driver (problem.hpp): all keyframe poses
/// T_WC_k ∈ Sim(3), with dense-correspondence edges and the front end's residual models and robust losses.
///
/// A directed edge (i ← j) holds, for every pixel k of keyframe j, its matched pixel idx[k] in keyframe i, a match
/// flag and a confidence q. Its residual per pixel is the model's r(P, X_m) with the measurement X_m = X_i[idx[k]]
/// (pixel idx[k] of i) and P = T_ij·X_j[k], T_ij = T_WC_i⁻¹·T_WC_j. With J the Jacobian of r for a left perturbation
/// of T_ij (residual/linearize.hpp) and M = Adj(T_WC_i⁻¹), a left perturbation of the world poses gives
/// J_j = J·M and J_i = −J·M, so each edge adds Mᵀ·H·M to the (j, j) and (i, i) blocks and −Mᵀ·H·M to (i, j).
/// Pinned keyframes fix the gauge (default: the first, all 7 DoF including scale). Both directions of an image pair
/// are separate edges. dense_backend.hpp runs it (optimize_dense, dense_marginal_covariances).
///
/// Options beyond the reference: sub-pixel measurement points (p_sub, interpolated as in the tracker), and a window
/// (optimise the newest K keyframes; keyframes they share edges with enter as fixed poses; the rest is left out).
#include <algorithm>
#include <cstdint>
#include <functional>
#include <optional>
#include <utility>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/core/image.hpp"
#include "rayslam/core/status.hpp"
#include "rayslam/exec/policy.hpp"
#include "rayslam/lie/sim3.hpp"
#include "rayslam/residual/correspondence.hpp"
#include "rayslam/residual/linearize.hpp"
#include "rayslam/residual/models.hpp"
#include "rayslam/robust/weighting.hpp"
#include "rayslam/solve/block_sparse.hpp"
#include "rayslam/solve/linear_solver.hpp"
#include "rayslam/solve/nonlinear_solver.hpp"
#include "rayslam/solve/problem.hpp"

namespace rayslam {
namespace solve {

/// A keyframe's canonical map and confidence (views). uid ≠ 0 (core/uid.hpp) with a version lets device policies
/// keep their copy between optimisations: the same (uid, version) promises the same data.
struct DenseKeyframe : KeyframeView {
  std::uint64_t uid = 0, version = 0;
};

/// A directed dense edge. uid ≠ 0 (core/uid.hpp) promises that the arrays stay as they are while the edge keeps
/// it (device policies then keep their copy between optimisations); give an edited edge a new uid.
/// The arrays are either the edge's own vectors or, with `external` set (viewing()), the caller's memory — one
/// entry per pixel of keyframe j, which must outlive every optimisation that uses the edge.
struct DenseEdge {
  std::uint64_t uid = 0;
  int i = 0, j = 0;                 ///< measurement keyframe i, source keyframe j
  std::vector<std::int32_t> idx;    ///< per pixel of j: pixel in i
  std::vector<std::uint8_t> valid;  ///< per pixel of j
  std::vector<float> q;             ///< per pixel of j
  std::vector<float> p_sub;         ///< optional: sub-pixel (u, v) in i per pixel of j
  DenseMatchesView external{};      ///< set: the arrays in caller memory (the vectors above stay empty)

  /// An edge over arrays the caller owns (int32 or int64 indices; no copy is made).
  static DenseEdge viewing(int i, int j, const DenseMatchesView& m) {
    DenseEdge e;
    e.i = i;
    e.j = j;
    e.external = m;
    return e;
  }
  bool is_view() const { return external.valid != nullptr || external.has_index() || external.q != nullptr; }
  DenseMatchesView matches() const {
    if (is_view()) return external;
    return {idx.data(), valid.data(), q.data(), p_sub.empty() ? nullptr : p_sub.data()};
  }
};

struct DenseBackendParams {
  int max_iters = 10;
  double delta_norm = 1e-8;  ///< stop when the step's norm falls below
  /// Gauss–Newton takes every step for max_iters iterations (the reference); Levenberg–Marquardt accepts only steps
  /// that lower the cost (nonlinear_solver.hpp).
  Method method = Method::gauss_newton;
  double lambda_init = 1e-5;       ///< Levenberg–Marquardt's initial damping
  double relative_decrease = 0.0;  ///< > 0: also stop when (F_old − F)/F_old falls below
  float C_conf = 0.f, Q_conf = 1.5f;
  robust::Weighting weighting = robust::Weighting::per_row;
  std::vector<int> pinned = {0};
  int window = 0;  ///< > 0: optimise only the newest `window` keyframes (highest indices)
  LinearSolverKind linear_solver = default_linear_solver();
  /// The cost at the returned poses (one more residual pass after Gauss–Newton's last step); false: final_cost is
  /// the cost at the last linearisation, as the reference never evaluates it.
  bool final_cost_at_result = true;
  /// Per-iteration hook (SolverOptions::on_iteration): the log entry and the step over the free keyframes.
  std::function<bool(const IterationStats&, const Eigen::VectorXd&)> on_iteration;
};

struct DenseBackendResult {
  Status status = Status::ok;
  int iterations = 0;
  double initial_cost = 0, final_cost = 0;
  int used_edges = 0;  ///< edges with at least one usable correspondence
  /// The last step: 7 rows per free keyframe in index order (tangent [τ, ω, σ], left update), as the reference's
  /// `dx`; empty when no step was computed.
  Eigen::VectorXd last_step;
};

/// Pixel k of source keyframe j in the edge (i ← j): the prepared source and measurement points and the
/// measurement pixel, or false when the pixel gives no usable correspondence. Device-callable over the data layer's
/// views (raw pointers; the matches' p_sub may be null), so CPU and GPU share it.
template <class Model>
RAYSLAM_HD inline bool dense_edge_correspondence(const Model& model, float C_conf, float Q_conf, const KeyframeView& Ki,
                                                 const KeyframeView& Kj, const DenseMatchesView& matches, int k,
                                                 Eigen::Vector3d& xs_out, Eigen::Vector3d& xm_out, double& um,
                                                 double& vm) {
  if (!matches.valid[k]) return false;
  const long long m64 = matches.index(k);
  if (m64 < 0 || m64 >= Ki.X.size()) return false;
  const int m = int(m64);
  return residual::gate_correspondence(model, C_conf, Q_conf, matches, Kj.X, Kj.C, Ki.X, Ki.C, k, m,
                                       residual::MatchedSide::measurement, xs_out, xm_out, um, vm);
}

/// Linearises one directed edge at the current poses into the 7×7 normal equations of T_ij.
template <class Policy, class Model, class Loss>
residual::NormalEquations7<double> linearize_dense_edge(const Policy& policy, const DenseBackendParams& prm,
                                                        const Model& model, const Loss& loss,
                                                        const DenseKeyframe& Ki, const DenseKeyframe& Kj,
                                                        const DenseEdge& e, const lie::Sim3d& T_ij) {
  const int N = Kj.X.size();
  const DenseMatchesView matches = e.matches();
  return residual::reduce_normal_equations(policy, N, [&](std::ptrdiff_t k, auto& acc) {
    Eigen::Vector3d xs, xm;
    double um, vm;
    if (!dense_edge_correspondence(model, prm.C_conf, prm.Q_conf, Ki, Kj, matches, int(k), xs, xm, um, vm))
      return;
    residual::accumulate_pose_moments(model, loss, prm.weighting, T_ij, xs, xm, um, vm, double(matches.q[k]), acc);
  });
}

namespace detail {

/// The free/fixed split and the active edges of one backend problem.
struct DenseLayout {
  int n = 0;
  std::vector<bool> fixed;
  std::vector<const DenseEdge*> active;
  std::vector<std::pair<int, int>> pairs;
};

inline DenseLayout dense_layout(const DenseBackendParams& prm, const std::vector<DenseKeyframe>& kfs,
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
    if (e.is_view())
      RAYSLAM_CHECK(e.external.has_index() && e.external.valid && e.external.q,
                    "dense backend: edge (" << e.i << ", " << e.j << ") views caller memory without idx, valid or q");
    else
      RAYSLAM_CHECK(e.idx.size() == N && e.valid.size() == N && e.q.size() == N && (e.p_sub.empty() || e.p_sub.size() == 2 * N),
                    "dense backend: edge (" << e.i << ", " << e.j << ") arrays do not match keyframe " << e.j << "'s "
                                            << N << " pixels");
  }
  RAYSLAM_CHECK(prm.max_iters >= 0, "dense backend: max_iters is " << prm.max_iters);
  DenseLayout L;
  L.n = n;
  L.fixed.assign(std::size_t(n), false);
  for (int p : prm.pinned) {
    RAYSLAM_CHECK(p >= 0 && p < n, "dense backend: pinned keyframe " << p << " outside " << n);
    L.fixed[std::size_t(p)] = true;
  }
  if (prm.window > 0)
    for (int k = 0; k < n - prm.window; ++k) L.fixed[std::size_t(k)] = true;
  for (const DenseEdge* e : edges) {
    if (L.fixed[std::size_t(e->i)] && L.fixed[std::size_t(e->j)]) continue;  // outside the window: left out
    L.active.push_back(e);
    L.pairs.emplace_back(e->i, e->j);
  }
  return L;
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

/// Assembles H, g at T_WC from the linearizer's per-edge blocks of `active`; returns the cost and the number of
/// edges with usable correspondences.
template <class Linearizer, class Model, class Loss>
double assemble_dense(const Linearizer& lin, const Model& model, const Loss& loss, const std::vector<lie::Sim3d>& T_WC,
                      const std::vector<const DenseEdge*>& active, BlockSparseSystem<7>& sys, int* used_edges) {
  sys.clear();
  const std::vector<residual::EdgeBlocks<double>> blocks = lin.linearize(model, loss, T_WC);
  double cost = 0;
  int used = 0;
  for (std::size_t k = 0; k < active.size(); ++k) {
    const DenseEdge* e = active[k];
    const residual::EdgeBlocks<double>& b = blocks[k];
    if (b.rows == 0) continue;
    ++used;
    cost += b.cost;
    sys.add(e->j, e->j, b.Hm);
    sys.add(e->i, e->i, b.Hm);
    sys.add(e->i, e->j, -b.Hm);
    sys.add_gradient(e->j, b.gm);
    sys.add_gradient(e->i, -b.gm);
  }
  if (used_edges) *used_edges = used;
  return cost;
}

}  // namespace detail

/// The keyframe graph as a driver problem: State = T_WC (one Sim3 per keyframe), System = 7×7 block-sparse H.
/// kfs and edges are referenced and must outlive the problem unchanged; the linearizer (device upload for device
/// policies) is made on the first linearisation. Not copyable: the linearizer refers to the problem's edge list.
template <class Policy, class Model, class Loss>
class DenseKeyframeProblem {
  static_assert(residual::is_dense_model<Model>::value,
                "DenseKeyframeProblem: Model must be a dense residual model (residual/models.hpp)");

 public:
  using State = std::vector<lie::Sim3d>;
  using System = BlockSparseSystem<7>;
  using Linearizer = decltype(detail::make_dense_linearizer(std::declval<const Policy&>(),
                                                            std::declval<const DenseBackendParams&>(),
                                                            std::declval<const std::vector<DenseKeyframe>&>(),
                                                            std::declval<const std::vector<const DenseEdge*>&>()));

  DenseKeyframeProblem(const Policy& policy, const DenseBackendParams& prm, const Model& model, const Loss& loss,
                       const std::vector<DenseKeyframe>& kfs, const std::vector<const DenseEdge*>& edges,
                       std::size_t num_poses)
      : policy_(policy), prm_(prm), model_(model), loss_(loss), kfs_(kfs),
        layout_(detail::dense_layout(prm, kfs, edges, num_poses)) {}
  DenseKeyframeProblem(const DenseKeyframeProblem&) = delete;
  DenseKeyframeProblem& operator=(const DenseKeyframeProblem&) = delete;

  /// Nothing to optimise: one keyframe, everything pinned or windowed out, or no active edge.
  bool empty() const {
    for (int k = 0; k < layout_.n; ++k)
      if (!layout_.fixed[std::size_t(k)]) return layout_.active.empty();
    return true;
  }
  /// Edges with at least one usable correspondence at the last linearisation.
  int used_edges() const { return used_; }
  const std::vector<const DenseEdge*>& active_edges() const { return layout_.active; }

  void structure(System& sys) const { sys.set_structure(layout_.n, layout_.pairs, layout_.fixed); }

  double linearize(const State& T, System& sys) {
    return detail::assemble_dense(linearizer(), model_, loss_, T, layout_.active, sys, &used_);
  }

  double cost(const State& T) {
    double c = 0;
    for (const auto& b : linearizer().linearize(model_, loss_, T))
      if (b.rows > 0) c += b.cost;
    return c;
  }

  void retract(State& T, const Eigen::VectorXd& dx, const System& sys) const { retract_left(T, dx, sys); }

 private:
  const Linearizer& linearizer() {
    if (!lin_) lin_.emplace(detail::make_dense_linearizer(policy_, prm_, kfs_, layout_.active));
    return *lin_;
  }

  const Policy& policy_;
  const DenseBackendParams& prm_;
  Model model_;
  Loss loss_;
  const std::vector<DenseKeyframe>& kfs_;
  detail::DenseLayout layout_;
  std::optional<Linearizer> lin_;
  int used_ = 0;
};

}  // namespace solve
}  // namespace rayslam
