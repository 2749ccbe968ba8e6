#pragma once
/// \file nonlinear_solver.hpp
/// The one nonlinear least-squares driver: Gauss–Newton and Levenberg–Marquardt over any problem of problem.hpp
/// (the pose graph, the dense keyframe backend, and later bundle adjustment and the inertial smoother), with one set
/// of stop rules, Status values, an iteration log and marginal covariances.
///
/// Cost F = ½Σρ(‖r‖²). Each iteration solves (H + λ·D)δ = −g with the problem's linear solver (symbolic analysis done
/// once) and retracts x ← x ⊞ δ.
///  * Gauss–Newton (λ = 0). `monotone` (the default) rejects a step that raises F and stops there, keeping the
///    linearisation at the returned state. Without it every step is taken, as in MASt3R-SLAM's backend, and the
///    state is not re-linearised after the last step (final_cost is then the cost at the last linearisation point).
///  * automatic: monotone Gauss–Newton steps (cheap: no trial cost, quadratic convergence near the optimum) until one
///    fails — a non-finite step, or a rejected step that was predicted to help (see stalled below) — then
///    Levenberg–Marquardt from that point on, so a far start neither stops early nor costs LM's extra iterations
///    where Gauss–Newton suffices. A singular H (an ungauged component) is still Status::singular.
///  * Levenberg–Marquardt, a trust-region method: D = max(diag H, 10⁻⁶), gain ratio ϱ = (F − F′)/(−gᵀδ − ½δᵀHδ),
///    λ ← λ·max(1/3, 1 − (2ϱ − 1)³) on success, λ ← λ·ν, ν ← 2ν on failure (Nielsen 1999).
///  * Powell's dog-leg, a trust-region method (Nocedal & Wright §4.1) in the Jacobi-scaled variables y = D^½δ,
///    D = max(diag H, 10⁻¹²): the Gauss–Newton step when it lies within the radius Δ, else the steepest-descent
///    (Cauchy) step cut at Δ, else the point where the segment between them leaves the region. ϱ as for LM;
///    ϱ > 3/4: Δ ← max(Δ, 3‖y‖), ϱ < 1/4: Δ ← Δ/2 (also after a rejected step, which reuses both steps: no new
///    factorisation). Δ starts at the first Gauss–Newton step's scaled length (`trust_radius_init` > 0 overrides).
/// Stop rules: the relative decrease (F_old − F)/F_old below `relative_decrease` (Ceres's function_tolerance), the
/// step norm below `step_norm`, the cost at or below `absolute_cost` (when set), the iteration cap (Status::max_iterations, also for max_iterations = 0), and for
/// Gauss–Newton the decrease the next step would bring, ½gᵀH⁻¹g, below the relative tolerance. A failed factorisation
/// is Status::singular for Gauss–Newton and more damping for Levenberg–Marquardt, never a silent zero step; a
/// non-finite step is Status::diverged for Gauss–Newton. A run that ends on a rejected step whose predicted decrease
/// (the quadratic model's −gᵀδ − ½δᵀHδ) was above the relative tolerance of F (at least 10⁻¹⁰: rounding) plus 10⁻¹⁴
/// of the initial cost (rounding at a zero-residual optimum) stopped short of a minimum:
/// Status::stalled, however many steps were accepted before. A non-finite cost at the start is Status::invalid_input
/// with no iteration. Status::ok therefore means a stop rule of convergence fired (or the caller's on_iteration hook
/// asked to stop).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "rayslam/core/error.hpp"
#include "rayslam/core/status.hpp"
#include "rayslam/solve/problem.hpp"

namespace rayslam {
namespace solve {

enum class Method {
  gauss_newton,
  levenberg_marquardt,
  automatic,  ///< Gauss–Newton (monotone) while its steps succeed, Levenberg–Marquardt from the first failed one
  dogleg,     ///< Powell's dog-leg trust region (Jacobi-scaled)
};

inline const char* to_string(Method m) {
  switch (m) {
    case Method::gauss_newton: return "gauss_newton";
    case Method::levenberg_marquardt: return "levenberg_marquardt";
    case Method::automatic: return "automatic";
    case Method::dogleg: return "dogleg";
  }
  return "unknown";
}

struct IterationStats {
  int iteration = 0;
  double cost = 0, step = 0, lambda = 0;
  bool accepted = true;
  double linearize_s = 0, solve_s = 0;
};

struct SolverOptions {
  Method method = Method::gauss_newton;
  int max_iterations = 100;
  double relative_decrease = 1e-6;  ///< stop when (F_old − F)/F_old falls below; 0 disables
  double step_norm = 1e-10;         ///< stop when ‖δ‖ falls below
  double lambda_init = 1e-5;        ///< Levenberg–Marquardt's initial damping (relative to diag H)
  double trust_radius_init = 0;     ///< dog-leg's initial radius (scaled variables); 0: the first GN step's length
  bool monotone = true;             ///< Gauss–Newton: reject a step that raises the cost (and stop)
  /// Stop (Status::ok) once F ≤ absolute_cost, as GTSAM's absoluteErrorTol; 0 disables. For zero-residual problems
  /// (noise-free geometry) whose cost reaches the rounding floor, where relative tests only see rounding.
  double absolute_cost = 0;
  /// Gauss–Newton without `monotone`: evaluate the cost once more after the last step, so final_cost is the cost at
  /// the returned state (false: the cost at the last linearisation point, one residual pass cheaper).
  bool final_cost_at_result = true;
  /// Called after every iteration with its log entry and its step δ (empty when none could be computed); returning
  /// false stops the run there (Status::ok). For a progress log, a viewer or a time budget.
  std::function<bool(const IterationStats&, const Eigen::VectorXd&)> on_iteration;
};

struct SolveSummary {
  Status status = Status::ok;
  int iterations = 0;  ///< accepted steps
  double initial_cost = 0, final_cost = 0;
  std::vector<IterationStats> log;
  /// The last step δ computed (accepted or not), in the system's variable order; empty when none was.
  Eigen::VectorXd last_step;
};

/// Minimises the problem from `x` (updated in place). `sys` must hold the problem's structure (problem.structure(sys))
/// and `solver` is analysed on the first linearisation; on return sys holds the linearisation at x, except after a
/// non-monotone Gauss–Newton run (the last linearisation point) — marginal_covariance() reads it.
template <class Problem, class LinearSolverT>
SolveSummary minimize(Problem& problem, typename Problem::State& x, typename Problem::System& sys,
                      LinearSolverT& solver, const SolverOptions& opt) {
  using System = typename Problem::System;
  static_assert(is_problem<Problem>::value,
                "solve::minimize: Problem needs State, System, structure(), linearize(), cost() and retract() "
                "(solve/problem.hpp)");
  static_assert(is_linear_system<System>::value,
                "solve::minimize: Problem::System needs dim(), g(), damp(), undo_damping(), diagonal(), multiply() and offset() "
                "(solve/problem.hpp)");
  static_assert(is_linear_solver_for<LinearSolverT, System>::value,
                "solve::minimize: the linear solver needs analyze(sys), factorize(sys) and solve(sys, b) for "
                "Problem::System (solve/problem.hpp)");
  RAYSLAM_CHECK(opt.max_iterations >= 0, "solve::minimize: max_iterations is " << opt.max_iterations);
  RAYSLAM_CHECK(opt.lambda_init > 0 && std::isfinite(opt.lambda_init),
                "solve::minimize: lambda_init must be positive and finite, not " << opt.lambda_init);
  using clock = std::chrono::steady_clock;
  auto seconds = [](clock::time_point a) { return std::chrono::duration<double>(clock::now() - a).count(); };
  SolveSummary res;
  if (sys.dim() == 0) {  // everything pinned: nothing to do
    res.initial_cost = res.final_cost = problem.cost(x);
    return res;
  }
  bool lm = opt.method == Method::levenberg_marquardt;
  const bool fallback = opt.method == Method::automatic;  // Gauss–Newton until a step fails, then LM
  double F = problem.linearize(x, sys);
  res.initial_cost = res.final_cost = F;
  if (!std::isfinite(F)) {  // a NaN or infinite start: nothing can be decided from it
    res.status = Status::invalid_input;
    return res;
  }
  solver.analyze(sys);
  // A rejected step whose predicted decrease is significant means the run stopped short of a minimum; "significant":
  // above the relative tolerance (at least 10⁻¹⁰, where cost comparisons drown in rounding) of the current cost plus
  // 10⁻¹⁴ of the initial one (a zero-residual optimum has F ≈ 0, where any prediction exceeds a relative tolerance).
  const auto small_enough = [&](double f) { return opt.absolute_cost > 0 && f <= opt.absolute_cost; };
  auto stalled = [&](double predicted) {
    return !small_enough(F) && predicted > std::max(opt.relative_decrease, 1e-10) * F + 1e-14 * res.initial_cost;
  };
  if (small_enough(F)) return res;  // already at the cost the caller asked for
  double lambda = opt.lambda_init, nu = 2.0;
  bool caller_stop = false;
  const Eigen::VectorXd no_step;
  auto record = [&](const IterationStats& st, const Eigen::VectorXd& dx) {
    res.log.push_back(st);
    if (dx.size()) res.last_step = dx;
    if (opt.on_iteration && !opt.on_iteration(st, dx)) caller_stop = true;
  };
  // An accepted step: x ← xn, F ← new_cost() (the cost at the new x, re-linearising where the method needs it),
  // logged; true when the run stops there (the caller asked, or a convergence test fired).
  auto accept_step = [&](typename Problem::State& xn, auto&& new_cost, IterationStats& st, const Eigen::VectorXd& dx,
                         clock::time_point t1, int iteration) {
    std::swap(x, xn);
    const double Fold = F;
    F = new_cost();
    st.linearize_s = seconds(t1);
    st.cost = F;
    res.iterations = iteration;
    record(st, dx);
    return caller_stop || (opt.relative_decrease > 0 && (Fold - F) <= opt.relative_decrease * Fold) ||
           st.step < opt.step_norm || small_enough(F);
  };
  // Dog-leg's steps at the current linearisation, kept across rejected steps.
  const bool dogleg = opt.method == Method::dogleg;
  Eigen::VectorXd dl_gn, dl_sd, dl_scale;  // GN step, Cauchy step (both unscaled), D^½
  double radius = opt.trust_radius_init;
  bool dl_fresh = false;
  int it = 0;
  for (; it < opt.max_iterations && !caller_stop; ++it) {
    IterationStats st;
    st.iteration = it + 1;
    const auto t0 = clock::now();
    if (dogleg) {
      if (!dl_fresh) {
        if (!solver.factorize(sys)) {
          res.status = Status::singular;
          st.accepted = false;
          record(st, no_step);
          break;
        }
        const Eigen::VectorXd& g = sys.g();
        dl_gn = -solver.solve(sys, g);
        dl_scale = sys.diagonal().cwiseMax(1e-12).cwiseSqrt();
        const Eigen::VectorXd gs = g.cwiseQuotient(dl_scale);     // the scaled gradient D^-½ g
        const Eigen::VectorXd dir = gs.cwiseQuotient(dl_scale);   // its unscaled direction D^-1 g
        const double curv = dir.dot(sys.multiply(dir));
        dl_sd = curv > 0 ? Eigen::VectorXd(-(gs.squaredNorm() / curv) * dir) : Eigen::VectorXd(-dir);
        if (!(radius > 0)) radius = dl_gn.cwiseProduct(dl_scale).norm();
        dl_fresh = true;
      }
      if (!dl_gn.allFinite() || !dl_sd.allFinite()) {
        res.status = Status::diverged;
        st.accepted = false;
        record(st, no_step);
        break;
      }
      const Eigen::VectorXd ygn = dl_gn.cwiseProduct(dl_scale), ysd = dl_sd.cwiseProduct(dl_scale);
      Eigen::VectorXd y;
      if (ygn.norm() <= radius) {
        y = ygn;
      } else if (ysd.norm() >= radius) {
        y = (radius / ysd.norm()) * ysd;
      } else {  // ‖ysd + β(ygn − ysd)‖ = Δ, β ∈ (0, 1)
        const Eigen::VectorXd d = ygn - ysd;
        const double a = d.squaredNorm(), b = 2 * ysd.dot(d), c = ysd.squaredNorm() - radius * radius;
        const double beta = (-b + std::sqrt(std::max(0.0, b * b - 4 * a * c))) / (2 * a);
        y = ysd + beta * d;
      }
      const Eigen::VectorXd dx = y.cwiseQuotient(dl_scale);
      st.solve_s = seconds(t0);
      st.step = dx.norm();
      const auto t1 = clock::now();
      const double pred = -sys.g().dot(dx) - 0.5 * dx.dot(sys.multiply(dx));
      typename Problem::State xn = x;
      problem.retract(xn, dx, sys);
      const double Fn = problem.cost(xn);
      const double gain = pred > 0 && std::isfinite(Fn) ? (F - Fn) / pred : -1.0;
      const bool accept = gain > 0;
      if (gain > 0.75) radius = std::max(radius, 3 * y.norm());
      else if (gain < 0.25) radius = 0.5 * std::min(radius, y.norm());
      st.lambda = radius;
      st.accepted = accept;
      if (accept) {
        dl_fresh = false;
        if (accept_step(xn, [&] { return problem.linearize(x, sys); }, st, dx, t1, it + 1)) break;
      } else {
        st.cost = F;
        record(st, dx);
        if (caller_stop) break;
        if (st.step < opt.step_norm) {  // the region shrank to nothing
          if (stalled(pred)) res.status = Status::stalled;
          break;
        }
      }
      continue;
    }
    Eigen::VectorXd old_diag;
    if (lm) old_diag = sys.damp(lambda);
    const bool ok = solver.factorize(sys);
    Eigen::VectorXd dx;
    if (ok) dx = -solver.solve(sys, sys.g());
    if (lm) sys.undo_damping(old_diag);
    st.solve_s = seconds(t0);
    if (!ok || !dx.allFinite()) {
      if (!lm && fallback && ok) {  // a non-finite step: LM from here (a singular H stays Status::singular)
        lm = true;
        st.accepted = false;
        record(st, no_step);
        continue;
      }
      if (!lm) {
        res.status = ok ? Status::diverged : Status::singular;
        st.accepted = false;
        record(st, no_step);
        break;
      }
      lambda *= nu;
      nu *= 2;
      st.accepted = false;
      st.lambda = lambda;
      record(st, no_step);
      continue;
    }
    st.step = dx.norm();
    const auto t1 = clock::now();
    if (!lm && !fallback && !opt.monotone) {  // every step is taken; linearise again only when another iteration follows
      problem.retract(x, dx, sys);
      res.iterations = it + 1;
      const bool last = st.step < opt.step_norm || it + 1 == opt.max_iterations;
      const double Fold = F;
      if (!last)
        F = problem.linearize(x, sys);
      else if (opt.final_cost_at_result)
        F = problem.cost(x);
      st.linearize_s = seconds(t1);
      st.cost = F;
      record(st, dx);
      if (st.step < opt.step_norm) break;
      if (!last && opt.relative_decrease > 0 && (Fold - F) <= opt.relative_decrease * Fold) break;
    } else {
      typename Problem::State xn = x;
      problem.retract(xn, dx, sys);
      // Gauss–Newton keeps no use for the old H once factorised, so it linearises at the trial point directly.
      const double Fn = lm ? problem.cost(xn) : problem.linearize(xn, sys);
      bool accept = std::isfinite(Fn) && (lm || Fn <= F);  // GN: a step that raises the cost ends the run
      if (!lm && !accept) problem.linearize(x, sys);        // keep H (covariances) at the returned state
      // The quadratic model's decrease at x (for Gauss–Newton only needed when the step is rejected, sys then
      // holding the linearisation at x again).
      const double pred = lm || !accept ? -sys.g().dot(dx) - 0.5 * dx.dot(sys.multiply(dx)) : 0.0;
      if (lm) {
        const double gain = pred > 0 ? (F - Fn) / pred : -1.0;
        accept = accept && gain > 0;
        if (accept) {
          lambda *= std::max(1.0 / 3.0, 1.0 - std::pow(2.0 * gain - 1.0, 3));
          nu = 2.0;
        } else {
          lambda *= nu;
          nu *= 2;
        }
      }
      st.lambda = lambda;
      st.accepted = accept;
      if (accept) {
        if (accept_step(xn, [&] { return lm ? problem.linearize(x, sys) : Fn; }, st, dx, t1, it + 1)) break;
        // Gauss–Newton: the decrease the next step would bring, ½gᵀH⁻¹g, estimated with the factorisation still
        // held (of the previous H, close to the new one near convergence) — one solve instead of a factorisation.
        if (!lm && 0.5 * sys.g().dot(solver.solve(sys, sys.g())) <= opt.relative_decrease * F) break;
      } else {
        st.cost = F;
        record(st, dx);
        if (caller_stop) break;
        if (!lm && fallback && stalled(pred)) {  // Gauss–Newton failed short of a minimum: LM from here
          lm = true;
          continue;
        }
        if (!lm || st.step < opt.step_norm) {  // Gauss–Newton cannot decrease the cost further; LM's step vanished
          if (stalled(pred)) res.status = Status::stalled;
          break;
        }
      }
    }
  }
  if (it == opt.max_iterations && !caller_stop) res.status = Status::max_iterations;  // the loop ran out
  res.final_cost = F;
  return res;
}

/// The marginal covariances of the free variables `which` (blocks of H⁻¹ at the system's linearisation point, in
/// the tangent order and perturbation side of the problem's retraction), by unit-vector solves with `solver`
/// refactorised on H (no damping) — or, with `factorized`, as it already is (one factorisation for several calls).
/// A pinned variable gets zero; a singular H throws rayslam::Error.
template <int D, class System, class LinearSolverT>
std::vector<Eigen::Matrix<double, D, D>> marginal_covariances(const System& sys, LinearSolverT& solver,
                                                               const std::vector<int>& which, const char* who,
                                                               bool factorized = false) {
  static_assert(is_linear_system<System>::value && is_linear_solver_for<LinearSolverT, System>::value,
                "solve::marginal_covariances: needs a linear system and a solver for it (solve/problem.hpp)");
  std::vector<Eigen::Matrix<double, D, D>> out;
  out.reserve(which.size());
  for (int v : which) {
    Eigen::Matrix<double, D, D> cov = Eigen::Matrix<double, D, D>::Zero();
    const int o = sys.offset(v);
    if (o >= 0) {
      if (!factorized) {
        RAYSLAM_CHECK(solver.factorize(sys), who << ": the information matrix is singular "
                                                    "(a variable without usable measurements?)");
        factorized = true;
      }
      for (int k = 0; k < D; ++k) {
        Eigen::VectorXd e = Eigen::VectorXd::Zero(sys.dim());
        e[o + k] = 1.0;
        cov.col(k) = solver.solve(sys, e).template segment<D>(o);
      }
    }
    out.push_back(0.5 * (cov + cov.transpose()));
  }
  return out;
}

}  // namespace solve
}  // namespace rayslam
