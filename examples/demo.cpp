// rayslam-demo — the whole SLAM system on a synthetic scene placed around a real camera trajectory.
//
// A furnished room is built around the trajectory's camera positions; the MASt3R-like predictor (synth/) plays the
// network. slam::System runs the reference pipeline per frame — match, track (ray + distance, or pixel + log-depth
// with --calibrated; Huber), fuse, keyframe test; on each keyframe the consecutive and retrieval (ASMK) edges and the
// dense Gauss–Newton backend; relocalisation after a tracking loss. The estimate is scored against the trajectory
// with TUM's protocol (Sim(3)-aligned ATE of keyframes and of every frame).
//
// rayslam-demo [--trajectory FILE] [--format auto|tum|euroc|kitti|index] [--frames N] [--stride K] [--calibrated]
//              [--noise none|default|heavy] [--camera pinhole|fisheye] [--policy seq|par|cuda] [--seed S]
//              [--width W --height H] [--window K] [--backend-iters N] [--async] [--reuse-keyframes]
//              [--max-keyframes N] [--host-predictions] [--reference] [--imu [--map-units U]] [--out DIR]
// (--backend-iters 0 keeps the edges but skips the optimisation: the front end alone, for comparison;
//  --memory-every N samples the resident set size every N frames into report.json's memory_curve and stderr;
//  --max-keyframes N caps the keyframes held, culling redundant ones, and needs --window;
//  --policy cuda hands System the predictions in device memory, as a GPU network would (cuda::UploadingPredictor:
//  the upload counts as predictor time and is reported as upload_ms_per_frame); --host-predictions makes System
//  take host predictions and upload them itself instead; --reference runs MASt3R-SLAM's configuration as it is, without
//  the three departures the demo makes by default: the range-relative occlusion test (matching.dist_thresh_rel 0.05)
//  and relocalisation that also tries the keyframe it was lost from and accepts a candidate as tracking would
//  (reloc_last_keyframe, reloc_accept_tracked); --imu makes it visual–inertial (demo_imu.hpp): the trajectory's
//  poses are the IMU body's, the camera sits at EuRoC's extrinsics, ADIS16448 readings at 200 Hz come with each
//  frame and the network predicts in units of 1/U metres (--map-units, 0.5 by default with --imu); the default
//  trajectory is then EuRoC MH_01 at 150 frames of stride 4, and the JSON adds the inertial scores.)
// Progress on stderr; the last line of stdout is one JSON object, in every outcome (status "error" and the message
// when the run could not be made). `--trajectory synthetic:circuit` drives laps of a 1 m circle instead of a file
// (long runs), `synthetic:loop` a slow quarter turn; without --trajectory the TUM fr1_xyz ground truth of
// ../shared/data is used, or synthetic:loop where that folder is absent. A --trajectory file that cannot be read is an
// error, never replaced. With --out DIR (created if missing, checked writable before the run) it writes
// DIR/keyframes.tum, DIR/frames.tum, DIR/map.ply, DIR/report.json and DIR/trajectory.svg, each atomically.
// Exit codes: 0 every frame tracked or relocalised; 1 bad arguments or input, or an output that could not be
// written; 2 the run ended lost (status "lost": the outputs are written, the ATE is null when fewer than 3 frames
// were tracked).
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "rayslam/eval/trajectory_error.hpp"
#include "rayslam/io/command_line.hpp"
#include "rayslam/io/json.hpp"
#include "rayslam/io/ply.hpp"
#include "rayslam/io/svg_plot.hpp"
#include "rayslam/io/trajectory.hpp"
#include "rayslam/residual/models.hpp"
#include "rayslam/slam/system.hpp"
#include "rayslam/synth/network.hpp"
#include "rayslam/synth/overlap.hpp"
#include "demo_imu.hpp"
#include "demo_report.hpp"
#ifdef RAYSLAM_DEMO_CUDA
#include "rayslam/cuda.cuh"  // this build compiles the demo as CUDA: --policy cuda is available
#endif

using namespace rayslam;
using lie::SE3d;
using lie::Sim3d;
using namespace rayslam_demo;

namespace {

struct Options {
  std::string trajectory;  ///< empty: the default (fr1_xyz, or synthetic:loop without ../shared/data)
  std::string format = "auto", noise = "default", camera = "pinhole", policy = "par", out;
  int frames = 0, stride = 0;  ///< 0: the default (80 at stride 10; --imu: 150 at stride 4)
  int width = 512, height = 384, window = 0, backend_iters = 10, memory_every = 0;
  int max_keyframes = 0;
  bool calibrated = false, async = false, reuse = false, host_predictions = false, reference = false, imu = false;
  double map_units = 0;  ///< 0: the default (1; --imu: 0.5)
  unsigned seed = 1;
};

const char* kUsage =
    "rayslam-demo [--trajectory FILE|synthetic:circuit|synthetic:loop] [--format auto|tum|euroc|kitti|index] "
    "[--frames N] [--stride K] [--calibrated] [--noise none|default|heavy] [--camera pinhole|fisheye] "
    "[--policy seq|par|cuda] [--seed S] [--width W --height H] [--window K] [--backend-iters N] [--memory-every N] "
    "[--async] [--reuse-keyframes] [--max-keyframes N] [--host-predictions] [--reference] [--imu] [--map-units U] "
    "[--out DIR]\n";

/// A lost frame whose view shares this fraction with an earlier keyframe's (ground truth) could be relocalised: the
/// tracker holds frames at true overlaps down to about 0.45 (KITTI at stride 10).
constexpr double kMinRelocOverlap = 0.5;

/// The most trajectory poses a run may read through (frames × stride).
constexpr long long kMaxFramesTimesStride = 100000000;

/// Parses the options; false when --help printed the usage.
bool parse(int argc, char** argv, Options& o) {
  io::CommandLine cl("rayslam-demo", kUsage);
  cl.text("--trajectory", &o.trajectory)
      .choice("--format", &o.format, {"auto", "tum", "euroc", "kitti", "index"})
      .integer("--frames", &o.frames, 2, 10000000)
      .integer("--stride", &o.stride, 1, 1000000)
      .choice("--noise", &o.noise, {"none", "default", "heavy"})
      .choice("--camera", &o.camera, {"pinhole", "fisheye"})
      .choice("--policy", &o.policy, {"seq", "par", "cuda"})
      .integer("--seed", &o.seed, 0, 4294967295LL)
      .integer("--width", &o.width, 16, 16384)
      .integer("--height", &o.height, 16, 16384)
      .integer("--window", &o.window, 0, 1000000)
      .integer("--backend-iters", &o.backend_iters, 0, 1000000)
      .integer("--memory-every", &o.memory_every, 0, 1000000000)
      .integer("--max-keyframes", &o.max_keyframes, 0, 1000000)
      .text("--out", &o.out)
      .flag("--calibrated", &o.calibrated)
      .flag("--async", &o.async)
      .flag("--reuse-keyframes", &o.reuse)
      .flag("--host-predictions", &o.host_predictions)
      .flag("--reference", &o.reference)
      .flag("--imu", &o.imu)
      .real("--map-units", &o.map_units, 1e-3, 1e3);
  if (!cl.parse(argc, argv)) return false;
  if (o.frames == 0) o.frames = o.imu ? 150 : 80;
  if (o.stride == 0) o.stride = o.imu ? 4 : 10;
  if (o.map_units == 0) o.map_units = o.imu ? 0.5 : 1.0;
  check_image_size(o.width, o.height, "--width x --height");
  RAYSLAM_CHECK((long long)o.frames * o.stride <= kMaxFramesTimesStride,
                "--frames x --stride is " << (long long)o.frames * o.stride << ", above the limit of "
                                          << kMaxFramesTimesStride << " poses");
  RAYSLAM_CHECK(o.max_keyframes == 0 || o.window > 0, "--max-keyframes needs --window K (the windowed backend)");
#ifndef RAYSLAM_DEMO_CUDA
  RAYSLAM_CHECK(o.policy != "cuda", "--policy cuda: this build has no CUDA (configure with nvcc on the PATH); use seq "
                                    "or par");
#endif
  RAYSLAM_CHECK(!(o.calibrated && o.camera == "fisheye"), "--calibrated needs --camera pinhole");
  return true;
}

/// Creates --out (as mkdir -p does) and proves it writable before the run, so no finished run is lost to it.
void prepare_out(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  RAYSLAM_CHECK(std::filesystem::is_directory(dir), "--out " << io::quoted(dir) << ": cannot create the folder"
                                                            << (ec ? ": " + ec.message() : std::string()));
  const std::string probe = dir + "/.rayslam-demo-write-test";
  {
    std::ofstream f(probe);
    f << "probe\n";
    f.flush();
    RAYSLAM_CHECK(f.good(), "--out " << io::quoted(dir) << ": the folder is not writable");
  }
  std::remove(probe.c_str());
}

/// Laps of a 1 m circle (one per 400 frames), the camera looking along the path and slightly inward: a bounded,
/// revisiting trajectory of any length (`--trajectory synthetic:circuit`), for long runs.
std::vector<io::StampedPose> synthetic_circuit(int n) {
  std::vector<io::StampedPose> v;
  for (int i = 0; i < n; ++i) {
    const double a = 2.0 * M_PI * i / 400.0;
    const Eigen::Vector3d c(std::cos(a), 0.05 * std::sin(3.0 * a), std::sin(a));
    v.push_back({i / 30.0, SE3d(lie::SO3d::exp(Eigen::Vector3d(0, -a - 0.35, 0)), c)});
  }
  return v;
}

/// A slow loop, for machines without ../shared/data.
std::vector<io::StampedPose> synthetic_loop(int n) {
  std::vector<io::StampedPose> v;
  for (int i = 0; i < n; ++i) {
    const double a = 0.5 * M_PI * i / n;
    v.push_back({i / 30.0, SE3d(lie::SO3d::exp(Eigen::Vector3d(0, a, 0)), Eigen::Vector3d(std::sin(a), 0, 0.3 * a))});
  }
  return v;
}


template <class Predictor, class Model, class Policy>
Summary run(const Options& opt, const synth::Predictor& scene, Predictor& net, const std::vector<io::StampedPose>& gt,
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
                         "m/unit (error %.2f %% against the map's frames then), gravity error %.3f deg (%.3f deg against "
                         "a position-only alignment), tilt %.3f deg "
                         "RMS, velocity %.3f m/s RMS, VIO ATE %.4f m (SE(3)) next to the map's %.4f m (Sim(3)), "
                         "scale error of the metric trajectory %.2f %%, %.2f ms per frame\n",
                 s.inertial.mode.c_str(), s.inertial.alignments, s.inertial.chain_breaks, s.inertial.init_after_s,
                 s.inertial.map_scale, 100 * s.inertial.scale_error, s.inertial.gravity_error_deg,
                 s.inertial.gravity_error_posalign_deg, s.inertial.tilt_rms_deg, s.inertial.velocity_rms,
                 s.inertial.ate_vio_se3, s.ate_all, 100 * s.inertial.vio_scale_error, s.inertial_ms);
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

}  // namespace

int main(int argc, char** argv) {
  try {
    Options opt;
    if (!parse(argc, argv, opt)) return 0;
    if (!opt.out.empty()) prepare_out(opt.out);
    std::string trajectory = opt.trajectory;
    if (trajectory.empty() && opt.imu) {
      trajectory = std::string(RAYSLAM_SOURCE_DIR) + "/../shared/data/trajectories/euroc/droid_slam_20hz/MH_01_easy.txt";
      RAYSLAM_CHECK(std::ifstream(trajectory).good(), "--imu: " << trajectory << " is absent; name a trajectory (its "
                                                                "poses are read as the IMU body's)");
    }
    if (trajectory.empty()) {  // the default: the shared data's fr1_xyz, or a synthetic loop where it is absent
      trajectory = std::string(RAYSLAM_SOURCE_DIR) + "/../shared/data/trajectories/tum_rgbd/fr1_xyz_groundtruth.txt";
      if (!std::ifstream(trajectory).good()) {
        std::fprintf(stderr, "rayslam-demo: %s is absent: using synthetic:loop\n", trajectory.c_str());
        trajectory = "synthetic:loop";
      }
    }
    const int n_poses = opt.frames * opt.stride;  // ≤ kMaxFramesTimesStride, checked in parse()
    std::vector<io::StampedPose> traj;
    std::string source = trajectory;
    if (trajectory == "synthetic:circuit") {
      traj = synthetic_circuit(n_poses);
      source = "synthetic circuit";
    } else if (trajectory == "synthetic:loop") {
      traj = synthetic_loop(n_poses);
      source = "synthetic";
    } else {  // a file the user named: read it or fail, never replace it
      io::TrajectoryReadOptions ro;
      ro.format = io::trajectory_format_from_string(opt.format);
      ro.order = io::TimestampOrder::sort_and_dedupe;
      io::TrajectoryReadInfo info;
      traj = io::read_trajectory(trajectory, ro, &info);
      std::fprintf(stderr, "rayslam-demo: %s: %zu poses, format %s%s\n", trajectory.c_str(), traj.size(),
                   io::to_string(info.format), ro.format == io::TrajectoryFormat::automatic ? " (detected)" : "");
      if (info.dropped) std::fprintf(stderr, "rayslam-demo: dropped %d duplicate timestamps\n", info.dropped);
    }
    std::vector<io::StampedPose> gt;
    std::unique_ptr<ImuRun> imu;
    if (opt.imu) imu = std::make_unique<ImuRun>(make_imu_run(traj, opt.frames, opt.stride, opt.seed, gt));
    else
      for (size_t i = 0; i < traj.size() && int(gt.size()) < opt.frames; i += size_t(opt.stride)) gt.push_back(traj[i]);
    RAYSLAM_CHECK(gt.size() >= 3, "the trajectory has " << gt.size() << " frames at stride " << opt.stride
                                                         << " (at least 3 are needed)");

    std::vector<Eigen::Vector3d> centres;
    std::vector<SE3d> poses;
    for (const auto& p : gt) {
      centres.push_back(p.T_WC.translation());
      poses.push_back(p.T_WC);
    }
    const synth::ImagingModel cam = opt.camera == "fisheye"
                                        ? synth::ImagingModel::fisheye(opt.width, opt.height, 0.45 * opt.width, 1.5)
                                        : synth::ImagingModel::pinhole(opt.width, opt.height, 0.8 * opt.width);
    const synth::Predictor P(synth::Scene::around(centres, opt.seed, 2.0), cam, synth::NoiseModel::preset(opt.noise),
                             opt.seed);
    exec::ThreadPool pool(2);
    synth::Network net(P, poses, opt.map_units, &pool);  // renders and predicts on the pool, whatever the policy

    residual::PixelLogDepth<double> calib;
    calib.cam = camera::Pinholed::make(cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height);
    const auto t0 = std::chrono::steady_clock::now();
    Summary s;
    if (opt.policy == "seq") {
      if (opt.calibrated) s = run(opt, P, net, gt, calib, exec::seq, source, imu.get());
      else s = run(opt, P, net, gt, residual::RayDistance<double>{}, exec::seq, source, imu.get());
    } else if (opt.policy == "cuda") {
#ifdef RAYSLAM_DEMO_CUDA
      cuda::Context ctx;
      std::fprintf(stderr, "CUDA device: %s\n", ctx.name().c_str());
      if (opt.host_predictions) {  // System uploads host predictions itself (front-end time)
        if (opt.calibrated) s = run(opt, P, net, gt, calib, exec::Cuda(ctx), source, imu.get());
        else s = run(opt, P, net, gt, residual::RayDistance<double>{}, exec::Cuda(ctx), source, imu.get());
      } else {  // the predictions arrive in device memory, as a GPU network's do (the upload is predictor time)
        cuda::UploadingPredictor<synth::Network> dnet(net, ctx);
        if (opt.calibrated) s = run(opt, P, dnet, gt, calib, exec::Cuda(ctx), source, imu.get());
        else s = run(opt, P, dnet, gt, residual::RayDistance<double>{}, exec::Cuda(ctx), source, imu.get());
        s.upload_ms = 1e3 * dnet.upload_s() / double(std::max(1, s.frames));
      }
#endif
    } else {
      if (opt.calibrated) s = run(opt, P, net, gt, calib, exec::Par(pool), source, imu.get());
      else s = run(opt, P, net, gt, residual::RayDistance<double>{}, exec::Par(pool), source, imu.get());
    }
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    // Errors that could not be computed (fewer than 3 tracked frames or keyframes) are null.
    io::JsonObject j = counts_json(source, s);
    j
        .add("noise", opt.noise)
        .add("camera", opt.camera)
        .add("mode", opt.calibrated ? "calibrated" : "ray")
        .add("policy", opt.policy)
        .add("resolution", std::to_string(opt.width) + "x" + std::to_string(opt.height))
        .add("async", opt.async)
        .fixed("ate_kf_m", s.ate_kf, 6)
        .fixed("ate_all_m", s.ate_all, 6)
        .fixed("rpe_trans_m", s.rpe_t, 6)
        .fixed("ate_held_m", s.ate_held, 6)
        .add("ate_pairs", s.ate_pairs)
        .fixed("path_length_m", s.path, 4)
        .fixed("tracked_path_length_m", s.tracked_path, 4)
        .fixed("frontend_ms_per_frame", s.frontend_ms, 2)
        .fixed("backend_ms_per_keyframe", s.backend_ms, 2)
        .fixed("check_ms_per_frame", s.check_ms, 2)
        .fixed("non_network_ms_per_frame", s.non_network_ms, 2)
        .fixed("predict_ms_per_frame", s.predict_ms, 2)
        .fixed("upload_ms_per_frame", s.upload_ms, 2)
        .fixed("wall_s", wall, 2);
    if (imu) {
      add_inertial_json(j, s.inertial);
      j.fixed("inertial_ms_per_frame", s.inertial_ms, 3);
    }
    j.add("status", s.status);
    std::printf("%s\n", j.str().c_str());
    return s.status == "lost" ? 2 : 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "rayslam-demo: %s\n", e.what());
    std::printf("%s\n", io::JsonObject().add("status", "error").add("error", e.what()).str().c_str());
    return 1;
  }
}
