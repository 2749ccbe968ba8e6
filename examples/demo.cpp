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
//              [--max-keyframes N] [--host-predictions] [--out DIR]
// (--backend-iters 0 keeps the edges but skips the optimisation: the front end alone, for comparison;
//  --memory-every N samples the resident set size every N frames into report.json's memory_curve and stderr;
//  --max-keyframes N caps the keyframes held, culling redundant ones, and needs --window;
//  --policy cuda hands System the predictions in device memory, as a GPU network would (cuda::UploadingPredictor:
//  the upload counts as predictor time and is reported as upload_ms_per_frame); --host-predictions makes System
//  take host predictions and upload them itself instead.)
// Progress on stderr; the last line of stdout is one JSON object. `--trajectory synthetic:circuit` drives laps of a
// 1 m circle instead of a file (long runs). With --out DIR it writes DIR/keyframes.tum,
// DIR/frames.tum, DIR/map.ply, DIR/report.json and DIR/trajectory.svg.
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "rayslam/eval/trajectory_error.hpp"
#include "rayslam/io/ply.hpp"
#include "rayslam/io/svg_plot.hpp"
#include "rayslam/io/trajectory.hpp"
#include "rayslam/residual/models.hpp"
#include "rayslam/slam/system.hpp"
#include "rayslam/synth/network.hpp"
#ifdef RAYSLAM_DEMO_CUDA
#include "rayslam/cuda.cuh"  // this build compiles the demo as CUDA: --policy cuda is available
#endif

using namespace rayslam;
using lie::SE3d;
using lie::Sim3d;

namespace {

struct Options {
  std::string trajectory =
      std::string(RAYSLAM_SOURCE_DIR) + "/../shared/data/trajectories/tum_rgbd/fr1_xyz_groundtruth.txt";
  std::string format = "auto", noise = "default", camera = "pinhole", policy = "par", out;
  int frames = 80, stride = 10, width = 512, height = 384, window = 0, backend_iters = 10, memory_every = 0;
  int max_keyframes = 0;
  bool calibrated = false, async = false, reuse = false, host_predictions = false;
  unsigned seed = 1;
};

const char* kUsage =
    "rayslam-demo [--trajectory FILE] [--format auto|tum|euroc|kitti|index] [--frames N] [--stride K] "
    "[--calibrated] [--noise none|default|heavy] [--camera pinhole|fisheye] [--policy seq|par|cuda] [--seed S] "
    "[--width W --height H] [--window K] [--backend-iters N] [--memory-every N] [--async] [--reuse-keyframes] "
    "[--max-keyframes N] [--host-predictions] [--out DIR]\n";

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      RAYSLAM_CHECK(i + 1 < argc, a << " needs a value");
      return argv[++i];
    };
    auto integer = [&]() {
      const std::string v = value();
      std::size_t used = 0;
      int x = 0;
      try {
        x = std::stoi(v, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      RAYSLAM_CHECK(used == v.size() && !v.empty(), a << " needs an integer, got '" << v << "'");
      return x;
    };
    if (a == "--trajectory") o.trajectory = value();
    else if (a == "--format") o.format = value();
    else if (a == "--frames") o.frames = integer();
    else if (a == "--stride") o.stride = integer();
    else if (a == "--noise") o.noise = value();
    else if (a == "--camera") o.camera = value();
    else if (a == "--policy") o.policy = value();
    else if (a == "--seed") o.seed = unsigned(integer());
    else if (a == "--width") o.width = integer();
    else if (a == "--height") o.height = integer();
    else if (a == "--window") o.window = integer();
    else if (a == "--backend-iters") o.backend_iters = integer();
    else if (a == "--memory-every") o.memory_every = integer();
    else if (a == "--max-keyframes") o.max_keyframes = integer();
    else if (a == "--out") o.out = value();
    else if (a == "--calibrated") o.calibrated = true;
    else if (a == "--async") o.async = true;
    else if (a == "--reuse-keyframes") o.reuse = true;
    else if (a == "--host-predictions") o.host_predictions = true;
    else if (a == "--help" || a == "-h") {
      std::printf("%s", kUsage);
      std::exit(0);
    } else {
      throw Error("unknown argument '" + a + "' (try --help)");
    }
  }
  RAYSLAM_CHECK(o.frames >= 2 && o.stride >= 1, "need --frames >= 2 and --stride >= 1");
  RAYSLAM_CHECK(o.width >= 16 && o.height >= 16, "--width and --height must be at least 16");
  RAYSLAM_CHECK(o.window >= 0, "--window must be >= 0 (0: all keyframes)");
  RAYSLAM_CHECK(o.backend_iters >= 0, "--backend-iters must be >= 0");
  RAYSLAM_CHECK(o.max_keyframes >= 0, "--max-keyframes must be >= 0 (0: no cap)");
  RAYSLAM_CHECK(o.max_keyframes == 0 || o.window > 0, "--max-keyframes needs --window K (the windowed backend)");
  RAYSLAM_CHECK(o.camera == "pinhole" || o.camera == "fisheye", "--camera must be pinhole or fisheye");
  RAYSLAM_CHECK(o.noise == "none" || o.noise == "default" || o.noise == "heavy",
                "--noise must be none, default or heavy");
  RAYSLAM_CHECK(o.policy == "seq" || o.policy == "par" || o.policy == "cuda", "--policy must be seq, par or cuda");
#ifndef RAYSLAM_DEMO_CUDA
  RAYSLAM_CHECK(o.policy != "cuda", "--policy cuda: this build has no CUDA (configure with nvcc on the PATH); use seq "
                                    "or par");
#endif
  RAYSLAM_CHECK(!(o.calibrated && o.camera == "fisheye"), "--calibrated needs --camera pinhole");
  return o;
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

/// Resident set size in MiB (Linux /proc; 0 elsewhere).
double rss_mib() {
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
  std::string status;
  std::vector<std::array<double, 3>> memory;  ///< (frame, keyframes held, RSS MiB)
};

template <class Predictor, class Model, class Policy>
Summary run(const Options& opt, Predictor& net, const std::vector<io::StampedPose>& gt, Model model, Policy policy,
            const std::string& source) {
  slam::SystemConfig cfg;
  cfg.width = opt.width;
  cfg.height = opt.height;
  cfg.asynchronous = opt.async;
  cfg.reuse_keyframes = opt.reuse;
  cfg.backend.window = opt.window;
  cfg.max_keyframes = opt.max_keyframes;
  cfg.backend.max_iters = opt.backend_iters;
  slam::System<Predictor, Model, Policy> sys(net, cfg, model, policy);
  std::vector<std::array<double, 3>> memory;
  for (std::size_t f = 0; f < gt.size(); ++f) {
    const auto r = sys.process(int(f), gt[f].timestamp);
    if (opt.memory_every > 0 && (f % std::size_t(opt.memory_every) == 0 || f + 1 == gt.size())) {
      memory.push_back({double(f), double(sys.num_live_keyframes()), rss_mib()});
      std::fprintf(stderr, "memory: frame %zu, %d keyframes held (%d made), RSS %.1f MiB\n", f,
                   sys.num_live_keyframes(), sys.num_keyframes(), memory.back()[2]);
    }
    if (r.outcome == slam::FrameOutcome::lost || r.outcome == slam::FrameOutcome::relocalized ||
        r.outcome == slam::FrameOutcome::new_keyframe || r.outcome == slam::FrameOutcome::reused_keyframe ||
        f % 20 == 0)
      std::fprintf(stderr, "frame %zu/%zu: %s (keyframe %d, match %.2f, %d iterations)\n", f, gt.size() - 1,
                   slam::to_string(r.outcome), r.keyframe, r.tracking.match_frac, r.tracking.iterations);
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
  for (std::size_t f = 1; f < gt.size(); ++f) s.path += (gt[f].T_WC.translation() - gt[f - 1].T_WC.translation()).norm();
  const auto ate_all = eval::trajectory_ate(gt, est_all, eval::Alignment::sim3);
  s.ate_all = ate_all.error.rmse;
  s.ate_kf = est_kf.size() >= 3 ? eval::trajectory_ate(gt, est_kf, eval::Alignment::sim3).error.rmse : 0.0;
  const auto rpe = eval::trajectory_rpe(gt, est_all, 1, eval::Alignment::sim3);
  s.rpe_t = rpe.translation.rmse;
  s.rpe_r = rpe.rotation.rmse;
  s.frontend_ms = 1e3 * st.timings.frontend_s / double(std::max(1, st.timings.frames));
  s.backend_ms = st.timings.backend_runs ? 1e3 * st.timings.backend_s / st.timings.backend_runs : 0.0;
  s.predict_ms = 1e3 * st.timings.predict_s / double(std::max(1, st.timings.frames));
  s.non_network_ms = 1e3 * (st.timings.frontend_s + st.timings.backend_s + st.timings.check_s) /
                     double(std::max(1, st.timings.frames));
  s.check_ms = 1e3 * st.timings.check_s / double(std::max(1, st.timings.frames));
  s.status = sys.mode() == slam::Mode::relocalizing ? "lost" : (s.lost > 0 ? "relocalized" : "ok");

  if (!opt.out.empty()) {
    auto open = [&](const std::string& name) {
      std::ofstream f(opt.out + "/" + name);
      RAYSLAM_CHECK(f.good(), "cannot write '" << opt.out << "/" << name << "' (does --out exist?)");
      return f;
    };
    {
      auto a = open("frames.tum");
      io::write_tum(a, est_all);
      auto b = open("keyframes.tum");
      io::write_tum(b, est_kf);
    }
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
    for (const auto& k : est_kf) plot.keyframes.push_back(ate_all.alignment.act(k.T_WC.translation()));
    io::write_trajectory_svg(opt.out + "/trajectory.svg", plot);
    auto rep = open("report.json");
    rep << "{\n  \"trajectory\": \"" << source << "\",\n  \"frames\": " << s.frames << ",\n  \"keyframes\": "
        << s.keyframes << ",\n  \"culled_keyframes\": " << s.culled << ",\n  \"lost_frames\": " << s.lost << ",\n  \"reloc_count\": " << s.reloc
        << ",\n  \"loop_edges\": " << s.loops << ",\n  \"ate_kf_m\": " << (s.keyframes >= 3 ? std::to_string(s.ate_kf) : "null") << ",\n  \"ate_all_m\": "
        << s.ate_all << ",\n  \"rpe_trans_m\": " << s.rpe_t << ",\n  \"rpe_rot_rad\": " << s.rpe_r
        << ",\n  \"path_length_m\": " << s.path << ",\n  \"map_points\": " << map.size() << ",\n  \"edges\": [";
    for (std::size_t e = 0; e < st.edges.size(); ++e)
      rep << (e ? ", " : "") << "{\"i\": " << st.edges[e].i << ", \"j\": " << st.edges[e].j << ", \"kind\": \""
          << slam::to_string(st.edges[e].kind) << "\", \"frac_ij\": " << st.edges[e].frac_ij
          << ", \"frac_ji\": " << st.edges[e].frac_ji << "}";
    rep << "],\n  \"memory_curve\": [";
    for (std::size_t k = 0; k < s.memory.size(); ++k)
      rep << (k ? ", " : "") << "[" << s.memory[k][0] << ", " << s.memory[k][1] << ", " << s.memory[k][2] << "]";
    rep << "],\n  \"status\": \"" << s.status << "\"\n}\n";
  }
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const Options opt = parse(argc, argv);
    std::vector<io::StampedPose> traj;
    std::string source = opt.trajectory;
    if (opt.trajectory == "synthetic:circuit") {
      traj = synthetic_circuit(opt.frames * opt.stride);
      source = "synthetic circuit";
    } else if (std::ifstream(opt.trajectory).good()) {
      int dropped = 0;
      traj = io::read_trajectory(opt.trajectory, io::trajectory_format_from_string(opt.format), io::TimestampOrder::sort_and_dedupe, &dropped);
      if (dropped) std::fprintf(stderr, "rayslam-demo: dropped %d duplicate timestamps\n", dropped);
    } else {
      std::fprintf(stderr, "rayslam-demo: '%s' not found, using a synthetic trajectory\n", opt.trajectory.c_str());
      traj = synthetic_loop(opt.frames * opt.stride);
      source = "synthetic";
    }
    std::vector<io::StampedPose> gt;
    for (size_t i = 0; i < traj.size() && int(gt.size()) < opt.frames; i += size_t(opt.stride)) gt.push_back(traj[i]);
    RAYSLAM_CHECK(gt.size() >= 3, "trajectory has fewer than 3 frames at stride " << opt.stride);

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
    synth::Network net(P, poses);

    exec::ThreadPool pool(2);
    residual::PixelLogDepth<double> calib;
    calib.cam = camera::Pinholed::make(cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height);
    const auto t0 = std::chrono::steady_clock::now();
    Summary s;
    if (opt.policy == "seq") {
      if (opt.calibrated) s = run(opt, net, gt, calib, exec::seq, source);
      else s = run(opt, net, gt, residual::RayDistance<double>{}, exec::seq, source);
    } else if (opt.policy == "cuda") {
#ifdef RAYSLAM_DEMO_CUDA
      cuda::Context ctx;
      std::fprintf(stderr, "CUDA device: %s\n", ctx.name().c_str());
      if (opt.host_predictions) {  // System uploads host predictions itself (front-end time)
        if (opt.calibrated) s = run(opt, net, gt, calib, exec::Cuda(ctx), source);
        else s = run(opt, net, gt, residual::RayDistance<double>{}, exec::Cuda(ctx), source);
      } else {  // the predictions arrive in device memory, as a GPU network's do (the upload is predictor time)
        cuda::UploadingPredictor<synth::Network> dnet(net, ctx);
        if (opt.calibrated) s = run(opt, dnet, gt, calib, exec::Cuda(ctx), source);
        else s = run(opt, dnet, gt, residual::RayDistance<double>{}, exec::Cuda(ctx), source);
        s.upload_ms = 1e3 * dnet.upload_s() / double(std::max(1, s.frames));
      }
#endif
    } else {
      if (opt.calibrated) s = run(opt, net, gt, calib, exec::Par(pool), source);
      else s = run(opt, net, gt, residual::RayDistance<double>{}, exec::Par(pool), source);
    }
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    // The keyframe ATE needs 3 keyframes (Sim(3) alignment): null below that.
    char ate_kf[32];
    if (s.keyframes >= 3) std::snprintf(ate_kf, sizeof ate_kf, "%.6f", s.ate_kf);
    else std::snprintf(ate_kf, sizeof ate_kf, "null");
    std::printf("{\"trajectory\": \"%s\", \"frames\": %d, \"keyframes\": %d, \"culled_keyframes\": %d, "
                "\"lost_frames\": %d, \"reloc_count\": %d, "
                "\"loop_edges\": %d, \"noise\": \"%s\", \"camera\": \"%s\", \"mode\": \"%s\", \"policy\": \"%s\", "
                "\"resolution\": \"%dx%d\", \"async\": %s, \"ate_kf_m\": %s, \"ate_all_m\": %.6f, "
                "\"rpe_trans_m\": %.6f, \"path_length_m\": %.4f, \"frontend_ms_per_frame\": %.2f, "
                "\"backend_ms_per_keyframe\": %.2f, \"check_ms_per_frame\": %.2f, "
                "\"non_network_ms_per_frame\": %.2f, \"predict_ms_per_frame\": %.2f, \"upload_ms_per_frame\": %.2f, "
                "\"wall_s\": %.2f, "
                "\"status\": \"%s\"}\n",
                source.c_str(), s.frames, s.keyframes, s.culled, s.lost, s.reloc, s.loops, opt.noise.c_str(), opt.camera.c_str(),
                opt.calibrated ? "calibrated" : "ray", opt.policy.c_str(), opt.width, opt.height,
                opt.async ? "true" : "false", ate_kf, s.ate_all, s.rpe_t, s.path, s.frontend_ms, s.backend_ms,
                s.check_ms, s.non_network_ms, s.predict_ms, s.upload_ms, wall, s.status.c_str());
    return s.status == "lost" ? 2 : 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "rayslam-demo: %s\n", e.what());
    return 1;
  }
}
