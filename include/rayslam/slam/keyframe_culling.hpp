#pragma once
/// \file keyframe_culling.hpp
/// Which keyframe to cull when the system holds more than SystemConfig::max_keyframes: the most redundant one, the
/// one whose view is closest to another live keyframe's. The view distance of keyframe k to keyframe j is
///   d(k, j) = ‖t_k − t_j‖ / (s_k · depth_k) + ∠(R_k, R_j)
/// with T_WC = (t, R, s) and depth_k the median depth of k's canonical pointmap (in k's frame): the baseline in
/// units of k's scene depth (scale-free, as Sim(3) maps are) plus the rotation angle in radians. A keyframe whose
/// nearest neighbour is at d ≈ 0 sees what that neighbour sees.
#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/data/prediction.hpp"
#include "rayslam/lie/sim3.hpp"

namespace rayslam {
namespace slam {

/// Median of ‖X‖ over the pixels with C > 0 (0 when there are none): a keyframe's depth_k, from its first prediction.
inline double median_point_distance(const ImagePrediction& p) {
  std::vector<float> d;
  d.reserve(std::size_t(p.size()));
  for (int n = 0; n < p.size(); ++n)
    if (p.C[std::size_t(n)] > 0) d.push_back(point_at(p.points(), n).norm());
  if (d.empty()) return 0;
  auto mid = d.begin() + std::ptrdiff_t(d.size() / 2);
  std::nth_element(d.begin(), mid, d.end());
  return *mid;
}

/// d(k, j) above; depth_k ≤ 0 or non-finite falls back to 1 (the baseline in map units).
inline double view_distance(const lie::Sim3d& T_k, double depth_k, const lie::Sim3d& T_j) {
  const double unit = std::isfinite(depth_k) && depth_k > 0 ? T_k.scale() * depth_k : 1.0;
  const double baseline = (T_k.translation() - T_j.translation()).norm() / unit;
  return baseline + T_k.quaternion().angularDistance(T_j.quaternion());
}

struct CullChoice {
  int keyframe = -1;   ///< −1: none of the candidates may be culled
  int neighbour = -1;  ///< the live keyframe closest to it
  double distance = std::numeric_limits<double>::infinity();
};

/// The keyframes with cullable[k], each with its nearest other live keyframe, most redundant (smallest distance)
/// first, ties by id. Every vector has one entry per keyframe id.
inline std::vector<CullChoice> rank_redundant_keyframes(const std::vector<lie::Sim3d>& T_WC,
                                                        const std::vector<double>& depth, const std::vector<bool>& live,
                                                        const std::vector<bool>& cullable) {
  const std::size_t n = T_WC.size();
  RAYSLAM_CHECK(depth.size() == n && live.size() == n && cullable.size() == n,
                "rank_redundant_keyframes: " << n << " poses, " << depth.size() << " depths, " << live.size()
                                             << " live flags, " << cullable.size() << " cullable flags");
  std::vector<CullChoice> out;
  for (std::size_t k = 0; k < n; ++k) {
    if (!cullable[k] || !live[k]) continue;
    CullChoice c;
    c.keyframe = int(k);
    for (std::size_t j = 0; j < n; ++j) {
      if (j == k || !live[j]) continue;
      const double d = view_distance(T_WC[k], depth[k], T_WC[j]);
      if (d < c.distance) {  // NaN (non-finite poses) never wins
        c.distance = d;
        c.neighbour = int(j);
      }
    }
    if (c.neighbour >= 0) out.push_back(c);
  }
  std::stable_sort(out.begin(), out.end(), [](const CullChoice& a, const CullChoice& b) { return a.distance < b.distance; });
  return out;
}

/// The most redundant of rank_redundant_keyframes (keyframe −1 when there is none).
inline CullChoice choose_redundant_keyframe(const std::vector<lie::Sim3d>& T_WC, const std::vector<double>& depth,
                                            const std::vector<bool>& live, const std::vector<bool>& cullable) {
  const auto r = rank_redundant_keyframes(T_WC, depth, live, cullable);
  return r.empty() ? CullChoice{} : r.front();
}

/// Whether dropping `victim`'s edges keeps the backend problem as well-posed as it was: a group of free keyframes
/// joined by active edges is determined only when one of its edges reaches a fixed keyframe (else it floats with a
/// 7-DoF gauge freedom and the system is singular). True when every free keyframe that was so anchored stays so.
/// `edges`: the active (i, j) pairs; `fixed`: per keyframe id.
inline bool keeps_window_anchored(const std::vector<std::pair<int, int>>& edges, const std::vector<bool>& fixed,
                                  int victim) {
  const int n = int(fixed.size());
  auto anchored = [&](int skip) {
    std::vector<int> root(static_cast<std::size_t>(n));
    for (int k = 0; k < n; ++k) root[std::size_t(k)] = k;
    auto find = [&](int k) {
      while (root[std::size_t(k)] != k) k = root[std::size_t(k)] = root[std::size_t(root[std::size_t(k)])];
      return k;
    };
    for (const auto& e : edges)
      if (e.first != skip && e.second != skip && !fixed[std::size_t(e.first)] && !fixed[std::size_t(e.second)])
        root[std::size_t(find(e.first))] = find(e.second);
    std::vector<bool> a(static_cast<std::size_t>(n), false);
    for (const auto& e : edges) {
      if (e.first == skip || e.second == skip) continue;
      const bool fi = fixed[std::size_t(e.first)], fj = fixed[std::size_t(e.second)];
      if (fi != fj) a[std::size_t(find(fi ? e.second : e.first))] = true;
    }
    std::vector<bool> out(static_cast<std::size_t>(n), false);
    for (int k = 0; k < n; ++k) out[std::size_t(k)] = !fixed[std::size_t(k)] && a[std::size_t(find(k))];
    return out;
  };
  const auto before = anchored(-1), after = anchored(victim);
  for (int k = 0; k < n; ++k)
    if (before[std::size_t(k)] && !after[std::size_t(k)]) return false;
  return true;
}

}  // namespace slam
}  // namespace rayslam
