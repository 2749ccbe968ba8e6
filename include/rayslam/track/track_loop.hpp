#pragma once
/// \file track_loop.hpp
/// The tracker's IRLS Gauss–Newton loop as a state machine between linearisations, device-callable so that the host
/// policies and the CUDA policy run the same steps: the host calls track_step after each linearisation; the device
/// keeps the state in its memory and runs linearisation, reduction and track_step back to back without a host round
/// trip (cuda/track.cuh).
///
/// One step, from the normal equations (H, g) at the state's pose T: δ = −H⁻¹g through an unpivoted LDLᵀ (the system
/// is singular when a pivot is ≤ 10⁻¹²·max(1, largest pivot) or fewer than 3 correspondences contributed), then
/// T ← Exp(δ)·T. Convergence: relative cost decrease < rel_error or ‖δ‖ < delta_norm, tested only at μ = 1 (the
/// graduated robust scale μ halves every step down to 1), at most max_iters steps.
#include <cmath>

#include <Eigen/Core>

#include "rayslam/core/cholesky.hpp"
#include "rayslam/core/hd.hpp"
#include "rayslam/core/status.hpp"
#include "rayslam/lie/sim3.hpp"
#include "rayslam/residual/linearize.hpp"

namespace rayslam {
namespace track {
namespace detail {

/// The loop's stop rules: TrackParams' max_iters, rel_error and delta_norm (tracker.hpp's loop_rules).
struct TrackLoopRules {
  int max_iters;
  double rel_error, delta_norm;
};

/// Everything the loop carries between linearisations (trivially copyable: it lives in device memory on the GPU).
struct TrackLoop {
  double T[8];                ///< the current pose's parameters (translation, quaternion, scale)
  double mu = 1.0;            ///< the robust scale of the next linearisation
  double prev_cost = -1.0;    ///< the previous step's cost at μ = 1 (−1: none)
  double cost = 0.0;          ///< the cost at the last linearisation point
  double initial_cost = 0.0;  ///< the cost at T_init and μ = 1
  int iterations = 0;         ///< steps taken
  Status status = Status::ok;
  bool initial_pending = false;  ///< the next linearisation gives initial_cost only (at T_init, μ = 1; μ₀ > 1)
  bool done = false;

  RAYSLAM_HD static TrackLoop start(const lie::Sim3d& T_init, double mu0, int max_iters) {
    TrackLoop s;
    for (int k = 0; k < 8; ++k) s.T[k] = T_init.params()[k];
    s.mu = mu0;
    s.initial_pending = mu0 > 1.0;
    s.done = max_iters <= 0;
    return s;
  }
  RAYSLAM_HD lie::Sim3d pose() const { return lie::Sim3d(lie::Map<const lie::Sim3d>(T)); }
  /// The loss scale μ² of the next linearisation.
  RAYSLAM_HD double mu2() const { return initial_pending ? 1.0 : mu * mu; }
};

/// Advances the loop by the normal equations `ne` of the linearisation at s.pose() and s.mu2().
RAYSLAM_HD inline void track_step(const TrackLoopRules& rules, const residual::NormalEquations7<double>& ne,
                                  TrackLoop& s) {
  if (s.done) return;
  if (s.initial_pending) {
    s.initial_cost = ne.cost;
    s.initial_pending = false;
    return;
  }
  if (s.iterations == 0 && s.mu == 1.0) s.initial_cost = ne.cost;
  bool finite = std::isfinite(ne.cost);
  for (int i = 0; i < 7; ++i)
    for (int j = 0; j < 7; ++j) finite = finite && std::isfinite(ne.H(i, j));
  if (!finite) {
    s.status = Status::diverged;
    s.done = true;
    return;
  }
  s.cost = ne.cost;
  // Singular (or too few usable rows): a status, never a crash or a silent zero step.
  Eigen::Matrix<double, 7, 7> LD = ne.H;
  bool ok = ldlt_in_place(LD) && ne.rows >= 3;
  if (ok) {
    double dmin = LD(0, 0), dmax = LD(0, 0);
    for (int i = 1; i < 7; ++i) {
      dmin = fmin(dmin, LD(i, i));
      dmax = fmax(dmax, LD(i, i));
    }
    ok = dmin > 1e-12 * fmax(1.0, dmax);
  }
  if (!ok) {
    s.status = Status::singular;
    s.done = true;
    return;
  }
  Eigen::Matrix<double, 7, 1> delta = -ne.g;
  ldlt_solve_in_place(LD, delta);
  double dn2 = 0.0;
  for (int i = 0; i < 7; ++i) dn2 += delta[i] * delta[i];
  if (!std::isfinite(dn2)) {
    s.status = Status::diverged;
    s.done = true;
    return;
  }
  const lie::Sim3d T = lie::Sim3d::exp(delta) * s.pose();
  for (int k = 0; k < 8; ++k) s.T[k] = T.params()[k];
  ++s.iterations;
  const bool annealing = s.mu > 1.0;
  const bool small_step = std::sqrt(dn2) < rules.delta_norm;
  const bool small_change = s.prev_cost > 0 && fabs(s.prev_cost - ne.cost) / s.prev_cost < rules.rel_error;
  s.prev_cost = annealing ? -1.0 : ne.cost;
  s.mu = fmax(1.0, s.mu / 2.0);
  if ((!annealing && (small_step || small_change)) || s.iterations >= rules.max_iters) s.done = true;
}

}  // namespace detail
}  // namespace track
}  // namespace rayslam
