#pragma once
/// \file fusion.hpp
/// Fusion of a new prediction of the keyframe's pixels (already in the keyframe's frame, X' = T_kf·X_kf) into the
/// keyframe's canonical pointmap (MASt3R-SLAM §4). Per pixel, device-callable; first call (updates == 0) copies.
///  * weighted_pointmap (default): X ← (C·X + C′·X′)/(C + C′), C ← C + C′;
///  * weighted_spherical: the same weighted mean of (r, φ, θ), with φ averaged on the circle (atan2 of the weighted
///    sin/cos sums — the reference averages φ linearly and breaks across ±π);
///  * recent: X ← X′, C ← C′;  first: only the first prediction is kept;
///  * best_score: the whole map is replaced when the new map's score (median or mean of C′) beats the stored one;
///  * indep_conf: pixels where C′ > C are replaced.
/// A non-finite new point or a non-positive or non-finite C′ leaves the pixel unchanged; C + C′ saturates at the
/// largest float (the mean is then taken with scaled weights), so the map never holds an infinite or NaN value. `count` (N) grows by one per weighted
/// update, so C/N is the average confidence used downstream.
#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Core>

#include "rayslam/core/error.hpp"
#include "rayslam/core/hd.hpp"
#include "rayslam/core/image.hpp"
#include "rayslam/exec/policy.hpp"

namespace rayslam {
namespace track {

enum class FusionMode { weighted_pointmap, weighted_spherical, recent, first, best_score, indep_conf };
enum class FusionScore { median, mean };

/// A keyframe's canonical pointmap (its own frame), accumulated confidence and counters.
struct CanonicalMap {
  int width = 0, height = 0;
  std::vector<float> X;  ///< H·W·3
  std::vector<float> C;  ///< accumulated confidence
  int count = 0;         ///< N: weighted updates so far
  int updates = 0;       ///< every fuse() call
  float score = 0.f;     ///< best_score: the stored map's score

  float average_conf(int n) const { return count > 0 ? C[std::size_t(n)] / float(count) : 0.f; }
};

namespace detail {
RAYSLAM_HD inline bool usable(const float* x, float c) {
  return c > 0.f && std::isfinite(c) && std::isfinite(x[0]) && std::isfinite(x[1]) && std::isfinite(x[2]);
}
/// Above this total weight the weighted sums c·X could overflow a float: the means switch to normalised weights.
constexpr float kLargeWeight = 1e30f;
/// The map's confidence as a weight: 0 for an empty or unusable pixel.
RAYSLAM_HD inline float map_weight(const float* X, float C) { return C > 0.f && std::isfinite(C) && std::isfinite(X[0]) ? C : 0.f; }
/// c + c′ saturated at the largest float: two huge confidences never make an infinite one.
RAYSLAM_HD inline float weight_sum(float c, float cn) {
  const float w = c + cn;
  return std::isfinite(w) ? w : 3.402823466e38f;
}
}  // namespace detail

RAYSLAM_HD inline void fuse_weighted_pointmap(float* X, float* C, const float* Xn, float Cn) {
  if (!detail::usable(Xn, Cn)) return;
  const float c = detail::map_weight(X, *C);
  const float w = c + Cn;
  if (c == 0.f) {  // an empty (or non-finite) pixel takes the new point: 0·NaN would keep it NaN
    for (int k = 0; k < 3; ++k) X[k] = Xn[k];
  } else if (w <= detail::kLargeWeight) {
    for (int k = 0; k < 3; ++k) X[k] = (c * X[k] + Cn * Xn[k]) / w;
  } else {  // c·X or c + c′ could overflow: the same mean as X + t·(X′ − X), t = c′/(c + c′) = 1/(1 + c/c′)
    const float t = 1.f / (1.f + c / Cn);
    for (int k = 0; k < 3; ++k) X[k] += t * (Xn[k] - X[k]);
  }
  *C = detail::weight_sum(c, Cn);
}

RAYSLAM_HD inline void fuse_weighted_spherical(float* X, float* C, const float* Xn, float Cn) {
  if (!detail::usable(Xn, Cn)) return;
  const float c0 = detail::map_weight(X, *C);
  float c = c0, cn = Cn;
  if (!(c + cn <= detail::kLargeWeight)) {  // c·r could overflow: the same mean with weights (1 − t, t)
    const float t = 1.f / (1.f + c / cn);
    c = 1.f - t;
    cn = t;
  }
  const float w = c + cn;
  auto sph = [](const float* p, float& r, float& phi, float& theta) {
    r = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
    phi = std::atan2(p[1], p[0]);
    theta = r > 0.f ? std::acos(std::fmax(-1.f, std::fmin(1.f, p[2] / r))) : 0.f;
  };
  float r0 = 0, p0 = 0, t0 = 0, r1, p1, t1;
  if (c > 0.f) sph(X, r0, p0, t0);
  sph(Xn, r1, p1, t1);
  const float r = (c * r0 + cn * r1) / w;
  const float th = (c * t0 + cn * t1) / w;
  const float ph = std::atan2(c * std::sin(p0) + cn * std::sin(p1), c * std::cos(p0) + cn * std::cos(p1));
  X[0] = r * std::sin(th) * std::cos(ph);
  X[1] = r * std::sin(th) * std::sin(ph);
  X[2] = r * std::cos(th);
  *C = detail::weight_sum(c0, Cn);
}

RAYSLAM_HD inline void fuse_replace(float* X, float* C, const float* Xn, float Cn) {
  if (!detail::usable(Xn, Cn)) return;
  for (int k = 0; k < 3; ++k) X[k] = Xn[k];
  *C = Cn;
}

RAYSLAM_HD inline void fuse_indep_conf(float* X, float* C, const float* Xn, float Cn) {
  if (detail::usable(Xn, Cn) && Cn > *C) fuse_replace(X, C, Xn, Cn);
}

inline float map_score(const ImageView<const float, 1>& C, FusionScore how) {
  std::vector<float> v;
  v.reserve(std::size_t(C.size()));
  for (int n = 0; n < C.size(); ++n)
    if (std::isfinite(C.at(n)[0])) v.push_back(C.at(n)[0]);
  if (v.empty()) return 0.f;
  if (how == FusionScore::mean) {
    double s = 0;
    for (float x : v) s += x;
    return float(s / double(v.size()));
  }
  std::nth_element(v.begin(), v.begin() + std::ptrdiff_t(v.size() / 2), v.end());
  return v[v.size() / 2];
}

/// The per-pixel operation of one fusion step.
enum class FusionOp : int { copy, weighted_pointmap, weighted_spherical, replace, indep_conf };

/// Applies `op` to pixel n of the map (X: 3 floats, C: 1) from the new prediction. Device-callable, shared by every
/// policy.
RAYSLAM_HD inline void fuse_pixel(FusionOp op, float* X, float* C, const float* Xn, float Cn) {
  switch (op) {
    case FusionOp::copy:  // the first prediction as it is, except that a non-finite confidence becomes 0
      for (int k = 0; k < 3; ++k) X[k] = Xn[k];
      *C = std::isfinite(Cn) ? Cn : 0.f;
      break;
    case FusionOp::weighted_pointmap: fuse_weighted_pointmap(X, C, Xn, Cn); break;
    case FusionOp::weighted_spherical: fuse_weighted_spherical(X, C, Xn, Cn); break;
    case FusionOp::replace: fuse_replace(X, C, Xn, Cn); break;
    case FusionOp::indep_conf: fuse_indep_conf(X, C, Xn, Cn); break;
  }
}

namespace detail {
template <class Policy>
void fuse_all(const Policy& policy, FusionOp op, CanonicalMap& map, const PointmapView<const float>& X_new,
              const ImageView<const float, 1>& C_new) {
  const int N = X_new.width * X_new.height;
  if constexpr (exec::is_device_policy<Policy>::value) {
    device_fuse_pixels(policy, op, map.X.data(), map.C.data(), X_new, C_new);  // rayslam/cuda/fusion.cuh
  } else {
    exec::for_each_index(policy, N, [&](std::ptrdiff_t n) {
      fuse_pixel(op, &map.X[3 * std::size_t(n)], &map.C[std::size_t(n)], X_new.at(int(n)), C_new.at(int(n))[0]);
    });
  }
}
}  // namespace detail

namespace detail {
/// track::fuse's bookkeeping, shared with device-resident maps (rayslam/slam/cuda/front_end.cuh): the first call sizes
/// the map and copies, then the mode decides the per-pixel operation (apply(op) runs it over every pixel), the
/// counters and best_score's decision (new_score(): map_score of the new confidences, asked for only by the first
/// call and best_score).
template <class NewScore, class Apply>
void fuse_steps(FusionMode mode, CanonicalMap& map, int W, int H, NewScore&& new_score, Apply&& apply) {
  const int N = W * H;
  if (map.updates == 0) {
    map.width = W;
    map.height = H;
    map.X.resize(std::size_t(3) * N);
    map.C.resize(std::size_t(N));
    apply(FusionOp::copy);
    map.count = 1;
    map.updates = 1;
    map.score = new_score();
    return;
  }
  RAYSLAM_CHECK(map.width == W && map.height == H,
                "fuse: map is " << map.width << "x" << map.height << ", new prediction " << W << "x" << H);
  ++map.updates;
  switch (mode) {
    case FusionMode::weighted_pointmap:
    case FusionMode::weighted_spherical:
      apply(mode == FusionMode::weighted_pointmap ? FusionOp::weighted_pointmap : FusionOp::weighted_spherical);
      ++map.count;
      break;
    case FusionMode::recent:
      apply(FusionOp::replace);
      map.count = 1;
      break;
    case FusionMode::first:
      break;  // frozen after the first prediction
    case FusionMode::best_score: {
      const float s = new_score();
      if (s > map.score) {
        apply(FusionOp::replace);
        map.score = s;
        map.count = 1;
      }
      break;
    }
    case FusionMode::indep_conf:
      apply(FusionOp::indep_conf);
      map.count = 1;
      break;
  }
}
}  // namespace detail

/// Fuses (X_new, C_new), both in the keyframe's frame, into `map`. The first call initialises the map.
template <class Policy>
void fuse(const Policy& policy, FusionMode mode, CanonicalMap& map, const PointmapView<const float>& X_new,
          const ImageView<const float, 1>& C_new, FusionScore score = FusionScore::median) {
  X_new.check("fuse: X_new");
  C_new.check("fuse: C_new", X_new.width, X_new.height);
  detail::fuse_steps(
      mode, map, X_new.width, X_new.height, [&] { return map_score(C_new, score); },
      [&](FusionOp op) { detail::fuse_all(policy, op, map, X_new, C_new); });
}

}  // namespace track
}  // namespace rayslam
