#pragma once
/// \file shared_keyframe_graph.hpp
/// The SLAM state the front end and the backend share: the keyframe graph (keyframe_graph.hpp: keyframes, poses,
/// edges, retrieval), the frame records and the front end's current keyframe, behind one lock. Each member function
/// is one compound step under that lock, so no caller ever holds it.
///
/// Lock order of the System (each lock is only taken with those before it held, never the reverse):
///   1. this graph's lock;
///   2. a keyframe's map_mutex (the front end fuses under it; the backend syncs a device map under it);
///   3. the TimingsLog's lock (scoped_timer.hpp) and the TaskWorker's queue lock, each taken alone.
/// Keyframes are handed out as shared_ptr: culling never frees a map a caller still reads.
#include <memory>
#include <mutex>
#include <utility>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/slam/config.hpp"
#include "rayslam/slam/dense_map.hpp"
#include "rayslam/slam/edges.hpp"
#include "rayslam/slam/keyframe.hpp"
#include "rayslam/slam/keyframe_graph.hpp"

namespace rayslam {
namespace slam {

class SharedKeyframeGraph {
 public:
  explicit SharedKeyframeGraph(const retrieval::AsmkParams& p) : s_(p) {}

  // ---- reading ---------------------------------------------------------------------------------------------------

  /// Keyframes ever made (ids 0 … n−1, culled ones included) and those held now.
  int size() const { return locked([](const KeyframeGraph& s) { return s.size(); }); }
  int live() const { return locked([](const KeyframeGraph& s) { return s.live(); }); }
  std::vector<KeyframeInfo> infos() const { return locked([](const KeyframeGraph& s) { return s.infos(); }); }
  /// Keyframe k, held for the caller (nullptr when culled).
  std::shared_ptr<Keyframe> keyframe(int k) const {
    return locked([&](const KeyframeGraph& s) {
      check_id(s, k);
      return s.kfs[std::size_t(k)];
    });
  }
  lie::Sim3d pose(int k) const {
    return locked([&](const KeyframeGraph& s) {
      check_id(s, k);
      return s.T_WC[std::size_t(k)];
    });
  }
  /// The front end's current keyframe (−1 before the first).
  int current() const { return locked([&](const KeyframeGraph&) { return current_; }); }

  /// Every processed frame with its current world pose (lost frames: keyframe −1, identity pose).
  std::vector<FramePose> frame_poses() const {
    return locked([&](const KeyframeGraph& s) {
      std::vector<FramePose> v = records_;
      for (auto& f : v)
        if (f.keyframe >= 0) f.T_WC = s.T_WC[std::size_t(f.keyframe)] * f.T_kf;
      return v;
    });
  }

  /// Fills the graph's part of a SystemState.
  void report(SystemState& st) const {
    locked([&](const KeyframeGraph& s) {
      st.frames = int(records_.size());
      st.lost_frames = lost_;
      st.reloc_count = relocalizations_;
      st.keyframes = s.infos();
      st.culled_keyframes = s.culled;
      st.live_keyframes = s.live();
      st.edges = s.edge_info;
      st.loop_edges = 0;
      for (const auto& e : s.edge_info) st.loop_edges += e.kind == EdgeKind::loop;
      st.last_backend = last_backend_;
    });
  }

  /// f(k, keyframe, T_WC) for every held keyframe, under the lock (f may take the keyframe's map_mutex).
  template <class F>
  void for_each_held(F&& f) const {
    locked([&](const KeyframeGraph& s) {
      for (std::size_t k = 0; k < s.kfs.size(); ++k)
        if (s.kfs[k]) f(int(k), *s.kfs[k], s.T_WC[k]);
    });
  }

  /// The world points of every held keyframe's map with C/N > conf_threshold (slam/dense_map.hpp).
  DenseMap dense_map(float conf_threshold) const {
    DenseMap m;
    for_each_held([&](int k, Keyframe& kf, const lie::Sim3d& T_WC) {
      std::lock_guard<std::mutex> lk(kf.map_mutex);
      kf.sync_host();
      append_keyframe_points(m, k, kf.map, kf.conf_avg, kf.rgb, T_WC, conf_threshold);
    });
    return m;
  }

  /// Sets keyframe k's colour (H·W·3 values in [0, 1]) for the map export.
  void set_colour(int k, std::vector<float> rgb, int width, int height) const {
    RAYSLAM_CHECK(k >= 0 && k < size(), "set_keyframe_colour: keyframe " << k << " out of range");
    const std::shared_ptr<Keyframe> kf = keyframe(k);
    RAYSLAM_CHECK(kf, "set_keyframe_colour: keyframe " << k << " was culled (max_keyframes)");
    RAYSLAM_CHECK(rgb.size() == 3 * std::size_t(width) * std::size_t(height),
                  "set_keyframe_colour: " << rgb.size() << " values for " << width << "x" << height << "x3");
    std::lock_guard<std::mutex> lk(kf->map_mutex);
    kf->rgb = std::move(rgb);
  }

  /// f(views, edges, T_WC) over every keyframe (host maps synced) and every active edge, under the lock.
  template <class F>
  auto with_backend_problem(F&& f) const {
    return locked([&](const KeyframeGraph& s) {
      std::vector<solve::DenseKeyframe> views;
      for (int k = 0; k < s.size(); ++k) {
        if (const auto& kf = s.kfs[std::size_t(k)]) kf->sync_host_locked();
        views.push_back(s.view(k));
      }
      std::vector<const solve::DenseEdge*> edges;
      for (const auto& e : s.edges)
        if (!e.idx.empty()) edges.push_back(&e);
      return f(views, edges, s.T_WC);
    });
  }

  /// Retrieval candidates for f (the k best with score ≥ min_score).
  std::vector<retrieval::RetrievalCandidate> query(const retrieval::FeatureSet& f, int k, double min_score) const {
    return locked([&](const KeyframeGraph& s) { return s.retrieval.query(f, k, min_score); });
  }

  // ---- the front end ---------------------------------------------------------------------------------------------

  /// The first keyframe, at the origin; it becomes the current one. Returns its id.
  int start(std::shared_ptr<Keyframe> kf, const retrieval::FeatureSet& f) {
    return locked([&](KeyframeGraph& s) {
      const int frame = kf->frame;
      const double ts = kf->timestamp;
      const int k = s.push(std::move(kf), lie::Sim3d(), -1);
      s.retrieval.insert(k, f);
      records_.push_back({frame, ts, k, lie::Sim3d(), {}});
      current_ = k;
      return k;
    });
  }

  /// Records a frame tracked against keyframe kf at T_kf_f; returns its world pose.
  lie::Sim3d record_tracked(int frame, double ts, int kf, const lie::Sim3d& T_kf) {
    return locked([&](KeyframeGraph& s) {
      records_.push_back({frame, ts, kf, T_kf, {}});
      return s.T_WC[std::size_t(kf)] * T_kf;
    });
  }

  void record_lost(int frame, double ts) {
    locked([&](KeyframeGraph&) {
      records_.push_back({frame, ts, -1, lie::Sim3d(), {}});
      ++lost_;
    });
  }

  /// Keyframe reuse: makes k the current keyframe and records the frame at T_kf in it, unless k was culled or a
  /// running optimisation reads it in place (the front end would fuse into it under the solver). Writes the frame's
  /// world pose to T_WC.
  bool switch_to(int k, int frame, double ts, const lie::Sim3d& T_kf, lie::Sim3d& T_WC) {
    return locked([&](KeyframeGraph& s) {
      check_id(s, k);
      if (!s.kfs[std::size_t(k)] || s.read_in_place(k)) return false;
      current_ = k;
      records_.push_back({frame, ts, k, T_kf, {}});
      T_WC = s.T_WC[std::size_t(k)] * T_kf;
      return true;
    });
  }

  /// A keyframe made from a frame tracked at T_kf in the current keyframe (its parent); it becomes the current one.
  /// Writes its world pose to T_WC and returns its id.
  int add_tracked_keyframe(std::shared_ptr<Keyframe> kf, const lie::Sim3d& T_kf, lie::Sim3d& T_WC) {
    return locked([&](KeyframeGraph& s) {
      const int frame = kf->frame;
      const double ts = kf->timestamp;
      T_WC = s.T_WC[std::size_t(current_)] * T_kf;
      const int k = s.push(std::move(kf), T_WC, current_);
      records_.push_back({frame, ts, k, lie::Sim3d(), {}});
      current_ = k;
      return k;
    });
  }

  /// The id the next keyframe will get.
  int next_id() const { return size(); }

  /// A relocalised keyframe with id `expected` (next_id() when its edges were built), posed at anchor's pose
  /// (times T_rel, when given), with its retrieval features and the accepted edge pairs whose partner is still
  /// held. Returns false (nothing changed) when the anchor was culled meanwhile.
  bool add_relocalized_keyframe(std::shared_ptr<Keyframe> kf, int expected, int anchor, const lie::Sim3d* T_rel,
                                const retrieval::FeatureSet& f, std::vector<EdgePair> edges, lie::Sim3d& T_WC) {
    return locked([&](KeyframeGraph& s) {
      check_id(s, anchor);
      if (!s.kfs[std::size_t(anchor)]) return false;
      const int frame = kf->frame;
      const double ts = kf->timestamp;
      RAYSLAM_CHECK(s.size() == expected, "System: keyframes were added behind the front end");
      T_WC = s.T_WC[std::size_t(anchor)];
      if (T_rel) T_WC = T_WC * *T_rel;
      s.push(std::move(kf), T_WC, -1);
      s.retrieval.insert(expected, f);
      for (EdgePair& e : edges) add_if_held(s, std::move(e));
      records_.push_back({frame, ts, expected, lie::Sim3d(), {}});
      ++relocalizations_;
      current_ = expected;
      return true;
    });
  }

  // ---- the backend -----------------------------------------------------------------------------------------------

  /// Retrieval candidates for keyframe id's features, then id's entry (its own query never finds it).
  std::vector<retrieval::RetrievalCandidate> query_then_insert(int id, const retrieval::FeatureSet& f, int k,
                                                               double min_score) {
    return locked([&](KeyframeGraph& s) {
      auto c = s.retrieval.query(f, k, min_score);
      s.retrieval.insert(id, f);
      return c;
    });
  }

  /// Adds both directed edges unless one of their keyframes was culled meanwhile; returns whether it did.
  bool add_edge_pair(EdgePair e) {
    return locked([&](KeyframeGraph& s) { return add_if_held(s, std::move(e)); });
  }

  /// What one backend run reads: every keyframe (held), the poses, the active edges and the front end's current
  /// keyframe. While it lives, every keyframe but the current one is read in place (switch_to refuses them).
  class Snapshot {
   public:
    std::vector<std::shared_ptr<Keyframe>> kfs;
    std::vector<lie::Sim3d> T_WC;
    std::vector<const solve::DenseEdge*> edges;  ///< the store's deque keeps them in place while edges are added
    int current = -1;

    explicit Snapshot(SharedKeyframeGraph& g) : g_(&g) {}
    Snapshot(Snapshot&& o) noexcept
        : kfs(std::move(o.kfs)), T_WC(std::move(o.T_WC)), edges(std::move(o.edges)), current(o.current), g_(o.g_) {
      o.g_ = nullptr;
    }
    Snapshot(const Snapshot&) = delete;
    Snapshot& operator=(const Snapshot&) = delete;
    Snapshot& operator=(Snapshot&&) = delete;
    ~Snapshot() {
      if (g_) g_->locked([](KeyframeGraph& s) { s.in_place.clear(); });
    }

   private:
    SharedKeyframeGraph* g_;
  };

  Snapshot snapshot() {
    Snapshot r(*this);
    locked([&](KeyframeGraph& s) {
      r.kfs = s.kfs;
      r.T_WC = s.T_WC;
      for (const auto& e : s.edges)
        if (!e.idx.empty()) r.edges.push_back(&e);  // released edges (outside the window for good) are skipped
      r.current = current_;
      s.in_place.assign(s.kfs.size(), 1);
      if (current_ >= 0) s.in_place[std::size_t(current_)] = 0;
    });
    return r;
  }

  /// The stand-in view of a culled keyframe (it reads no shared state: usable without the lock).
  solve::DenseKeyframe culled_view() const { return s_.culled_view(); }

  /// Writes a backend run's poses back (T: the snapshot's keyframes, optimised from T_before), frees the edges the
  /// window has left for good, and carries the correction over to keyframes made meanwhile (placed from their
  /// parent's old pose).
  void apply(const std::vector<lie::Sim3d>& T_before, const std::vector<lie::Sim3d>& T,
             const solve::DenseBackendResult& result, int window) {
    locked([&](KeyframeGraph& s) {
      last_backend_ = result;
      s.release_inactive_edges(int(T.size()), window);
      const std::size_t n = T.size();
      for (std::size_t k = 0; k < n; ++k) s.T_WC[k] = T[k];
      for (std::size_t k = n; k < s.T_WC.size(); ++k) {
        const int p = s.parent[k];
        if (p >= 0 && std::size_t(p) < n)
          s.T_WC[k] = T[std::size_t(p)] * T_before[std::size_t(p)].inverse() * s.T_WC[k];
      }
    });
  }

  /// KeyframeGraph::cull with the current keyframe kept.
  void cull(int max_keyframes, const solve::DenseBackendParams& backend, int below) {
    locked([&](KeyframeGraph& s) { s.cull(max_keyframes, backend, below, current_); });
  }

 private:
  template <class F>
  auto locked(F&& f) const -> decltype(f(std::declval<const KeyframeGraph&>())) {
    std::lock_guard<std::mutex> l(m_);
    return f(s_);
  }
  template <class F>
  auto locked(F&& f) -> decltype(f(std::declval<KeyframeGraph&>())) {
    std::lock_guard<std::mutex> l(m_);
    return f(s_);
  }
  static void check_id(const KeyframeGraph& s, int k) {
    RAYSLAM_CHECK(k >= 0 && k < s.size(), "SharedKeyframeGraph: keyframe " << k << " is not one of the " << s.size());
  }
  static bool add_if_held(KeyframeGraph& s, EdgePair e) {
    check_id(s, e.info.i);
    check_id(s, e.info.j);
    if (!s.kfs[std::size_t(e.info.i)] || !s.kfs[std::size_t(e.info.j)]) return false;
    s.add_edge_pair(e.info, std::move(e.ij), std::move(e.ji));
    return true;
  }

  mutable std::mutex m_;
  KeyframeGraph s_;
  std::vector<FramePose> records_;
  int current_ = -1, lost_ = 0, relocalizations_ = 0;
  solve::DenseBackendResult last_backend_;
};

}  // namespace slam
}  // namespace rayslam
