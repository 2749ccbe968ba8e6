// rayslam-demo's summary of a run and the JSON it writes: the counts of the JSON line and report.json, the per-frame
// log with its reasons, and the lost runs with their ground-truth relocalisation delays.
#pragma once

#include <array>
#include <fstream>
#include <string>
#include <vector>

#include "demo_imu.hpp"
#include "rayslam/io/json.hpp"
#include "rayslam/slam/config.hpp"
#include "rayslam/synth/overlap.hpp"

namespace rayslam_demo {
using namespace rayslam;

/// Resident set size in MiB (Linux /proc; 0 elsewhere).
inline double rss_mib() {
  std::ifstream f("/proc/self/status");
  std::string key;
  while (f >> key) {
    if (key == "VmRSS:") {
      double kb = 0;
      f >> kb;
      return kb / 1024.0;
    }
    std::getline(f, key);
  }
  return 0.0;
}

struct Summary {
  int frames = 0, keyframes = 0, culled = 0, lost = 0, reloc = 0, loops = 0, backend_runs = 0;
  double ate_kf = 0, ate_all = 0, path = 0, frontend_ms = 0, backend_ms = 0, predict_ms = 0, rpe_t = 0, rpe_r = 0;
  double non_network_ms = 0;  ///< front end + backend + prediction checks per frame (the predictor's time left out)
  double check_ms = 0;        ///< checking the predictions, per frame
  double upload_ms = 0;       ///< --policy cuda: the synthetic predictions' upload per frame (part of predict_ms)
  double ate_held = 0;        ///< ATE over every frame, a lost frame holding the last pose before it (see run())
  double tracked_path = 0;    ///< ground-truth path between consecutive frames that both have a pose
  int ate_pairs = 0, lost_runs = 0, longest_lost_run = 0;
  /// Lost runs whose view came to overlap a keyframe made before the loss (≥ the demo's kMinRelocOverlap of the view, ground
  /// truth), and the most frames any of them took from that frame to a pose again.
  int overlapping_lost_runs = 0, max_reloc_delay = 0;
  std::vector<synth::LostRun> lost_run_log;
  std::string status;
  std::vector<std::array<double, 3>> memory;  ///< (frame, keyframes held, RSS MiB)
  InertialSummary inertial;                   ///< --imu
  double inertial_ms = 0;                     ///< --imu: the inertial collaborator's time per frame
};

/// The counts that open both the JSON line and report.json.
inline io::JsonObject counts_json(const std::string& source, const Summary& s) {
  io::JsonObject j;
  j.add("trajectory", source)
        .add("frames", s.frames)
        .add("keyframes", s.keyframes)
        .add("culled_keyframes", s.culled)
        .add("lost_frames", s.lost)
        .add("tracked_fraction", s.frames ? double(s.frames - s.lost) / s.frames : 0.0, 6)
        .add("lost_runs", s.lost_runs)
        .add("longest_lost_run", s.longest_lost_run)
        .add("overlapping_lost_runs", s.overlapping_lost_runs)
        .add("max_reloc_delay", s.max_reloc_delay)
        .add("reloc_count", s.reloc)
        .add("loop_edges", s.loops);
  return j;
}

inline std::string join(const std::vector<std::string>& v, const char* sep) {
  std::string out;
  for (std::size_t k = 0; k < v.size(); ++k) out += (k ? sep : "") + v[k];
  return out;
}

/// One frame of report.json's frame_log: the outcome and its reason, the tracker's numbers, and when relocalising
/// every candidate with its retrieval score, edge fractions, track and verdict.
inline std::string frame_json(int f, const slam::FrameResult& r) {
  io::JsonObject j;
  j.add("frame", f).add("outcome", slam::to_string(r.outcome)).add("reason", slam::to_string(r.reason));
  j.add("keyframe", r.keyframe);
  const auto track = [](const track::TrackResult& t) {
    return io::JsonObject()
        .add("status", to_string(t.status))
        .add("match_frac", t.match_frac, 4)
        .add("kf_match_frac", t.kf_match_frac, 4)
        .add("unique_frac", t.unique_frac, 4)
        .add("iterations", t.iterations)
        .add("initial_cost", t.initial_cost, 6)
        .add("cost", t.cost, 6)
        .str();
  };
  if (r.outcome != slam::FrameOutcome::initialized && (r.reloc.empty() || r.outcome == slam::FrameOutcome::relocalized))
    j.raw("tracking", track(r.tracking));
  if (!r.reloc.empty()) {
    std::vector<std::string> c;
    for (const auto& a : r.reloc) {
      io::JsonObject o;
      o.add("keyframe", a.keyframe).add("retrieved", a.retrieved).add("score", a.score, 6);
      o.add("frac_kf", a.frac_kf, 4).add("frac_frame", a.frac_frame, 4);
      if (a.tracked) o.raw("tracking", track(a.tracking));
      o.add("verdict", slam::to_string(a.verdict));
      c.push_back(o.str());
    }
    j.raw("reloc", "[" + join(c, ", ") + "]");
  }
  return j.str();
}

/// report.json's lost_run_log: each run of lost frames [first, end), the first frame whose view overlapped an earlier
/// keyframe (−1: none), the frames from it to a pose again, and the best overlap seen.
inline std::string lost_runs_json(const std::vector<synth::LostRun>& runs) {
  std::vector<std::string> v;
  for (const auto& r : runs)
    v.push_back(io::JsonObject()
                    .add("first", r.first)
                    .add("end", r.end)
                    .add("overlapping", r.overlapping)
                    .add("delay", r.delay)
                    .add("best_overlap", r.best_overlap, 4)
                    .str());
  return "[" + join(v, ", ") + "]";
}

}  // namespace rayslam_demo
