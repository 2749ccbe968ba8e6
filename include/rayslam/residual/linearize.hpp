#pragma once
/// \file linearize.hpp
/// One correspondence's robust Gauss–Newton contribution to the normal equations of a Sim(3) pose T (left
/// perturbation T ← Exp(δ)·T), device-callable and shared by the tracker (and, with the adjoint, the backend).
///
///   P = T·X_s,  J = ∂r/∂P · [I | −P^ | P]   (Dim×7)
///   whitened rows w_k = s_k·r_k; robust weight ρ′(w_k²) per row, or ρ′(Σw²) for the block;
///   H += Σ_k s_k²ρ′·J_kᵀJ_k,  g += Σ_k s_k²ρ′·J_kᵀ r_k,  cost += ½Σρ(w²)   (then δ = −H⁻¹g).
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

template <class Model, class Loss, class S>
RAYSLAM_HD inline bool accumulate_pose(const Model& model, const Loss& loss, robust::Weighting mode,
                                       const lie::Sim3<S>& T, const Eigen::Matrix<S, 3, 1>& Xs,
                                       const Eigen::Matrix<S, 3, 1>& Xm, S um, S vm, S q, NormalEquations7<S>& ne) {
  typename Model::Residual r, s;
  Eigen::Matrix<S, Model::Dim, 7> J;
  if (!residual_and_jacobian(model, T, Xs, Xm, um, vm, q, &r, &J, &s)) return false;
  const typename Model::Residual w = s.cwiseProduct(r);
  if (!w.allFinite() || !J.allFinite()) return false;
  const typename Model::Residual rw = robust::irls_weights(loss, w, mode);
  ne.cost += robust::robust_cost(loss, w, mode);
  // Rows scaled by √(s²ρ′): H += JwᵀJw, g += Jwᵀ(√(s²ρ′)·r).
  Eigen::Matrix<S, Model::Dim, 7> Jw;
  typename Model::Residual rws;
  for (int k = 0; k < Model::Dim; ++k) {
    const S a = s[k] * sm::sqrt(rw[k]);
    Jw.row(k) = a * J.row(k);
    rws[k] = a * r[k];
  }
  ne.H.noalias() += Jw.transpose() * Jw;
  ne.g.noalias() += Jw.transpose() * rws;
  ++ne.rows;
  return true;
}

}  // namespace residual
}  // namespace rayslam
