#pragma once
/// \file tracker.hpp
/// Frame-to-keyframe tracking (MASt3R-SLAM §3): the unknown is T = T_kf ∈ Sim(3) (frame f's points into keyframe
/// k), found by IRLS Gauss–Newton with T ← Exp(δ)·T. The residual model and the robust loss are template policies.
///
/// Inputs per keyframe pixel n: its point X_k[n], its matched pixel idx[n] in frame f (match.hpp with image 1 = the
/// frame, image 2 = the keyframe predicted in the frame's coordinates), the match flag and the match confidence q[n]
/// (MASt3R-SLAM: √(Q_f[idx]·Q_k[n])). A correspondence is used when
/// match ∧ C_f[idx] > C_conf ∧ C_k[n] > C_conf ∧ q > Q_conf and the model accepts it.
/// Convergence: relative cost decrease < rel_error or ‖δ‖ < delta_norm, at most max_iters iterations (track_loop.hpp).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <type_traits>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/core/image.hpp"
#include "rayslam/core/status.hpp"
#include "rayslam/exec/policy.hpp"
#include "rayslam/lie/sim3.hpp"
#include "rayslam/data/dense_matches.hpp"
#include "rayslam/residual/correspondence.hpp"
#include "rayslam/residual/linearize.hpp"
#include "rayslam/residual/models.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/robust/weighting.hpp"
#include "rayslam/track/ray_lanes_avx2.hpp"
#include "rayslam/track/track_loop.hpp"

namespace rayslam {
namespace track {

struct TrackParams {
  int max_iters = 50;
  double rel_error = 1e-3;
  double delta_norm = 1e-3;
  float C_conf = 0.f;
  float Q_conf = 1.5f;
  double min_match_frac = 0.05;  ///< below this fraction of usable correspondences: too_few_matches
  robust::Weighting weighting = robust::Weighting::per_row;
  /// Graduated robust scale: start with the loss widened to μ₀ = max(1, 90th percentile of |whitened residual rows|)
  /// at the initial pose and halve μ every iteration down to 1; convergence is tested only at μ = 1. Off in the reference (Huber
  /// from a close start needs none); it lets redescending kernels (Tukey, Geman–McClure, Cauchy) start far away.
  bool anneal_robust_scale = false;
  /// On x86-64 CPUs with AVX2 and FMA, RayDistance<double> correspondences are linearised four at a time
  /// (ray_lanes_avx2.hpp: the same normal equations to rounding). false: the portable path everywhere.
  bool simd = true;
};

struct TrackResult {
  lie::Sim3d T_kf;                 ///< the estimate (the initial value when status != ok)
  Status status = Status::ok;
  double match_frac = 0.0;         ///< usable correspondences / pixels (valid_opt in the reference)
  double kf_match_frac = 0.0;      ///< match ∧ q > Q_conf, over the keyframe's pixels (valid_kf)
  double unique_frac = 0.0;        ///< distinct matched frame pixels / pixels
  double initial_cost = 0.0;  ///< robust cost ½Σρ at T_init
  double cost = 0.0;          ///< robust cost at the last linearisation point (before the last step, as the reference)
  int iterations = 0;

  /// MASt3R-SLAM's keyframe criterion: min(kf_match_frac, unique_frac) < threshold.
  bool needs_new_keyframe(double threshold = 0.333) const {
    return std::min(kf_match_frac, unique_frac) < threshold;
  }
};

/// Views over caller memory. X_frame / C_frame: frame f (its own coordinates), X_kf / C_kf: the keyframe, all the
/// same size; idx, valid, q: one entry per keyframe pixel. C are the average confidences (C/N).
struct TrackInput {
  PointmapView<const float> X_frame, X_kf;
  ImageView<const float, 1> C_frame, C_kf;
  const std::int32_t* idx = nullptr;
  const std::uint8_t* valid = nullptr;
  const float* q = nullptr;
  /// Optional sub-pixel matches (u, v) in the frame, two per keyframe pixel (match.hpp's MatchResult::p). When
  /// given, the source point is interpolated there (and put on that sub-pixel's ray by calibrated models) instead of
  /// taken at the integer pixel idx[n]; this removes the half-pixel quantisation of dense integer matches. Samples
  /// that straddle a depth edge are dropped.
  const float* p_sub = nullptr;

  RAYSLAM_HD DenseMatchesView matches() const { return {idx, valid, q, p_sub}; }
  RAYSLAM_HD KeyframeView frame() const { return {X_frame, C_frame}; }
  RAYSLAM_HD KeyframeView keyframe() const { return {X_kf, C_kf}; }
};

/// The prepared correspondences: points put through the model's prepare_*, and the usable subset.
struct TrackWorkspace {
  std::vector<Eigen::Vector3d> Xs, Xm;
  std::vector<Eigen::Vector2d> uv_m;
  std::vector<double> q;
  detail::RayLaneData lanes;  ///< the same correspondences for the AVX2 lanes, when they run
};

/// Keyframe pixel n's correspondence if the tracker uses it: the prepared source / measurement points, the
/// measurement pixel and q. `j` is its (already range-checked) frame pixel idx[n]. Device-callable, shared by every
/// policy (residual/correspondence.hpp's gate, the frame's match as the source).
template <class Model>
RAYSLAM_HD inline bool track_correspondence(const Model& model, const TrackParams& prm, const TrackInput& in, int n,
                                            int j, Eigen::Vector3d& xs_out, Eigen::Vector3d& xm_out, double& um,
                                            double& vm) {
  return residual::gate_correspondence(model, prm.C_conf, prm.Q_conf, in.matches(), in.X_kf, in.C_kf, in.X_frame,
                                       in.C_frame, n, j, residual::MatchedSide::source, xs_out, xm_out, um, vm);
}

namespace detail {

inline void check_track_arguments(const TrackParams& prm, const TrackInput& in, const lie::Sim3d& T_init) {
  in.X_kf.check("track: X_kf");
  const int W = in.X_kf.width, H = in.X_kf.height;
  in.X_frame.check("track: X_frame", W, H);
  in.C_frame.check("track: C_frame", W, H);
  in.C_kf.check("track: C_kf", W, H);
  RAYSLAM_CHECK(in.idx && in.valid && in.q, "track: idx, valid and q must be given");
  RAYSLAM_CHECK(prm.max_iters >= 0, "track: max_iters must be non-negative");
  RAYSLAM_CHECK(prm.rel_error >= 0 && std::isfinite(prm.rel_error) && prm.delta_norm >= 0 &&
                    std::isfinite(prm.delta_norm),
                "track: rel_error and delta_norm must be non-negative and finite");
  RAYSLAM_CHECK(prm.C_conf == prm.C_conf && prm.Q_conf == prm.Q_conf && prm.min_match_frac >= 0 &&
                    prm.min_match_frac <= 1,
                "track: C_conf and Q_conf must not be NaN, min_match_frac must lie in [0, 1]");
  RAYSLAM_CHECK(T_init.params().allFinite() && T_init.scale() > 0 &&
                    std::abs(T_init.quaternion().squaredNorm() - 1.0) < 1e-6,
                "track: initial pose is not a valid Sim3 (finite, unit quaternion, positive scale)");
}

/// μ₀ of the graduated robust scale from the |whitened residual rows| at T_init (TrackParams::anneal_robust_scale):
/// their 90th percentile, at least 1. NaN rows (correspondences without a residual) are left out.
inline double anneal_start(std::vector<double>& a) {
  a.erase(std::remove_if(a.begin(), a.end(), [](double x) { return x != x; }), a.end());
  if (a.empty()) return 1.0;
  const std::size_t k = a.size() * 9 / 10;
  std::nth_element(a.begin(), a.begin() + std::ptrdiff_t(k), a.end());
  return std::max(1.0, a[k]);
}

/// One correspondence's |whitened residual rows| |s_i·r_i| at T into out[0 … Dim), anneal_start's data; false (out
/// untouched) when it gives no residual. Device-callable, shared by every policy.
template <class Model>
RAYSLAM_HD inline bool abs_whitened_rows(const Model& model, const lie::Sim3d& T, const Eigen::Vector3d& xs,
                                         const Eigen::Vector3d& xm, double um, double vm, double q, double* out) {
  typename Model::Residual r, s;
  Eigen::Matrix<double, Model::Dim, 7> J;
  if (!residual::residual_and_jacobian(model, T, xs, xm, um, vm, q, &r, &J, &s)) return false;
  for (int i = 0; i < Model::Dim; ++i) out[i] = fabs(double(s[i] * r[i]));
  return true;
}

/// The loop's stop rules from the tracker's parameters.
inline TrackLoopRules loop_rules(const TrackParams& prm) { return {prm.max_iters, prm.rel_error, prm.delta_norm}; }

/// res's pose, status, costs and iterations from the loop's final state; a final pose that is not a valid Sim(3)
/// is `diverged` and gives back T_init.
inline void finish_track(const TrackLoop& s, const lie::Sim3d& T_init, TrackResult& res) {
  res.T_kf = s.pose();
  res.status = s.status;
  res.initial_cost = s.initial_cost;
  res.cost = s.cost;
  res.iterations = s.iterations;
  if (res.status == Status::ok && (!(res.T_kf.scale() > 0) || !res.T_kf.params().allFinite())) {
    res.status = Status::diverged;
    res.T_kf = T_init;
  }
}

/// The IRLS Gauss–Newton iterations from T_init on the host (track_loop.hpp's steps, which the device runs too).
/// `linearize(T, μ²)` returns the normal equations of all usable correspondences at T with the loss scaled by μ².
/// Fills res (T_kf, status, costs, iterations); res's match fractions are the caller's.
template <class Linearize>
void track_iterations(const TrackParams& prm, const lie::Sim3d& T_init, double mu, Linearize&& linearize,
                      TrackResult& res) {
  TrackLoop s = TrackLoop::start(T_init, mu, prm.max_iters);
  const TrackLoopRules rules = loop_rules(prm);
  while (!s.done) track_step(rules, linearize(s.pose(), s.mu2()), s);
  finish_track(s, T_init, res);
}

}  // namespace detail

/// Tracks frame f against keyframe k from T_init. Model and Loss use double (the CPU policies accumulate in double;
/// device policies too). Invalid arguments throw rayslam::Error; numerical outcomes are in TrackResult::status.
/// Device policies run it through device_track (rayslam/cuda/track.cuh); the workspace is then unused.
template <class Policy, class Model, class Loss>
TrackResult track(const Policy& policy, const TrackParams& prm, const Model& model, const Loss& loss,
                  const TrackInput& in, const lie::Sim3d& T_init, TrackWorkspace* workspace = nullptr) {
  static_assert(residual::is_dense_model<Model>::value,
                "track::track: Model must be a dense residual model (residual/models.hpp)");
  static_assert(robust::is_loss<Loss>::value, "track::track: Loss must be a robust loss (robust/loss.hpp)");
  static_assert(std::is_same<typename Model::Scalar, double>::value && std::is_same<typename Loss::Scalar, double>::value,
                "the tracker evaluates models and losses in double");
  if constexpr (exec::is_device_policy<Policy>::value) {
    (void)workspace;
    return device_track(policy, prm, model, loss, in, T_init);
  } else {
    detail::check_track_arguments(prm, in, T_init);
    const int W = in.X_kf.width, H = in.X_kf.height, N = W * H;
    TrackResult res;
    res.T_kf = T_init;
    TrackWorkspace local;
    TrackWorkspace& ws = workspace ? *workspace : local;
    ws.Xs.clear();
    ws.Xm.clear();
    ws.uv_m.clear();
    ws.q.clear();
    ws.lanes.clear();
#if RAYSLAM_X86_SIMD
    const bool lanes = detail::has_ray_lanes<Model> && prm.simd && cpu::has_avx2_fma();
#else
    const bool lanes = false;
#endif
    std::vector<std::uint8_t> seen(std::size_t(N), 0);
    int n_kf = 0, n_unique = 0;
    for (int n = 0; n < N; ++n) {
      if (!in.valid[n]) continue;
      const int j = in.idx[n];
      RAYSLAM_CHECK(j >= 0 && j < N, "track: idx[" << n << "] = " << j << " is outside the frame (" << N << " pixels)");
      if (!seen[j]) {
        seen[j] = 1;
        ++n_unique;
      }
      if (in.q[n] > prm.Q_conf) ++n_kf;
      Eigen::Vector3d xs, xm;
      double um, vm;
      if (!track_correspondence(model, prm, in, n, j, xs, xm, um, vm)) continue;
      ws.Xs.push_back(xs);
      ws.Xm.push_back(xm);
      ws.uv_m.emplace_back(um, vm);
      ws.q.push_back(in.q[n]);
      if constexpr (detail::has_ray_lanes<Model>)
        if (lanes) ws.lanes.push(model, xs, xm, double(in.q[n]));
    }
    if (lanes) ws.lanes.pad();
    res.kf_match_frac = double(n_kf) / N;
    res.unique_frac = double(n_unique) / N;
    res.match_frac = double(ws.Xs.size()) / N;
    if (res.match_frac < prm.min_match_frac || ws.Xs.empty()) {
      res.status = Status::too_few_matches;
      return res;
    }

    const std::ptrdiff_t M = std::ptrdiff_t(ws.Xs.size());
    using Scalar = typename Loss::Scalar;
    double mu = 1.0;
    if (prm.anneal_robust_scale) {
      std::vector<double> a;
      a.reserve(std::size_t(M));
      double row[Model::Dim];
      for (std::ptrdiff_t k = 0; k < M; ++k)
        if (detail::abs_whitened_rows(model, T_init, ws.Xs[k], ws.Xm[k], ws.uv_m[k].x(), ws.uv_m[k].y(), ws.q[k], row))
          a.insert(a.end(), row, row + Model::Dim);
      mu = detail::anneal_start(a);
    }
    detail::track_iterations(prm, T_init, mu, [&](const lie::Sim3d& T, double mu2) {
      const robust::Scaled<Loss> scaled{loss, Scalar(mu2)};
#if RAYSLAM_X86_SIMD
      if constexpr (detail::has_ray_lanes<Model>)
        if (lanes)
          return residual::reduce_moment_blocks(policy, ws.lanes.size, [&](std::ptrdiff_t lo, std::ptrdiff_t hi) {
            return detail::ray_moments_avx2(model, scaled, prm.weighting, T, ws.lanes, lo, hi);
          });
#endif
      return residual::reduce_normal_equations(policy, M, [&](std::ptrdiff_t k, auto& acc) {
        residual::accumulate_pose_moments(model, scaled, prm.weighting, T, ws.Xs[k], ws.Xm[k], ws.uv_m[k].x(),
                                          ws.uv_m[k].y(), ws.q[k], acc);
      });
    }, res);
    return res;
  }
}

}  // namespace track
}  // namespace rayslam
