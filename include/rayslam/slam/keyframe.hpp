#pragma once
/// \file keyframe.hpp
/// Keyframes of the SLAM system (canonical pointmap, pose, retrieval features) and the directed dense edge built
/// from one pair prediction.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <mutex>
#include <numeric>
#include <utility>
#include <vector>

#include "rayslam/core/uid.hpp"
#include "rayslam/data/dense_matches.hpp"
#include "rayslam/retrieval/kmeans.hpp"
#include "rayslam/match/match.hpp"
#include "rayslam/slam/config.hpp"
#include "rayslam/slam/prediction.hpp"
#include "rayslam/solve/dense_backend.hpp"
#include "rayslam/track/fusion.hpp"

namespace rayslam {
namespace slam {

struct Keyframe;

/// A keyframe's map.X, map.C and conf_avg newer than its host copy, held elsewhere (the CUDA front end keeps the
/// map it fuses on the device and hands one of these to the keyframe instead of copying 4 MB back every frame).
class NewerMap {
 public:
  virtual ~NewerMap() = default;
  /// Writes the newer map.X, map.C and conf_avg into kf (sized by kf.map.width/height, whose counters are always
  /// current on the host); the caller holds kf.map_mutex. On failure it throws and stays the newer copy.
  virtual void copy_to_host(Keyframe& kf) = 0;
};

struct Keyframe {
  std::uint64_t uid = next_uid();  ///< process-wide unique (core/uid.hpp), for device copies of the map
  /// Bumped by every change of map/conf_avg after creation: with uid, says whether a device copy is current.
  /// A caller editing the map on the host: lock map_mutex, sync_host(), edit, then bump it.
  std::uint64_t map_version = 0;
  int frame = 0;
  double timestamp = 0;
  track::CanonicalMap map;     ///< canonical pointmap in the keyframe's frame (fused while it is the current one)
  std::vector<float> conf_avg;  ///< C/N, refreshed with the map
  std::vector<float> rgb;       ///< optional colour (H·W·3 in [0, 1]) for the map export
  double median_depth = 0;      ///< median ‖X‖ of the first prediction's confident points (keyframe culling's unit)
  /// Guards map/conf_avg/newer while the keyframe is the front end's current one (asynchronous mode).
  mutable std::mutex map_mutex;
  /// Set while map.X, map.C and conf_avg lag behind a copy held elsewhere (map.width/height and the fusion
  /// counters never lag); sync_host() brings them up to date. Readers of the host map call it first.
  std::shared_ptr<NewerMap> newer;

  /// With map_mutex held: makes map.X, map.C and conf_avg current (a no-op unless `newer` is set).
  void sync_host() {
    if (!newer) return;
    newer->copy_to_host(*this);
    newer.reset();
  }
  /// sync_host() under map_mutex.
  void sync_host_locked() {
    std::lock_guard<std::mutex> lk(map_mutex);
    sync_host();
  }

  void refresh_conf() {
    conf_avg.resize(std::size_t(map.width) * std::size_t(map.height));
    for (std::size_t n = 0; n < conf_avg.size(); ++n) conf_avg[n] = map.average_conf(int(n));
  }
  solve::DenseKeyframe view() const {
    return {PointmapView<const float>(map.X.data(), map.width, map.height),
            ImageView<const float, 1>(conf_avg.data(), map.width, map.height), uid, map_version};
  }
};

/// Median of ‖X‖ over the pixels with C > 0 (0 when there are none).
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

/// Default retrieval features: descriptors at the centre of every stride×stride cell, the `max_features` with the
/// highest descriptor confidence Q (ties by pixel order), re-normalised.
inline retrieval::FeatureSet descriptor_features(const ImagePrediction& p, int stride, int max_features) {
  struct Cand {
    float q;
    int n;
  };
  std::vector<Cand> c;
  for (int v = stride / 2; v < p.height; v += stride)
    for (int u = stride / 2; u < p.width; u += stride) {
      const int n = v * p.width + u;
      if (p.Q[std::size_t(n)] > 0 && p.C[std::size_t(n)] > 0) c.push_back({p.Q[std::size_t(n)], n});
    }
  std::stable_sort(c.begin(), c.end(), [](const Cand& a, const Cand& b) { return a.q > b.q; });
  if (int(c.size()) > max_features) c.resize(std::size_t(max_features));
  retrieval::FeatureSet f;
  f.dim = ImagePrediction::desc_dim;
  for (const Cand& k : c) {
    const float* d = p.D.data() + std::size_t(ImagePrediction::desc_dim) * std::size_t(k.n);
    float s = 0;
    for (int i = 0; i < f.dim; ++i) s += d[i] * d[i];
    if (!(s > 0)) continue;
    const float inv = 1.f / std::sqrt(s);
    for (int i = 0; i < f.dim; ++i) f.data.push_back(d[i] * inv);
  }
  return f;
}

/// The directed edge (i ← j) from the pair prediction (i, j): for each pixel of j its match in i, q = √(Q_i[idx]·Q_j)
/// and the match fraction mean(valid ∧ q > Q_conf) (§5, add_factors).
struct DirectedEdge {
  solve::DenseEdge edge;
  double frac = 0;
};

template <class Policy>
DirectedEdge match_pair(const Policy& policy, const SystemConfig& cfg, const PairPrediction& p, int i, int j,
                        match::MatchWorkspace& ws) {
  const int N = p.ii.size();
  DirectedEdge d;
  d.edge.uid = next_uid();
  d.edge.i = i;
  d.edge.j = j;
  d.edge.idx.resize(std::size_t(N));
  d.edge.valid.resize(std::size_t(N));
  d.edge.q.resize(std::size_t(N));
  std::vector<float> psub(2 * std::size_t(N));
  match::match_into(policy, cfg.matching, p.ii.points(), p.ji.points(), p.ii.desc(), p.ji.desc(), nullptr,
                    d.edge.idx.data(), d.edge.valid.data(), psub.data(), ws);
  int good = 0;
  for (int n = 0; n < N; ++n) {
    d.edge.q[std::size_t(n)] = match_confidence(p.ii.Q[std::size_t(d.edge.idx[std::size_t(n)])], p.ji.Q[std::size_t(n)]);
    good += d.edge.valid[std::size_t(n)] && d.edge.q[std::size_t(n)] > cfg.backend.Q_conf;
  }
  if (cfg.subpixel) d.edge.p_sub = std::move(psub);
  d.frac = N > 0 ? double(good) / N : 0.0;
  return d;
}

/// Several directed edges: pairs[k] gives the edge (ij[k].first ← ij[k].second). Host predictions are matched one
/// by one (match_pair); device pair predictions under exec::Cuda get an overload that matches them all in one
/// batched launch (rayslam/cuda/prediction.cuh).
template <class Policy, class Pair>
std::vector<DirectedEdge> match_pairs(const Policy& policy, const SystemConfig& cfg, const std::vector<const Pair*>& pairs,
                                      const std::vector<std::pair<int, int>>& ij, match::MatchWorkspace& ws) {
  RAYSLAM_CHECK(pairs.size() == ij.size(), "match_pairs: " << pairs.size() << " pairs, " << ij.size() << " edges");
  std::vector<DirectedEdge> out;
  out.reserve(pairs.size());
  for (std::size_t k = 0; k < pairs.size(); ++k)
    out.push_back(match_pair(policy, cfg, *pairs[k], ij[k].first, ij[k].second, ws));
  return out;
}

}  // namespace slam
}  // namespace rayslam
