#pragma once
// rayslam-demo's run of the System over the frames and its scores (ATE, RPE, lost runs, the inertial scores), and
// the --out files: a template over the predictor, the residual model and the execution policy, instantiated by the
// policy's translation unit only.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

#include "rayslam/eval/trajectory_error.hpp"
#include "rayslam/io/json.hpp"
#include "rayslam/io/ply.hpp"
#include "rayslam/io/svg_plot.hpp"
#include "rayslam/io/trajectory.hpp"
#include "rayslam/slam/system.hpp"
#include "rayslam/synth/overlap.hpp"
#include "demo_run.hpp"

namespace rayslam_demo {

using lie::SE3d;

template <class Predictor, class Model, class Policy>
Summary run_system(const Options& opt, const synth::Predictor& scene, Predictor& net, const std::vector<io::StampedPose>& gt,
            Model model, Policy policy, const std::string& source, const ImuRun* imu) {
  slam::SystemConfig cfg;
  cfg.width = opt.width;
  cfg.height = opt.height;
  cfg.asynchronous = opt.async;
  cfg.reuse_keyframes = opt.reuse;
  cfg.backend.window = opt.window;
  cfg.max_keyframes = opt.max_keyframes;
  cfg.backend.max_iters = opt.backend_iters;
  if (!opt.reference) slam::use_tracking_departures(cfg);
  if (imu) {
    cfg.inertial.noise = imu->noise;
    cfg.inertial.T_BC = imu->T_BC;
  }
  slam::System<Predictor, Model, Policy> sys(net, cfg, model, policy);
  std::vector<std::array<double, 3>> memory;
  std::vector<std::string> frame_log;  ///< report.json's "frame_log": one object per frame, the reasons included
  for (std::size_t f = 0; f < gt.size(); ++f) {
    const auto r = imu ? sys.process(int(f), gt[f].timestamp, imu->per_frame[f]) : sys.process(int(f), gt[f].timestamp);
    if (!opt.out.empty()) frame_log.push_back(frame_json(int(f), r));
    if (opt.memory_every > 0 && (f % std::size_t(opt.memory_every) == 0 || f + 1 == gt.size())) {
      memory.push_back({double(f), double(sys.num_live_keyframes()), rss_mib()});
      std::fprintf(stderr, "memory: frame %zu, %d keyframes held (%d made), RSS %.1f MiB\n", f,
                   sys.num_live_keyframes(), sys.num_keyframes(), memory.back()[2]);
    }
    if (r.outcome == slam::FrameOutcome::lost || r.outcome == slam::FrameOutcome::relocalized ||
        r.outcome == slam::FrameOutcome::new_keyframe || r.outcome == slam::FrameOutcome::reused_keyframe ||
        f % 20 == 0)
      std::fprintf(stderr, "frame %zu/%zu: %s (keyframe %d, match %.2f, %d iterations%s%s)\n", f, gt.size() - 1,
                   slam::to_string(r.outcome), r.keyframe, r.tracking.match_frac, r.tracking.iterations,
                   r.reason == slam::FrameReason::none ? "" : ", ",
                   r.reason == slam::FrameReason::none ? "" : slam::to_string(r.reason));
  }
  sys.wait_backend();
  const auto st = sys.state();
  const auto frames = sys.frame_poses();

  std::vector<io::StampedPose> est_all, est_kf, gt_kf;
  for (const auto& f : frames)
    if (f.keyframe >= 0) est_all.push_back({f.timestamp, SE3d(f.T_WC.so3(), f.T_WC.translation())});
  for (const auto& k : st.keyframes) {
    est_kf.push_back({k.timestamp, SE3d(k.T_WC.so3(), k.T_WC.translation())});
    gt_kf.push_back(gt[std::size_t(k.frame)]);
  }
  Summary s;
  s.memory = memory;
  s.frames = int(frames.size());
  s.keyframes = int(st.keyframes.size());
  s.culled = st.culled_keyframes;
  s.lost = st.lost_frames;
  s.reloc = st.reloc_count;
  s.loops = st.loop_edges;
  s.backend_runs = st.timings.backend_runs;
  for (std::size_t f = 1; f < gt.size(); ++f) {
    const double d = (gt[f].T_WC.translation() - gt[f - 1].T_WC.translation()).norm();
    s.path += d;
    if (frames[f].keyframe >= 0 && frames[f - 1].keyframe >= 0) s.tracked_path += d;
  }
  {
    std::vector<SE3d> poses;
    std::vector<bool> has_pose;
    std::vector<int> kf_frames;
    for (std::size_t f = 0; f < frames.size(); ++f) poses.push_back(gt[f].T_WC), has_pose.push_back(frames[f].keyframe >= 0);
    for (const auto& k : st.keyframes) kf_frames.push_back(k.frame);
    s.lost_run_log = synth::relocalization_delays(scene, poses, has_pose, kf_frames, kMinRelocOverlap);
    s.lost_runs = int(s.lost_run_log.size());
    for (const auto& lr : s.lost_run_log) {
      s.longest_lost_run = std::max(s.longest_lost_run, lr.end - lr.first);
      if (lr.overlapping >= 0) ++s.overlapping_lost_runs, s.max_reloc_delay = std::max(s.max_reloc_delay, lr.delay);
    }
  }
  // A run lost early has fewer than 3 tracked frames: no alignment, so the errors are null (NaN → JSON null).
  const double nan = std::numeric_limits<double>::quiet_NaN();
  s.ate_all = s.ate_kf = s.rpe_t = s.rpe_r = s.ate_held = nan;
  eval::AteResult ate_all;
  if (est_all.size() >= 3) {
    ate_all = eval::trajectory_ate(gt, est_all, eval::Alignment::sim3);
    s.ate_all = ate_all.error.rmse;
    s.ate_pairs = ate_all.pairs;
    // Lost frames counted: each takes the pose of the latest frame before it that has one (what a system that
    // holds its last estimate would report), under the alignment fitted to the tracked frames.
    double sq = 0;
    Eigen::Vector3d held = frames.front().T_WC.translation();
    for (std::size_t f = 0; f < frames.size(); ++f) {
      if (frames[f].keyframe >= 0) held = frames[f].T_WC.translation();
      sq += (ate_all.alignment.act(held) - gt[f].T_WC.translation()).squaredNorm();
    }
    s.ate_held = std::sqrt(sq / double(frames.size()));
    const auto rpe = eval::trajectory_rpe(gt, est_all, 1, eval::Alignment::sim3);
    s.rpe_t = rpe.translation.rmse;
    s.rpe_r = rpe.rotation.rmse;
  }
  if (est_kf.size() >= 3) s.ate_kf = eval::trajectory_ate(gt, est_kf, eval::Alignment::sim3).error.rmse;
  s.frontend_ms = 1e3 * st.timings.frontend_s / double(std::max(1, st.timings.frames));
  s.backend_ms = st.timings.backend_runs ? 1e3 * st.timings.backend_s / st.timings.backend_runs : 0.0;
  s.predict_ms = 1e3 * st.timings.predict_s / double(std::max(1, st.timings.frames));
  s.non_network_ms = 1e3 * (st.timings.frontend_s + st.timings.backend_s + st.timings.check_s) /
                     double(std::max(1, st.timings.frames));
  s.check_ms = 1e3 * st.timings.check_s / double(std::max(1, st.timings.frames));
  s.status = sys.mode() == slam::Mode::relocalizing ? "lost" : (s.lost > 0 ? "relocalized" : "ok");
  if (imu) {
    s.inertial = score_inertial(sys, *imu, gt, est_all);
    s.inertial_ms = 1e3 * st.timings.inertial_s / double(std::max(1, st.timings.frames));
    std::fprintf(stderr, "inertial: %s (%d alignments, %d chain breaks), visual-inertial from %.1f s: map scale %.4f "
                         "m/unit (error %.2f %% against the map's frames then), gravity error %.3f deg, tilt %.3f deg "
                         "RMS, velocity %.3f m/s RMS, VIO ATE %.4f m (SE(3)) next to the map's %.4f m (Sim(3)), "
                         "scale error of the metric trajectory %.2f %%, %.2f ms per frame\n",
                 s.inertial.mode.c_str(), s.inertial.alignments, s.inertial.chain_breaks, s.inertial.init_after_s,
                 s.inertial.map_scale, 100 * s.inertial.scale_error, s.inertial.gravity_error_deg,
                 s.inertial.tilt_rms_deg, s.inertial.velocity_rms, s.inertial.ate_vio_se3, s.ate_all,
                 100 * s.inertial.vio_scale_error, s.inertial_ms);
  }

  if (!opt.out.empty()) {
    io::write_tum(opt.out + "/frames.tum", est_all);
    io::write_tum(opt.out + "/keyframes.tum", est_kf);
    const auto map = sys.dense_map();
    io::write_ply(opt.out + "/map.ply", map.points, map.rgb, map.conf, io::PlyFormat::binary);
    io::TrajectoryPlot plot;
    plot.title = "rayslam-demo: " + source + " (" + opt.noise + " noise, " + (opt.calibrated ? "calibrated" : "ray") + ")";
    for (std::size_t k = 0; k < ate_all.association.size(); ++k) {
      const auto& pr = ate_all.association[k];
      plot.gt.push_back(gt[std::size_t(pr.first)].T_WC.translation());
      plot.est.push_back(ate_all.alignment.act(est_all[std::size_t(pr.second)].T_WC.translation()));
      plot.time.push_back(gt[std::size_t(pr.first)].timestamp - gt.front().timestamp);
      plot.error.push_back(ate_all.errors[k]);
    }
    if (ate_all.association.empty()) {  // too few tracked frames to align: the ground truth alone
      plot.title += " - lost, no estimate to align";
      for (const auto& p : gt) plot.gt.push_back(p.T_WC.translation()), plot.est.push_back(p.T_WC.translation());
    }
    for (const auto& k : est_kf) plot.keyframes.push_back(ate_all.alignment.act(k.T_WC.translation()));
    io::write_trajectory_svg(opt.out + "/trajectory.svg", plot);
    std::string edges = "[", memory = "[";
    for (std::size_t e = 0; e < st.edges.size(); ++e)
      edges += (e ? ", " : "") + io::JsonObject()
                                     .add("i", st.edges[e].i)
                                     .add("j", st.edges[e].j)
                                     .add("kind", slam::to_string(st.edges[e].kind))
                                     .add("frac_ij", st.edges[e].frac_ij, 6)
                                     .add("frac_ji", st.edges[e].frac_ji, 6)
                                     .str();
    for (std::size_t k = 0; k < s.memory.size(); ++k)
      memory += std::string(k ? ", " : "") + "[" + io::json_number(s.memory[k][0]) + ", " +
                io::json_number(s.memory[k][1]) + ", " + io::json_number(s.memory[k][2], 6) + "]";
    io::JsonObject rep = counts_json(source, s);
    rep
        .add("ate_kf_m", s.ate_kf, 6)
        .add("ate_all_m", s.ate_all, 6)
        .add("rpe_trans_m", s.rpe_t, 6)
        .add("rpe_rot_rad", s.rpe_r, 6)
        .add("ate_held_m", s.ate_held, 6)
        .add("ate_pairs", s.ate_pairs)
        .add("path_length_m", s.path, 6)
        .add("tracked_path_length_m", s.tracked_path, 6)
        .add("map_points", map.size())
        .raw("edges", edges + "]")
        .raw("memory_curve", memory + "]")
        .raw("lost_run_log", lost_runs_json(s.lost_run_log))
        .raw("frame_log", "[\n" + join(frame_log, ",\n") + "\n]")
        .add("status", s.status);
    io::write_file_atomically(opt.out + "/report.json", [&](std::ostream& f) { f << rep.pretty(); });
  }
  return s;
}

/// The run under `policy` with the model the options name (ray + distance, or pixel + log-depth with --calibrated).
template <class Predictor, class Policy>
Summary run_model(const RunInputs& in, Predictor& net, Policy policy) {
  if (in.opt.calibrated) return run_system(in.opt, in.scene, net, in.gt, in.calib, policy, in.source, in.imu);
  return run_system(in.opt, in.scene, net, in.gt, residual::RayDistance<double>{}, policy, in.source, in.imu);
}

}  // namespace rayslam_demo
