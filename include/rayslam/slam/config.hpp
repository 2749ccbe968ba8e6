#pragma once
/// \file config.hpp
/// The SLAM system's configuration (one struct, the reference defaults of §1) and its reported types.
#include <functional>
#include <string>
#include <vector>

#include "rayslam/retrieval/kmeans.hpp"
#include "rayslam/retrieval/retrieval.hpp"
#include "rayslam/lie/sim3.hpp"
#include "rayslam/match/projective.hpp"
#include "rayslam/slam/inertial_config.hpp"
#include "rayslam/slam/prediction.hpp"
#include "rayslam/solve/dense_backend.hpp"
#include "rayslam/track/fusion.hpp"
#include "rayslam/track/tracker.hpp"

namespace rayslam {
namespace slam {

struct SystemConfig {
  int width = 512, height = 384;  ///< prediction size every call must return

  match::MatchParams matching;    ///< §2
  track::TrackParams tracking;    ///< §3; tracking.min_match_frac (0.05) is the tracking-loss threshold
  double keyframe_threshold = 0.333;  ///< new keyframe when min(kf match fraction, unique fraction) falls below
  track::FusionMode fusion = track::FusionMode::weighted_pointmap;
  bool subpixel = true;           ///< sub-pixel measurement points in tracking and backend (beyond the reference)

  /// §5: 10 GN iterations per insertion, Q_conf 1.5, first keyframe pinned; no cost pass after the last step (the
  /// System does not read final_cost).
  solve::DenseBackendParams backend = [] {
    solve::DenseBackendParams p;
    p.final_cost_at_result = false;
    return p;
  }();
  double edge_min_match_frac = 0.1;   ///< an edge is kept when both directions reach this fraction (consecutive: always)

  int retrieval_k = 3;                ///< §6
  double retrieval_min_score = 5e-3;
  retrieval::AsmkParams retrieval;
  /// Retrieval features of a keyframe; default: its descriptors D at a `feature_stride` grid, the `max_features`
  /// with the highest Q (the analogue of the encoder tokens ASMK uses in the reference: 16×16 patches at 512×384).
  /// feature_stride 0 = automatic: width / 32 (16 at 512 wide), at least 1, so small images keep a 32-column grid.
  std::function<retrieval::FeatureSet(int frame, const ImagePrediction&)> features;
  int feature_stride = 0, max_features = 300;

  double reloc_min_match_frac = 0.3;  ///< §6: relocalisation edge acceptance
  bool reloc_strict = true;           ///< every candidate edge must pass
  /// Beyond the reference: the relocalised keyframe's initial pose is tracked against the best candidate (the
  /// reference copies the candidate's pose and leaves the rest to the backend). Falls back to the copy on failure.
  bool reloc_track_pose = true;
  /// Beyond the reference (off there): relocalisation also tries the keyframe tracking was lost from, tracked from
  /// the last relative pose, whether or not retrieval returns it. A camera that just lost track is most likely still
  /// near it, and retrieval scores of a view that only partly overlaps can fall below retrieval_min_score.
  bool reloc_last_keyframe = false;
  /// Beyond the reference (off there): each candidate is judged as tracking judges a frame — the frame is tracked
  /// against it (status ok, converged within tracking.max_iters) and both directions of its relocalisation edge reach
  /// tracking.min_match_frac — instead of by reloc_min_match_frac over both directions with reloc_strict. The
  /// candidates that pass are kept, the others dropped, so relocalisation succeeds whenever the view overlaps a
  /// keyframe enough for tracking. The pose source is the passing candidate with the highest tracked match fraction.
  bool reloc_accept_tracked = false;

  /// Beyond the reference: keyframe reuse on revisits. When the keyframe criterion fires, the frame is first tracked
  /// against the best retrieved older keyframe (up to `reuse_candidates`, retrieval score ≥ retrieval_min_score);
  /// if that track is good (status ok, converged within tracking.max_iters, and the criterion no longer fires), the system switches to that keyframe
  /// instead of creating one. On a trajectory that keeps revisiting the same place the keyframe count — and so the
  /// memory — then stops growing. Off by default (the reference always creates the keyframe).
  bool reuse_keyframes = false;
  int reuse_candidates = 2;
  /// Beyond the reference: a cap on the keyframes held (0 = none, the reference). When a backend run leaves more
  /// than this many, the most redundant keyframe outside the backend window is culled (slam/keyframe_culling.hpp:
  /// the one closest in view to another keyframe; never a pinned one, the front end's current one, one whose
  /// backend run is still to come, or the last anchor of the window; preferably one the window no longer reaches
  /// at all): its canonical map, features and retrieval entry are freed and its edges dropped; its pose stays
  /// (fixed, as every keyframe outside the window) so the frames expressed in it keep theirs. Needs the windowed
  /// backend (backend.window > 0) and max_keyframes ≥ window + pinned + 2. Memory is then bounded by the cap (plus
  /// one pose record per frame, the trajectory itself); the cap can be exceeded for a backend run or two only where
  /// no keyframe may go yet (KeyframeGraph::cull).
  int max_keyframes = 0;

  float map_conf_threshold = 1.5f;    ///< dense map export: average confidence C/N above this
  /// Asynchronous mode: the backend (edge construction and optimisation) runs on its own thread and the front end
  /// never waits for it; the predictor is then called from two threads and must be thread-safe. Off = synchronous
  /// and deterministic (the reference's eval configs, single_thread = True).
  bool asynchronous = false;
  /// The IMU, used once System::process receives its readings (slam/inertial_config.hpp).
  InertialConfig inertial;
};

/// The departures from the reference that keep large scenes tracked and bring a lost camera back (README, "Tracking
/// and relocalisation"): a range-relative occlusion test in matching (dist_thresh_rel 0.05), relocalisation that
/// also tries the keyframe tracking was lost from, and candidates judged as tracking judges a frame. rayslam-demo
/// uses them unless --reference.
inline SystemConfig& use_tracking_departures(SystemConfig& cfg) {
  cfg.matching.dist_thresh_rel = 0.05f;
  cfg.reloc_last_keyframe = true;
  cfg.reloc_accept_tracked = true;
  return cfg;
}

enum class Mode { initializing, tracking, relocalizing };
inline const char* to_string(Mode m) {
  switch (m) {
    case Mode::initializing: return "initializing";
    case Mode::tracking: return "tracking";
    case Mode::relocalizing: return "relocalizing";
  }
  return "?";
}

enum class FrameOutcome { initialized, tracked, new_keyframe, lost, relocalized, reused_keyframe };
inline const char* to_string(FrameOutcome o) {
  switch (o) {
    case FrameOutcome::initialized: return "initialized";
    case FrameOutcome::tracked: return "tracked";
    case FrameOutcome::new_keyframe: return "new_keyframe";
    case FrameOutcome::lost: return "lost";
    case FrameOutcome::relocalized: return "relocalized";
    case FrameOutcome::reused_keyframe: return "reused_keyframe";
  }
  return "?";
}

enum class EdgeKind { consecutive, loop, reloc };
inline const char* to_string(EdgeKind k) {
  switch (k) {
    case EdgeKind::consecutive: return "consecutive";
    case EdgeKind::loop: return "loop";
    case EdgeKind::reloc: return "reloc";
  }
  return "?";
}

/// Why System::process did what it did with a frame.
enum class FrameReason {
  none,                 ///< initialised, or tracked with the keyframe criterion not met
  low_kf_match_frac,    ///< keyframe made or reused: tracking.kf_match_frac < keyframe_threshold
  low_unique_frac,      ///< keyframe made or reused: tracking.unique_frac < keyframe_threshold (kf_match_frac is not)
  track_failed,         ///< lost: the tracker failed otherwise (tracking.status says how: singular, …)
  low_match_frac,       ///< lost: tracking.match_frac < tracking.min_match_frac (status too_few_matches)
  no_candidates,        ///< still lost: no keyframe to try (none retrieved above retrieval_min_score)
  candidates_rejected,  ///< still lost: every candidate was rejected (FrameResult::reloc says why)
  relocalized           ///< relocalised against FrameResult::reloc's accepted candidates
};
inline const char* to_string(FrameReason r) {
  switch (r) {
    case FrameReason::none: return "none";
    case FrameReason::low_kf_match_frac: return "low_kf_match_frac";
    case FrameReason::low_unique_frac: return "low_unique_frac";
    case FrameReason::track_failed: return "track_failed";
    case FrameReason::low_match_frac: return "low_match_frac";
    case FrameReason::no_candidates: return "no_candidates";
    case FrameReason::candidates_rejected: return "candidates_rejected";
    case FrameReason::relocalized: return "relocalized";
  }
  return "?";
}

/// What a relocalisation made of one candidate keyframe.
enum class RelocVerdict {
  accepted,
  edge_below_threshold,  ///< a direction of the edge fell below its threshold (reloc_min_match_frac, or
                         ///< tracking.min_match_frac under reloc_accept_tracked)
  track_failed,          ///< reloc_accept_tracked: tracking against it failed or did not converge
  rejected_with_batch,   ///< passed, but reloc_strict rejected the batch for another candidate's failure
  culled,                ///< culled since the query (asynchronous backend): not tried
  not_tried              ///< reloc_strict: an earlier candidate had already failed
};
inline const char* to_string(RelocVerdict v) {
  switch (v) {
    case RelocVerdict::accepted: return "accepted";
    case RelocVerdict::edge_below_threshold: return "edge_below_threshold";
    case RelocVerdict::track_failed: return "track_failed";
    case RelocVerdict::rejected_with_batch: return "rejected_with_batch";
    case RelocVerdict::culled: return "culled";
    case RelocVerdict::not_tried: return "not_tried";
  }
  return "?";
}

/// One candidate of a relocalisation attempt.
struct RelocAttempt {
  int keyframe = -1;
  bool retrieved = true;            ///< from retrieval (false: reloc_last_keyframe's keyframe)
  double score = 0;                 ///< its retrieval score (0 when not retrieved)
  double frac_kf = 0, frac_frame = 0;  ///< the edge's match fractions: the frame's pixels in it, its pixels in the frame
  bool tracked = false;             ///< tracking was run against it (`tracking` holds the result)
  track::TrackResult tracking;
  RelocVerdict verdict = RelocVerdict::not_tried;
};

struct FrameResult {
  FrameOutcome outcome = FrameOutcome::lost;
  FrameReason reason = FrameReason::none;
  int keyframe = -1;            ///< the keyframe the frame is expressed in (−1: lost)
  lie::Sim3d T_WC;              ///< the frame's pose at the time it was processed
  track::TrackResult tracking;  ///< the tracker's result (when tracked; when relocalised, against the pose source)
  std::vector<RelocAttempt> reloc;  ///< relocalising: every candidate considered, in the order tried
  InertialFrame inertial;           ///< with IMU readings: the frame's metric, gravity-aligned state
};

/// An undirected keyframe edge (both directed edges exist in the backend).
struct EdgeInfo {
  int i = 0, j = 0;
  EdgeKind kind = EdgeKind::consecutive;
  double frac_ij = 0, frac_ji = 0;  ///< match fractions (j's pixels in i, i's pixels in j)
};

/// One processed frame; its pose is kept relative to its keyframe (T_WC = T_WC_kf · T_kf_f).
struct FramePose {
  int frame = 0;
  double timestamp = 0;
  int keyframe = -1;  ///< −1: lost
  lie::Sim3d T_kf;    ///< T_kf_f
  lie::Sim3d T_WC;    ///< filled by System::frame_poses()
};

struct KeyframeInfo {
  int frame = 0;
  double timestamp = 0;
  lie::Sim3d T_WC;
  bool culled = false;  ///< culled under SystemConfig::max_keyframes: its pose stays, its map is gone
};

struct Timings {
  double predict_s = 0;   ///< inside the predictor (the "network")
  double frontend_s = 0;  ///< matching, tracking, fusion, keyframe test, relocalisation matching
  double backend_s = 0;   ///< edge matching and global optimisation
  double check_s = 0;     ///< checking every prediction before use (ImagePrediction::check, check_prediction)
  double inertial_s = 0;  ///< with IMU readings: preintegration, initialisation and the smoother
  int frames = 0, backend_runs = 0;
};

/// A copy of the system's state for inspection.
struct SystemState {
  Mode mode = Mode::initializing;
  int frames = 0, lost_frames = 0, reloc_count = 0, loop_edges = 0;
  int live_keyframes = 0, culled_keyframes = 0;
  std::vector<KeyframeInfo> keyframes;  ///< every keyframe ever made, culled ones included (flagged)
  std::vector<EdgeInfo> edges;
  Timings timings;
  solve::DenseBackendResult last_backend;  ///< the latest backend run's result (status, iterations, costs, log)
  int backend_pending = 0;  ///< asynchronous mode: keyframes queued for the backend
};

/// cfg with its defaults resolved (feature_stride 0: width / 32), or rayslam::Error naming what cannot be used.
inline SystemConfig checked_config(SystemConfig cfg) {
  check_image_size(cfg.width, cfg.height, "System");
  RAYSLAM_CHECK(cfg.retrieval_k >= 0 && cfg.feature_stride >= 0 && cfg.max_features >= 0,
                "System: retrieval_k, feature_stride and max_features must be non-negative");
  if (cfg.feature_stride == 0) cfg.feature_stride = std::max(1, cfg.width / 32);
  RAYSLAM_CHECK(cfg.max_keyframes >= 0, "System: max_keyframes " << cfg.max_keyframes << " is negative");
  if (cfg.max_keyframes > 0) {
    RAYSLAM_CHECK(cfg.backend.window > 0, "System: max_keyframes needs the windowed backend (backend.window > 0): "
                                          "the full backend would optimise culled keyframes");
    const int least = cfg.backend.window + int(cfg.backend.pinned.size()) + 2;
    RAYSLAM_CHECK(cfg.max_keyframes >= least, "System: max_keyframes " << cfg.max_keyframes << " is below window + "
                                                                       "pinned + 2 = " << least);
  }
  return cfg;
}

}  // namespace slam
}  // namespace rayslam
