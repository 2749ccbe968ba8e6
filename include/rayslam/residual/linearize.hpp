#pragma once
/// \file linearize.hpp
/// One correspondence's robust Gauss–Newton contribution to the normal equations of a Sim(3) pose T (left
/// perturbation T ← Exp(δ)·T), device-callable and shared by the tracker (and, with the adjoint, the backend).
///
///   P = T·X_s,  J = ∂r/∂P · [I | −P^ | P]   (Dim×7)
///   whitened rows w_k = s_k·r_k; robust weight ρ′(w_k²) per row, or ρ′(Σw²) for the block;
///   H += Σ_k s_k²ρ′·J_kᵀJ_k,  g += Σ_k s_k²ρ′·J_kᵀ r_k,  cost += ½Σρ(w²)   (then δ = −H⁻¹g).
#include <cstddef>
#include <vector>

#include <Eigen/Core>

#include "rayslam/core/hd.hpp"
#include "rayslam/lie/sim3.hpp"
#include "rayslam/robust/weighting.hpp"

namespace rayslam {
namespace residual {

template <class S>
struct NormalEquations7 {
  Eigen::Matrix<S, 7, 7> H = Eigen::Matrix<S, 7, 7>::Zero();
  Eigen::Matrix<S, 7, 1> g = Eigen::Matrix<S, 7, 1>::Zero();
  S cost = S(0);
  int rows = 0;  ///< correspondences that contributed

  RAYSLAM_HD void add(const NormalEquations7& o) {
    H += o.H;
    g += o.g;
    cost += o.cost;
    rows += o.rows;
  }
};

/// Evaluates the model at P = T·X_s with J = ∂r/∂T; false when the model rejects the correspondence.
template <class Model, class S>
RAYSLAM_HD inline bool residual_and_jacobian(const Model& model, const lie::Sim3<S>& T,
                                             const Eigen::Matrix<S, 3, 1>& Xs, const Eigen::Matrix<S, 3, 1>& Xm,
                                             S um, S vm, S q, typename Model::Residual* r,
                                             Eigen::Matrix<S, Model::Dim, 7>* J, typename Model::Residual* s) {
  typename lie::Sim3<S>::ActJacobian J_P_T;
  const Eigen::Matrix<S, 3, 1> P = T.act(Xs, &J_P_T);
  typename Model::Jacobian J_r_P;
  if (!model.evaluate(P, Xm, um, vm, q, r, &J_r_P, s)) return false;
  *J = J_r_P * J_P_T;
  return true;
}

/// One correspondence evaluated, whitened and robustly weighted at P: the model's residual r, √information s and
/// ∂r/∂P (in the model's scalar), and in the accumulation scalar A the IRLS weights ρ′ of the whitened rows
/// w = s∘r (per row, or the block's weight on every row) and the robust cost ½Σρ. Every accumulator below starts here.
template <class Model, class A = typename Model::Scalar>
struct WeightedResidual {
  typename Model::Residual r, s;
  typename Model::Jacobian J_r_P;
  Eigen::Matrix<A, Model::Dim, 1> rho1;
  A cost;
};

/// Fills `out` for the correspondence (P, X_m); false when the model rejects it or w or ∂r/∂P is not finite.
template <class A, class Model, class Loss, class S>
RAYSLAM_HD inline bool weigh_correspondence(const Model& model, const Loss& loss, robust::Weighting mode,
                                            const Eigen::Matrix<S, 3, 1>& P, const Eigen::Matrix<S, 3, 1>& Xm, S um,
                                            S vm, S q, WeightedResidual<Model, A>& out) {
  if (!model.evaluate(P, Xm, um, vm, q, &out.r, &out.J_r_P, &out.s)) return false;
  const typename Model::Residual w = out.s.cwiseProduct(out.r);
  if (!sm::all_finite(w) || !sm::all_finite(out.J_r_P)) return false;
  const Eigen::Matrix<A, Model::Dim, 1> wa = w.template cast<A>();
  out.rho1 = robust::irls_weights(loss, wa, mode);
  out.cost = robust::robust_cost(loss, wa, mode);
  return true;
}

/// The correspondence's rows scaled by √(s²ρ′): Jw (Dim×7) and rw = √(s²ρ′)·r, and its robust cost ½Σρ, at P = T·X_s.
/// False when the model rejects it or a value is non-finite (the direct form, which accumulate_pose uses).
template <class Model, class Loss, class S>
RAYSLAM_HD inline bool weighted_pose_rows(const Model& model, const Loss& loss, robust::Weighting mode,
                                          const lie::Sim3<S>& T, const Eigen::Matrix<S, 3, 1>& Xs,
                                          const Eigen::Matrix<S, 3, 1>& Xm, S um, S vm, S q,
                                          Eigen::Matrix<S, Model::Dim, 7>& Jw, typename Model::Residual& rws, S& cost) {
  typename lie::Sim3<S>::ActJacobian J_P_T;
  const Eigen::Matrix<S, 3, 1> P = T.act(Xs, &J_P_T);
  WeightedResidual<Model, S> c;
  if (!weigh_correspondence<S>(model, loss, mode, P, Xm, um, vm, q, c)) return false;
  const Eigen::Matrix<S, Model::Dim, 7> J = c.J_r_P * J_P_T;
  if (!sm::all_finite(J)) return false;
  cost = c.cost;
  for (int k = 0; k < Model::Dim; ++k) {
    const S a = c.s[k] * sm::sqrt(c.rho1[k]);
    Jw.row(k) = a * J.row(k);
    rws[k] = a * c.r[k];
  }
  return true;
}

template <class Model, class Loss, class S>
RAYSLAM_HD inline bool accumulate_pose(const Model& model, const Loss& loss, robust::Weighting mode,
                                       const lie::Sim3<S>& T, const Eigen::Matrix<S, 3, 1>& Xs,
                                       const Eigen::Matrix<S, 3, 1>& Xm, S um, S vm, S q, NormalEquations7<S>& ne) {
  Eigen::Matrix<S, Model::Dim, 7> Jw;
  typename Model::Residual rws;
  S cost;
  if (!weighted_pose_rows(model, loss, mode, T, Xs, Xm, um, vm, q, Jw, rws, cost)) return false;
  ne.cost += cost;
  ne.H.noalias() += Jw.transpose() * Jw;
  ne.g.noalias() += Jw.transpose() * rws;
  ++ne.rows;
  return true;
}

/// NormalEquations7 with H's upper triangle packed row by row (28 values), then g (7), cost and rows: the 37 values
/// a device thread keeps in registers and a block reduces. Same sums as accumulate_pose.
template <class S>
struct PackedNormalEquations7 {
  static constexpr int kSize = 37;
  S v[kSize];

  RAYSLAM_HD void set_zero() {
    for (int k = 0; k < kSize; ++k) v[k] = S(0);
  }
  RAYSLAM_HD void to_array(double (&out)[kSize]) const {
    for (int k = 0; k < kSize; ++k) out[k] = double(v[k]);
  }
  RAYSLAM_HD void add(const PackedNormalEquations7& o) {
    for (int k = 0; k < kSize; ++k) v[k] += o.v[k];
  }
  RAYSLAM_HD NormalEquations7<S> unpack() const {
    NormalEquations7<S> ne;
    int k = 0;
    for (int r = 0; r < 7; ++r)
      for (int c = r; c < 7; ++c) ne.H(r, c) = ne.H(c, r) = v[k++];
    for (int r = 0; r < 7; ++r) ne.g[r] = v[28 + r];
    ne.cost = v[35];
    ne.rows = int(v[36]);
    return ne;
  }
};

/// accumulate_pose into the packed form, one weighted row at a time (row_d = √(s_d²ρ′_d)·∂r_d/∂P·∂P/∂T, then the
/// rank-one update of H and g): the same sums as Jwᵀ·Jw, with only one 7-vector of the Jacobian live at a time,
/// which keeps a device thread's registers for the 37 accumulators.
///
/// The sums are in A. With A = S everything is in S. With A = float and a double model (the CUDA
/// backend's mixed precision), P = T·X_s, the model's residual, Jacobian and √information and each row's ∂r/∂T are
/// still evaluated in S — ψ(P) − ψ(X_m) cancels (five digits lost in float), and the ray rows' scale column
/// (I − ψψᵀ)P/‖P‖ is exactly zero, which float would turn into noise in the weakly constrained scale direction —
/// then the whitened residual, the robust weights (Loss in float), the weighted rows and the 37 sums run in float.
template <class Model, class Loss, class S, class A>
RAYSLAM_HD inline bool accumulate_pose_packed(const Model& model, const Loss& loss, robust::Weighting mode,
                                              const lie::Sim3<S>& T, const Eigen::Matrix<S, 3, 1>& Xs,
                                              const Eigen::Matrix<S, 3, 1>& Xm, S um, S vm, S q,
                                              PackedNormalEquations7<A>& acc) {
  const Eigen::Matrix<S, 3, 1> P = T.act(Xs);
  WeightedResidual<Model, A> c;
  if (!weigh_correspondence<A>(model, loss, mode, P, Xm, um, vm, q, c)) return false;
  acc.v[35] += c.cost;
  for (int d = 0; d < Model::Dim; ++d) {
    // ∂r_d/∂T = j·[I | −P^ | P] = [j, (P × j)ᵀ, j·P] with j = ∂r_d/∂P, in S: for the ray rows (I − ψψᵀ)/‖P‖
    // annihilates the scale column P exactly, which float would replace by rounding noise in the weakly constrained
    // scale direction.
    const S j0 = c.J_r_P(d, 0), j1 = c.J_r_P(d, 1), j2 = c.J_r_P(d, 2);
    const A a = A(c.s[d]) * sm::sqrt(c.rho1[d]);
    const A row[7] = {a * A(j0),
                      a * A(j1),
                      a * A(j2),
                      a * A(P[1] * j2 - P[2] * j1),
                      a * A(P[2] * j0 - P[0] * j2),
                      a * A(P[0] * j1 - P[1] * j0),
                      a * A(j0 * P[0] + j1 * P[1] + j2 * P[2])};
    const A rr = a * A(c.r[d]);
    int k = 0;
    for (int i = 0; i < 7; ++i)
      for (int c = i; c < 7; ++c) acc.v[k++] += row[i] * row[c];
    for (int i = 0; i < 7; ++i) acc.v[28 + i] += row[i] * rr;
  }
  acc.v[36] += A(1);
  return true;
}

/// One directed edge's contribution in world-pose coordinates (dense_backend.hpp): with the edge's normal equations
/// (H, g) of T_ij and M = Adj(T_WC_i⁻¹), H_m = MᵀHM and g_m = Mᵀg; the 14×14 block over (i, j) is
/// [[H_m, −H_m], [−H_m, H_m]] and the gradient (−g_m, g_m).
template <class S>
struct EdgeBlocks {
  Eigen::Matrix<S, 7, 7> Hm;
  Eigen::Matrix<S, 7, 1> gm;
  S cost = S(0);
  int rows = 0;
};

template <class S>
RAYSLAM_HD inline EdgeBlocks<S> edge_blocks(const NormalEquations7<S>& ne, const Eigen::Matrix<S, 7, 7>& M) {
  EdgeBlocks<S> b;
  b.Hm.noalias() = M.transpose() * ne.H * M;
  b.gm.noalias() = M.transpose() * ne.g;
  b.cost = ne.cost;
  b.rows = ne.rows;
  return b;
}

/// The same normal equations accumulated through moments of the point (for many correspondences of one pose).
/// With J = J_r_P·[I | M(P)], M(P) = [−P^ | P] = Σ_k P_k·E_k, E_k = [−e_k^ | e_k], and per correspondence
/// A = J_r_Pᵀ W J_r_P, b = J_r_Pᵀ W r:
///   H_ττ = ΣA,  H_τ· = Σ_k (Σ A·P_k)·E_k,  H_·· = Σ_kl E_kᵀ (Σ A·P_k P_l) E_l,  g_τ = Σb,  g_· = Σ_k E_kᵀ (Σ b·P_k).
/// About a third of the multiply-adds of forming J and JᵀWJ per correspondence; finalize() assembles H and g.
template <class S>
struct MomentNormalEquations7 {
  Eigen::Matrix<S, 3, 3> A0 = Eigen::Matrix<S, 3, 3>::Zero();
  Eigen::Matrix<S, 3, 3> A1[3] = {Eigen::Matrix<S, 3, 3>::Zero(), Eigen::Matrix<S, 3, 3>::Zero(),
                                  Eigen::Matrix<S, 3, 3>::Zero()};
  Eigen::Matrix<S, 3, 3> A2[6] = {Eigen::Matrix<S, 3, 3>::Zero(), Eigen::Matrix<S, 3, 3>::Zero(),
                                  Eigen::Matrix<S, 3, 3>::Zero(), Eigen::Matrix<S, 3, 3>::Zero(),
                                  Eigen::Matrix<S, 3, 3>::Zero(), Eigen::Matrix<S, 3, 3>::Zero()};  // kl = 00 01 02 11 12 22
  Eigen::Matrix<S, 3, 1> b0 = Eigen::Matrix<S, 3, 1>::Zero();
  Eigen::Matrix<S, 3, 3> b1 = Eigen::Matrix<S, 3, 3>::Zero();  // column k: Σ b·P_k
  S cost = S(0);
  int rows = 0;

  RAYSLAM_HD void add_point(const Eigen::Matrix<S, 3, 3>& A, const Eigen::Matrix<S, 3, 1>& b,
                            const Eigen::Matrix<S, 3, 1>& P) {
    A0 += A;
    int kl = 0;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Matrix<S, 3, 3> AP = P[k] * A;
      A1[k] += AP;
      for (int l = k; l < 3; ++l) A2[kl++] += P[l] * AP;
      b1.col(k) += P[k] * b;
    }
    b0 += b;
  }
  RAYSLAM_HD void add(const MomentNormalEquations7& o) {
    A0 += o.A0;
    for (int k = 0; k < 3; ++k) A1[k] += o.A1[k];
    for (int k = 0; k < 6; ++k) A2[k] += o.A2[k];
    b0 += o.b0;
    b1 += o.b1;
    cost += o.cost;
    rows += o.rows;
  }
  RAYSLAM_HD static Eigen::Matrix<S, 3, 4> E(int k) {
    Eigen::Matrix<S, 3, 4> e = Eigen::Matrix<S, 3, 4>::Zero();
    e.template leftCols<3>() = -lie::details::hat3(Eigen::Matrix<S, 3, 1>(Eigen::Matrix<S, 3, 1>::Unit(k)));
    e(k, 3) = S(1);
    return e;
  }
  RAYSLAM_HD NormalEquations7<S> finalize() const {
    NormalEquations7<S> ne;
    ne.H.template topLeftCorner<3, 3>() = A0;
    Eigen::Matrix<S, 3, 4> Htr = Eigen::Matrix<S, 3, 4>::Zero();
    Eigen::Matrix<S, 4, 4> Hrr = Eigen::Matrix<S, 4, 4>::Zero();
    Eigen::Matrix<S, 4, 1> gr = Eigen::Matrix<S, 4, 1>::Zero();
    const int idx[3][3] = {{0, 1, 2}, {1, 3, 4}, {2, 4, 5}};
    for (int k = 0; k < 3; ++k) {
      const Eigen::Matrix<S, 3, 4> Ek = E(k);
      Htr += A1[k] * Ek;
      gr += Ek.transpose() * b1.col(k);
      for (int l = 0; l < 3; ++l) Hrr += Ek.transpose() * A2[idx[k][l]] * E(l);
    }
    ne.H.template topRightCorner<3, 4>() = Htr;
    ne.H.template bottomLeftCorner<4, 3>() = Htr.transpose();
    ne.H.template bottomRightCorner<4, 4>() = Hrr;
    ne.g.template head<3>() = b0;
    ne.g.template tail<4>() = gr;
    ne.cost = cost;
    ne.rows = rows;
    return ne;
  }
};

/// accumulate_pose through moments (see MomentNormalEquations7).
template <class Model, class Loss, class S>
RAYSLAM_HD inline bool accumulate_pose_moments(const Model& model, const Loss& loss, robust::Weighting mode,
                                               const lie::Sim3<S>& T, const Eigen::Matrix<S, 3, 1>& Xs,
                                               const Eigen::Matrix<S, 3, 1>& Xm, S um, S vm, S q,
                                               MomentNormalEquations7<S>& acc) {
  const Eigen::Matrix<S, 3, 1> P = T.act(Xs);
  WeightedResidual<Model, S> c;
  if (!weigh_correspondence<S>(model, loss, mode, P, Xm, um, vm, q, c)) return false;
  acc.cost += c.cost;
  const typename Model::Residual a = c.s.cwiseProduct(c.s).cwiseProduct(c.rho1);
  const Eigen::Matrix<S, 3, Model::Dim> JtW = c.J_r_P.transpose() * a.asDiagonal();
  acc.add_point(JtW * c.J_r_P, JtW * c.r, P);
  ++acc.rows;
  return true;
}

/// The normal equations of [0, n) from moments summed per block: block(lo, hi) returns the MomentNormalEquations7
/// of [lo, hi); the policy's blocks (one local accumulator each, no false sharing) are combined in block order
/// (deterministic).
template <class Policy, class BlockFn>
NormalEquations7<double> reduce_moment_blocks(const Policy& policy, std::ptrdiff_t n, BlockFn&& block) {
  std::vector<MomentNormalEquations7<double>> part(std::size_t(policy.num_blocks(n)));
  policy.blocks(n, [&](int b, std::ptrdiff_t lo, std::ptrdiff_t hi) { part[std::size_t(b)] = block(lo, hi); });
  MomentNormalEquations7<double> sum;
  for (const auto& p : part) sum.add(p);
  return sum.finalize();
}

/// Σ over k ∈ [0, n) of fn(k, acc) (which adds correspondence k to the moment accumulator acc), through
/// reduce_moment_blocks.
template <class Policy, class Fn>
NormalEquations7<double> reduce_normal_equations(const Policy& policy, std::ptrdiff_t n, Fn&& fn) {
  return reduce_moment_blocks(policy, n, [&](std::ptrdiff_t lo, std::ptrdiff_t hi) {
    MomentNormalEquations7<double> acc;
    for (std::ptrdiff_t k = lo; k < hi; ++k) fn(k, acc);
    return acc;
  });
}

}  // namespace residual
}  // namespace rayslam
