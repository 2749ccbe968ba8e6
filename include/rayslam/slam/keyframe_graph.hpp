#pragma once
/// \file keyframe_graph.hpp
/// The keyframe graph's data: keyframes (held through shared_ptr, so that culling never frees a map a
/// caller is still reading), their world poses and ids' bookkeeping, the directed dense edges, the retrieval
/// database, edge release for the windowed backend and keyframe culling (SystemConfig::max_keyframes). Keyframe
/// ids never change: a culled keyframe keeps its slot, pose, frame and timestamp and loses its map. Not thread-safe
/// by itself: SharedKeyframeGraph (shared_keyframe_graph.hpp) holds it behind its lock.
#include <algorithm>
#include <cstdint>
#include <deque>
#include <memory>
#include <utility>
#include <vector>

#include "rayslam/retrieval/retrieval.hpp"
#include "rayslam/slam/config.hpp"
#include "rayslam/slam/keyframe.hpp"
#include "rayslam/slam/keyframe_culling.hpp"
#include "rayslam/solve/dense_backend.hpp"

namespace rayslam {
namespace slam {

struct KeyframeGraph {
  std::vector<std::shared_ptr<Keyframe>> kfs;  ///< nullptr: culled
  std::vector<lie::Sim3d> T_WC;
  std::vector<int> parent;                     ///< the keyframe it was created from (−1: none)
  std::vector<int> frame;
  std::vector<double> timestamp, depth;        ///< depth: Keyframe::median_depth (culling's unit)
  std::deque<solve::DenseEdge> edges;          ///< directed; a deque, so a solver's pointers survive appends
  std::vector<EdgeInfo> edge_info;
  retrieval::AsmkRetrieval retrieval;
  std::vector<char> in_place;                  ///< during an optimisation: the keyframes it reads in place
  int culled = 0, released_edges = 0;

  explicit KeyframeGraph(const retrieval::AsmkParams& p) : retrieval(p) {}

  int size() const { return int(kfs.size()); }
  int live() const { return size() - culled; }

  /// Appends a keyframe with its world pose and parent; returns its id.
  int push(std::shared_ptr<Keyframe> kf, const lie::Sim3d& T, int parent_id) {
    frame.push_back(kf->frame);
    timestamp.push_back(kf->timestamp);
    depth.push_back(kf->median_depth);
    kfs.push_back(std::move(kf));
    T_WC.push_back(T);
    parent.push_back(parent_id);
    return size() - 1;
  }

  std::vector<KeyframeInfo> infos() const {
    std::vector<KeyframeInfo> v;
    for (std::size_t k = 0; k < kfs.size(); ++k) v.push_back({frame[k], timestamp[k], T_WC[k], kfs[k] == nullptr});
    return v;
  }

  /// Keyframe k's backend view; a culled one gets a 1×1 stand-in with zero confidence (it has no edges and is
  /// always fixed, so nothing reads it).
  solve::DenseKeyframe view(int k) const {
    if (const auto& kf = kfs[std::size_t(k)]) return kf->view();
    return culled_view();
  }
  /// The stand-in alone; it reads no shared state, so a snapshot may use it outside the state mutex.
  solve::DenseKeyframe culled_view() const {
    return {{PointmapView<const float>(stub_X_, 1, 1), ImageView<const float, 1>(stub_C_, 1, 1)}};
  }

  /// Whether a running optimisation reads keyframe k's map in place.
  bool read_in_place(int k) const { return std::size_t(k) < in_place.size() && in_place[std::size_t(k)]; }

  void add_edge_pair(const EdgeInfo& info, solve::DenseEdge ij, solve::DenseEdge ji) {
    edge_info.push_back(info);
    edges.push_back(std::move(ij));
    edges.push_back(std::move(ji));
  }

  static void release(solve::DenseEdge& e) {
    std::vector<std::int32_t>().swap(e.idx);
    std::vector<std::uint8_t>().swap(e.valid);
    std::vector<float>().swap(e.q);
    std::vector<float>().swap(e.p_sub);
  }

  /// Windowed backend over n keyframes: an edge whose two keyframes are both older than the window can never be
  /// optimised again (the window only moves forward), so its per-pixel arrays are freed; its EdgeInfo stays.
  void release_inactive_edges(int n, int window) {
    if (window <= 0) return;
    const int oldest_free = n - window;
    for (auto& e : edges) {
      if (e.idx.empty() || e.i >= oldest_free || e.j >= oldest_free) continue;
      release(e);
      ++released_edges;
    }
  }

  /// SystemConfig::max_keyframes: culls the most redundant keyframes (rank_redundant_keyframes) until at most
  /// `max_keyframes` are held. Candidates: held, older than the backend window, not pinned, not `current` (the front
  /// end's), below `below` (keyframes from there on may still have a backend run queued). Preferred: one with no
  /// active edge (none the windowed backend still optimises), so the backend problem does not change; else one
  /// whose edges are not the last anchor of a group of window keyframes (keeps_window_anchored), so it never becomes
  /// singular. When there is none (keyframes still queued for the backend, or every candidate is the last anchor
  /// of some window keyframe) the cap waits for a later run, which comes with the next keyframe. A culled
  /// keyframe's retrieval entry and map are freed and its edges released.
  void cull(int max_keyframes, const solve::DenseBackendParams& backend, int below, int current) {
    if (max_keyframes <= 0) return;
    const int n = size();
    while (live() > max_keyframes) {
      std::vector<bool> held(static_cast<std::size_t>(n), false), cullable(held), fixed(held), idle(held);
      for (int k = 0; k < n; ++k) {
        held[std::size_t(k)] = kfs[std::size_t(k)] != nullptr;
        const bool pinned = std::find(backend.pinned.begin(), backend.pinned.end(), k) != backend.pinned.end();
        fixed[std::size_t(k)] = pinned || k < n - backend.window;
        cullable[std::size_t(k)] = held[std::size_t(k)] && fixed[std::size_t(k)] && !pinned && k < below && k != current;
        idle[std::size_t(k)] = true;
      }
      std::vector<std::pair<int, int>> active;
      for (const auto& e : edges)
        if (!e.idx.empty()) {
          active.emplace_back(e.i, e.j);
          idle[std::size_t(e.i)] = idle[std::size_t(e.j)] = false;
        }
      const std::vector<CullChoice> ranked = rank_redundant_keyframes(T_WC, depth, held, cullable);
      int victim = -1;
      for (const CullChoice& c : ranked)
        if (idle[std::size_t(c.keyframe)]) {
          victim = c.keyframe;
          break;
        }
      for (std::size_t r = 0; victim < 0 && r < ranked.size(); ++r)
        if (keeps_window_anchored(active, fixed, ranked[r].keyframe)) victim = ranked[r].keyframe;
      if (victim < 0) return;
      retrieval.erase(victim);
      kfs[std::size_t(victim)].reset();  // freed here, or when the last holder lets go
      for (auto& e : edges)
        if (e.i == victim || e.j == victim) release(e);
      ++culled;
    }
  }

 private:
  float stub_X_[3] = {0, 0, 1}, stub_C_[1] = {0};
};

}  // namespace slam
}  // namespace rayslam
