#pragma once
/// \file system.hpp
/// The SLAM system (reference §3, §5, §6): per frame predict with the current keyframe, match, track, fuse, test for
/// a keyframe; on a new keyframe add the consecutive edge and the retrieval candidates' edges, then run the dense
/// backend over all keyframes. Tracking loss → relocalisation against retrieved keyframes with the stricter edge
/// threshold, then tracking resumes from the relocalised keyframe.
///
/// System<Predictor, Model, Policy, Loss>:
///  * Predictor (the network, the caller's): `ImagePrediction mono(int frame)` (the image decoded against itself, in
///    its own frame) and `PairPrediction pair(int i, int j)` (frames i and j, both in frame i); under exec::Cuda,
///    pair() may return cuda::DevicePairPrediction instead (the network's outputs in device memory, read in place:
///    rayslam/slam/cuda/prediction.cuh). Every prediction is cfg.width × cfg.height and is checked
///    (ImagePrediction::check, check_prediction) before use;
///  * Model: a residual model of residual/models.hpp (its camera model inside: RayDistance = generic central rays,
///    PixelLogDepth = calibrated pinhole); Policy: exec::Seq, exec::Par or a device policy (exec::Cuda,
///    cuda_host::Policy); Loss: a robust loss (Huber 1.345).
///
/// Every frame's pose is kept relative to its keyframe (T_WC = T_WC_kf · T_kf_f), so backend corrections carry over
/// to all frames. Lost frames have no pose. By default keyframes carry no cap; memory grows with keyframes (their
/// canonical map, ≈ 16 bytes per pixel) and edges (≈ 17 bytes per pixel per direction); cfg.backend.window bounds
/// the backend cost, and cfg.max_keyframes (with the window) bounds the memory by culling redundant keyframes.
/// Keyframe ids stay stable under culling: a culled keyframe keeps its slot and pose, without its map.
///
/// System is the mode state machine (initialising → tracking ⇄ relocalising) over four collaborators, each in its
/// own header: the front end (front_end.hpp: match, track, fuse against the current keyframe), the edge builder
/// (edges.hpp), the keyframe graph with its lock (shared_keyframe_graph.hpp, which also states the lock order) and the
/// backend with its worker thread (backend.hpp). The predictor is called through TimedPredictor
/// (timed_predictor.hpp), and every stage is timed by a ScopedTimer (scoped_timer.hpp).
#include <algorithm>
#include <cmath>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "rayslam/exec/policy.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/slam/backend.hpp"
#include "rayslam/slam/config.hpp"
#include "rayslam/slam/dense_map.hpp"
#include "rayslam/slam/edges.hpp"
#include "rayslam/slam/front_end.hpp"
#include "rayslam/slam/inertial_tracker.hpp"
#include "rayslam/slam/keyframe.hpp"
#include "rayslam/slam/shared_keyframe_graph.hpp"
#include "rayslam/slam/scoped_timer.hpp"
#include "rayslam/slam/timed_predictor.hpp"

namespace rayslam {
namespace slam {

template <class Predictor, class Model, class Policy = exec::Seq, class Loss = robust::Huber<double>>
class System {
  static_assert(is_predictor<Predictor>::value,
                "slam::System: Predictor needs mono(frame) -> ImagePrediction and pair(i, j) -> {ii, ji} "
                "(slam/prediction.hpp)");
  static_assert(residual::is_dense_model<Model>::value,
                "slam::System: Model must be a dense residual model (residual/models.hpp)");
  static_assert(robust::is_loss<Loss>::value, "slam::System: Loss must be a robust loss (robust/loss.hpp)");

 public:
  System(Predictor& predictor, SystemConfig cfg = {}, Model model = {}, Policy policy = {}, Loss loss = {})
      : cfg_(checked_config(std::move(cfg))), model_(model), policy_(policy), loss_(loss),
        pred_(predictor, cfg_.width, cfg_.height, timings_), fe_(front_end_for<Policy>::make(policy_)),
        g_(cfg_.retrieval), reloc_edges_(policy_, cfg_), backend_(pred_, g_, timings_, cfg_, model_, policy_, loss_) {}
  System(const System&) = delete;
  System& operator=(const System&) = delete;

  /// Processes the caller's frame `frame` (an id the predictor understands) taken at `timestamp`.
  FrameResult process(int frame, double timestamp) {
    if (inertial_.active()) return process(frame, timestamp, {});
    return process_visual(frame, timestamp);
  }

  /// The same with the IMU readings taken since the previous frame (up to `timestamp`; SystemConfig::inertial
  /// describes the IMU). Once readings have come, frame timestamps must increase, and every frame's result carries
  /// its inertial estimate (FrameResult::inertial: metric pose in the gravity-aligned world, velocity, biases) once
  /// the inertial state is initialised (slam/inertial_tracker.hpp). An empty `imu` before any readings is the
  /// vision-only process(frame, timestamp). Throws rayslam::Error, changing nothing, for a timestamp that does not
  /// follow the previous frame's or an unusable SystemConfig::inertial; bad readings are dropped and counted
  /// (inertial_state()).
  FrameResult process(int frame, double timestamp, const std::vector<inertial::ImuSample<double>>& imu) {
    if (imu.empty() && !inertial_.active()) return process_visual(frame, timestamp);
    backend_.rethrow();
    inertial_.check_frame(timestamp);
    inertial_.add_samples(imu);
    FrameResult r = process_visual(frame, timestamp);
    ScopedTimer timer(timings_, &Timings::inertial_s);
    r.inertial = inertial_.on_frame(frame, timestamp, r, [&](int k) { return g_.pose(k); });
    return r;
  }

  /// The inertial state: mode, the recovered scale and gravity, the smoother's window, counters (mode off
  /// without IMU readings).
  InertialState inertial_state() const { return inertial_.state(); }

  /// Every frame processed since the first IMU readings, with its inertial estimate at the time it was processed.
  const std::vector<InertialFramePose>& inertial_frames() const { return inertial_.frames(); }

 private:
  FrameResult process_visual(int frame, double timestamp) {
    backend_.rethrow();
    RAYSLAM_CHECK(std::isfinite(timestamp), "System::process: timestamp of frame " << frame << " is not finite");
    FrameResult r;
    {
      ScopedTimer front(timings_, &Timings::frontend_s);
      if (mode_ == Mode::initializing) r = initialize(frame, timestamp, front);
      else if (mode_ == Mode::tracking) r = track_frame(frame, timestamp, front);
      else r = relocalize(frame, timestamp, front);
    }
    timings_.count(&Timings::frames);
    return r;
  }

 public:
  /// Asynchronous mode: blocks until the backend has processed every queued keyframe. Synchronous: no-op.
  void wait_backend() { backend_.wait_idle(); }

  Mode mode() const { return mode_; }
  const SystemConfig& config() const { return cfg_; }
  /// Keyframes ever made (ids 0 … n−1), culled ones included.
  int num_keyframes() const { return g_.size(); }
  /// Keyframes held now (num_keyframes() less the culled ones).
  int num_live_keyframes() const { return g_.live(); }

  std::vector<KeyframeInfo> keyframes() const { return g_.infos(); }

  /// Every processed frame, in order, with its current world pose (lost frames: keyframe = −1, identity pose).
  std::vector<FramePose> frame_poses() const { return g_.frame_poses(); }

  /// Keyframe canonical pointmaps in the world frame, pixels with C/N > conf_threshold (default: the config's).
  DenseMap dense_map(float conf_threshold = -1.f) const {
    return g_.dense_map(conf_threshold < 0 ? cfg_.map_conf_threshold : conf_threshold);
  }

  /// Colour for keyframe k's map export: H·W·3 values in [0, 1] (e.g. the keyframe's image).
  void set_keyframe_colour(int k, std::vector<float> rgb) { g_.set_colour(k, std::move(rgb), cfg_.width, cfg_.height); }

  /// Marginal covariances of keyframe poses (7×7, [τ, ω, σ], left perturbation of T_WC) from the backend's H at the
  /// current poses; pinned keyframes get zero.
  std::vector<Eigen::Matrix<double, 7, 7>> keyframe_covariances(const std::vector<int>& which) {
    return backend_.covariances(which);
  }

  SystemState state() const {
    SystemState s;
    s.mode = mode_;
    g_.report(s);
    s.timings = timings_.get();
    s.backend_pending = backend_.pending();
    return s;
  }

 private:
  using Pair = typename TimedPredictor<Predictor>::Pair;
  using Image = typename TimedPredictor<Predictor>::Image;

  retrieval::FeatureSet features_of(int frame, const ImagePrediction& p) const {
    return cfg_.features ? cfg_.features(frame, p) : descriptor_features(p, cfg_.feature_stride, cfg_.max_features);
  }

  std::shared_ptr<Keyframe> make_keyframe(int frame, double ts, const ImagePrediction& p) const {
    auto k = std::make_shared<Keyframe>();
    k->frame = frame;
    k->timestamp = ts;
    k->median_depth = median_point_distance(p);
    // A resident front end uploads the keyframe's map itself when it adopts it: a device round trip here buys nothing.
    if constexpr (front_end_for<Policy>::resident) track::fuse(exec::seq, cfg_.fusion, k->map, p.points(), p.conf());
    else track::fuse(policy_, cfg_.fusion, k->map, p.points(), p.conf());
    k->refresh_conf();
    return k;
  }

  /// Runs a backend task; a synchronous run is not the front end's time.
  void schedule(BackendTask t, ScopedTimer& front) {
    const ScopedTimer::Pause paused(&front);
    backend_.schedule(std::move(t));
  }

  FrameResult initialize(int frame, double ts, ScopedTimer& front) {
    const ImagePrediction mono = pred_.mono(frame, &front);
    const int k = g_.start(make_keyframe(frame, ts, mono), features_of(frame, mono));
    T_kf_last_ = lie::Sim3d();
    mode_ = Mode::tracking;
    FrameResult r;
    r.outcome = FrameOutcome::initialized;
    r.keyframe = k;
    return r;
  }

  /// Keyframe reuse (SystemConfig::reuse_keyframes): tracks the frame against the best retrieved older keyframes
  /// from the pose the current estimate predicts; on a good track switches to that keyframe and fills r. `Xff` is
  /// the frame's own prediction, T_WF the frame's current world pose.
  bool try_reuse_keyframe(int frame, double ts, const Image& Xff, const lie::Sim3d& T_WF, FrameResult& r,
                          ScopedTimer& front) {
    const int cur = g_.current();
    const auto cands = g_.query(features_of(frame, host_of(Xff)), cfg_.retrieval_k + 1, cfg_.retrieval_min_score);
    int tried = 0;
    for (const auto& c : cands) {
      if (c.id == cur || tried >= cfg_.reuse_candidates) continue;
      const std::shared_ptr<Keyframe> held = g_.keyframe(c.id);
      if (!held) continue;  // culled since the query (asynchronous backend)
      ++tried;
      Keyframe& ckf = *held;
      const lie::Sim3d T0 = g_.pose(c.id).inverse() * T_WF;
      const Pair p = pred_.pair(frame, ckf.frame, &front);
      const track::TrackResult tr = fe_.track(cfg_, model_, loss_, p.ii, p.ji, ckf, keyframe_conf(ckf), T0, false);
      // A good track: converged (a reuse that ran out of iterations would fuse a wrong pose into an old keyframe's
      // map for good) and covering the view; and a keyframe still held and not read in place by a running
      // optimisation (asynchronous backend).
      if (tr.status != Status::ok || tr.iterations >= cfg_.tracking.max_iters ||
          tr.needs_new_keyframe(cfg_.keyframe_threshold) || !g_.switch_to(c.id, frame, ts, tr.T_kf, r.T_WC))
        continue;
      fe_.fuse(cfg_, ckf, p.ji, tr.T_kf);
      T_kf_last_ = tr.T_kf;
      fe_.keep_matches_as_init();
      r.tracking = tr;
      r.outcome = FrameOutcome::reused_keyframe;
      r.keyframe = c.id;
      return true;
    }
    return false;
  }

  FrameResult track_frame(int frame, double ts, ScopedTimer& front) {
    const int cur = g_.current();
    const std::shared_ptr<Keyframe> held = g_.keyframe(cur);  // the current keyframe is never culled
    Keyframe& kf = *held;
    const Pair p = pred_.pair(frame, kf.frame, &front);
    FrameResult r;
    r.tracking = fe_.track(cfg_, model_, loss_, p.ii, p.ji, kf, kf.conf_avg, T_kf_last_, true);
    const track::TrackResult tr = r.tracking;
    if (tr.status != Status::ok || tr.match_frac < cfg_.tracking.min_match_frac) {
      mode_ = Mode::relocalizing;
      lost_from_ = cur;
      fe_.drop_matches_init();
      g_.record_lost(frame, ts);
      r.outcome = FrameOutcome::lost;
      const bool few = tr.status == Status::too_few_matches || tr.match_frac < cfg_.tracking.min_match_frac;
      r.reason = few ? FrameReason::low_match_frac : FrameReason::track_failed;
      return r;
    }
    T_kf_last_ = tr.T_kf;
    fe_.fuse(cfg_, kf, p.ji, tr.T_kf);
    fe_.keep_matches_as_init();
    r.outcome = FrameOutcome::tracked;
    r.keyframe = cur;
    if (!tr.needs_new_keyframe(cfg_.keyframe_threshold)) {
      r.T_WC = g_.record_tracked(frame, ts, cur, tr.T_kf);
      return r;
    }
    r.reason = tr.kf_match_frac < cfg_.keyframe_threshold ? FrameReason::low_kf_match_frac
                                                          : FrameReason::low_unique_frac;
    if (cfg_.reuse_keyframes) {
      if (try_reuse_keyframe(frame, ts, p.ii, g_.pose(cur) * tr.T_kf, r, front)) return r;
    }
    const ImagePrediction& ii = host_of(p.ii);  // a device prediction comes to the host once, here
    auto nk = make_keyframe(frame, ts, ii);
    retrieval::FeatureSet feats = features_of(frame, ii);
    const int k = g_.add_tracked_keyframe(std::move(nk), tr.T_kf, r.T_WC);
    T_kf_last_ = lie::Sim3d();
    fe_.drop_matches_init();
    r.outcome = FrameOutcome::new_keyframe;
    r.keyframe = k;
    schedule({k, cur, std::move(feats), false}, front);
    return r;
  }

  /// The keyframes a relocalisation tries: the retrieved ones, then (reloc_last_keyframe) the one tracking was lost
  /// from when retrieval did not return it.
  std::vector<RelocAttempt> reloc_candidates(const retrieval::FeatureSet& feats) const {
    std::vector<RelocAttempt> v;
    for (const auto& c : g_.query(feats, cfg_.retrieval_k, cfg_.retrieval_min_score)) {
      RelocAttempt a;
      a.keyframe = c.id;
      a.score = c.score;
      v.push_back(a);
    }
    const bool listed = std::any_of(v.begin(), v.end(), [&](const RelocAttempt& a) { return a.keyframe == lost_from_; });
    if (cfg_.reloc_last_keyframe && lost_from_ >= 0 && !listed) {
      RelocAttempt a;
      a.keyframe = lost_from_;
      a.retrieved = false;
      v.push_back(a);
    }
    return v;
  }

  FrameResult relocalize(int frame, double ts, ScopedTimer& front) {
    FrameResult r;
    const ImagePrediction mono = pred_.mono(frame, &front);
    const retrieval::FeatureSet feats = features_of(frame, mono);
    r.reloc = reloc_candidates(feats);
    auto nk = make_keyframe(frame, ts, mono);
    const int n_new = g_.next_id();
    const bool by_tracking = cfg_.reloc_accept_tracked;
    std::vector<EdgePair> accepted;
    track::TrackResult best_track;
    best_track.status = Status::too_few_matches;
    bool failed = false;  // reloc_strict: a candidate failed
    for (RelocAttempt& a : r.reloc) {
      if (failed && cfg_.reloc_strict && !by_tracking) break;  // the rest stay not_tried
      const std::shared_ptr<Keyframe> held = g_.keyframe(a.keyframe);
      if (!held) {  // culled since the query (asynchronous backend)
        a.verdict = RelocVerdict::culled;
        continue;
      }
      Keyframe& ckf = *held;
      const Pair p1 = pred_.pair(ckf.frame, frame, &front);  // edge (ck ← new)
      const Pair p2 = pred_.pair(frame, ckf.frame, &front);  // edge (new ← ck)
      EdgePair e = reloc_edges_.build_edge_pair(a.keyframe, n_new, EdgeKind::reloc, p1, p2);
      a.frac_kf = e.info.frac_ij;
      a.frac_frame = e.info.frac_ji;
      const bool edge_ok = e.accepted;  // edge_threshold(cfg_, EdgeKind::reloc) over both directions
      // Tracking: every candidate when it decides, else the first accepted one for the pose (reloc_track_pose).
      if (by_tracking || (edge_ok && accepted.empty() && cfg_.reloc_track_pose)) {
        const lie::Sim3d T0 = cfg_.reloc_last_keyframe && a.keyframe == lost_from_ ? T_kf_last_ : lie::Sim3d();
        a.tracking = fe_.track(cfg_, model_, loss_, p2.ii, p2.ji, ckf, keyframe_conf(ckf), T0, false);
        a.tracked = true;
      }
      const bool track_ok = !by_tracking || (a.tracking.status == Status::ok &&
                                             a.tracking.iterations < cfg_.tracking.max_iters &&
                                             a.tracking.match_frac >= cfg_.tracking.min_match_frac);
      if (!edge_ok || !track_ok) {
        a.verdict = !edge_ok ? RelocVerdict::edge_below_threshold : RelocVerdict::track_failed;
        failed = true;
        continue;
      }
      a.verdict = RelocVerdict::accepted;
      e.accepted = true;
      // The pose source goes first: the first accepted one, or under reloc_accept_tracked the best tracked one.
      const bool better = by_tracking && !accepted.empty() && a.tracking.match_frac > best_track.match_frac;
      if (accepted.empty() || better) {
        if (a.tracked) best_track = a.tracking;
        accepted.insert(accepted.begin(), std::move(e));
      } else {
        accepted.push_back(std::move(e));
      }
    }
    if (failed && cfg_.reloc_strict && !by_tracking) {
      for (RelocAttempt& a : r.reloc)
        if (a.verdict == RelocVerdict::accepted) a.verdict = RelocVerdict::rejected_with_batch;
      accepted.clear();
    }
    // The pose source must still be held (asynchronous backend).
    const int anchor = accepted.empty() ? -1 : accepted.front().info.i;
    const lie::Sim3d* T_rel = best_track.status == Status::ok ? &best_track.T_kf : nullptr;
    if (anchor < 0 ||
        !g_.add_relocalized_keyframe(std::move(nk), n_new, anchor, T_rel, feats, std::move(accepted), r.T_WC)) {
      g_.record_lost(frame, ts);
      r.outcome = FrameOutcome::lost;
      r.reason = r.reloc.empty() ? FrameReason::no_candidates : FrameReason::candidates_rejected;
      return r;
    }
    T_kf_last_ = lie::Sim3d();
    lost_from_ = -1;
    fe_.drop_matches_init();
    mode_ = Mode::tracking;
    r.outcome = FrameOutcome::relocalized;
    r.reason = FrameReason::relocalized;
    r.keyframe = n_new;
    r.tracking = best_track;
    schedule({n_new, -1, {}, true}, front);
    return r;
  }

  // Declaration order is construction order: the backend, last, starts its worker once everything it uses exists
  // and, destroyed first, joins it before any of that goes.
  SystemConfig cfg_;
  Model model_;
  Policy policy_;
  Loss loss_;
  TimingsLog timings_;
  TimedPredictor<Predictor> pred_;
  typename front_end_for<Policy>::type fe_;  ///< match, track, fuse (the front end's thread)

  // The front end's thread only.
  Mode mode_ = Mode::initializing;
  lie::Sim3d T_kf_last_;  ///< the last tracked T_kf_f (while lost: the one before the loss)
  int lost_from_ = -1;    ///< while lost: the keyframe tracking was lost from
  InertialTracker inertial_{cfg_.inertial};  ///< with IMU readings

  SharedKeyframeGraph g_;            ///< shared with the backend, behind its own lock
  EdgeBuilder<Policy> reloc_edges_;  ///< relocalisation's edges (the front end's thread)
  Backend<Predictor, Model, Policy, Loss> backend_;
};

}  // namespace slam
}  // namespace rayslam
