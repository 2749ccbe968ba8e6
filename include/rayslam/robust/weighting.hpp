#pragma once
/// \file weighting.hpp
/// IRLS weights for a whitened residual block r ∈ ℝᴺ.
///  * per_row (MASt3R-SLAM's default): every scalar row i gets its own weight ρ′(rᵢ²);
///  * per_block (Ceres / GTSAM): the whole block gets ρ′(‖r‖²).
/// The weighted normal equations are then Σ Jᵀ·diag(w)·J δ = −Σ Jᵀ·diag(w)·r.
#include <Eigen/Core>

#include "rayslam/core/hd.hpp"
#include "rayslam/robust/loss.hpp"

namespace rayslam {
namespace robust {

enum class Weighting : int { per_row = 0, per_block = 1 };

template <class Loss, class S, int N>
RAYSLAM_HD inline Eigen::Matrix<S, N, 1> irls_weights(const Loss& loss, const Eigen::Matrix<S, N, 1>& r,
                                                      Weighting mode = Weighting::per_row) {
  Eigen::Matrix<S, N, 1> w;
  if (mode == Weighting::per_block) {
    w.setConstant(loss.weight(r.squaredNorm()));
  } else {
    for (int i = 0; i < N; ++i) w[i] = loss.weight(r[i] * r[i]);
  }
  return w;
}

/// ½·Σρ — the robust cost of the block under the chosen weighting.
template <class Loss, class S, int N>
RAYSLAM_HD inline S robust_cost(const Loss& loss, const Eigen::Matrix<S, N, 1>& r, Weighting mode = Weighting::per_row) {
  if (mode == Weighting::per_block) return S(0.5) * loss(r.squaredNorm()).rho;
  S c(0);
  for (int i = 0; i < N; ++i) c += loss(r[i] * r[i]).rho;
  return S(0.5) * c;
}

/// Calls f(Weighting::per_row) or f(Weighting::per_block) as `mode` says: a hot loop written as f runs its body
/// with the mode a constant after inlining (the branch taken out of the loop; on the device the kernel needs fewer
/// registers, since only one weighting's values are live).
template <class F>
RAYSLAM_HD inline void with_weighting(Weighting mode, F&& f) {
  if (mode == Weighting::per_block)
    f(Weighting::per_block);
  else
    f(Weighting::per_row);
}

}  // namespace robust
}  // namespace rayslam
