// rayslam-demo — the front end on a synthetic scene placed around a real camera trajectory.
//
// A furnished room is built around the trajectory's camera positions; the MASt3R-like predictor renders the pair
// predictions (frame, keyframe). Per frame: match the keyframe's pixels into the frame, track T_kf ∈ Sim(3) from
// the previous pose with the ray + distance model (or pixel + log-depth with --calibrated) and Huber, fuse the
// keyframe's new prediction into its canonical pointmap, and start a new keyframe when
// min(match fraction, unique fraction) < 0.333. There is no backend yet, so the trajectory drifts like odometry;
// it is scored with the Sim(3)-aligned ATE.
//
// rayslam-demo [--trajectory FILE] [--format auto|tum|euroc|kitti] [--frames N] [--stride K] [--calibrated]
//              [--noise none|default|heavy] [--camera pinhole|fisheye] [--policy seq|par] [--seed S]
//              [--width W --height H] [--out DIR]
// Progress on stderr; the last line of stdout is one JSON object.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "rayslam/eval/align.hpp"
#include "rayslam/io/trajectory.hpp"
#include "rayslam/match/match.hpp"
#include "rayslam/residual/models.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/synth/predictor.hpp"
#include "rayslam/track/fusion.hpp"
#include "rayslam/track/tracker.hpp"

using namespace rayslam;
using lie::SE3d;
using lie::Sim3d;

namespace {

struct Options {
  std::string trajectory =
      std::string(RAYSLAM_SOURCE_DIR) + "/../shared/data/trajectories/tum_rgbd/fr1_xyz_groundtruth.txt";
  std::string format = "auto", noise = "default", camera = "pinhole", policy = "par", out;
  int frames = 80, stride = 10, width = 256, height = 192;
  bool calibrated = false;
  unsigned seed = 1;
};

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      RAYSLAM_CHECK(i + 1 < argc, a << " needs a value");
      return argv[++i];
    };
    if (a == "--trajectory") o.trajectory = value();
    else if (a == "--format") o.format = value();
    else if (a == "--frames") o.frames = std::stoi(value());
    else if (a == "--stride") o.stride = std::stoi(value());
    else if (a == "--noise") o.noise = value();
    else if (a == "--camera") o.camera = value();
    else if (a == "--policy") o.policy = value();
    else if (a == "--seed") o.seed = unsigned(std::stoul(value()));
    else if (a == "--width") o.width = std::stoi(value());
    else if (a == "--height") o.height = std::stoi(value());
    else if (a == "--out") o.out = value();
    else if (a == "--calibrated") o.calibrated = true;
    else if (a == "--help" || a == "-h") {
      std::printf("rayslam-demo [--trajectory FILE] [--format auto|tum|euroc|kitti] [--frames N] [--stride K] "
                  "[--calibrated] [--noise none|default|heavy] [--camera pinhole|fisheye] [--policy seq|par] "
                  "[--seed S] [--width W --height H] [--out DIR]\n");
      std::exit(0);
    } else {
      throw Error("unknown argument '" + a + "' (try --help)");
    }
  }
  RAYSLAM_CHECK(o.frames >= 2 && o.stride >= 1, "need --frames >= 2 and --stride >= 1");
  RAYSLAM_CHECK(o.width >= 16 && o.height >= 16, "--width and --height must be at least 16");
  RAYSLAM_CHECK(o.camera == "pinhole" || o.camera == "fisheye", "--camera must be pinhole or fisheye");
  RAYSLAM_CHECK(o.policy == "seq" || o.policy == "par", "--policy must be seq or par (cuda: not built yet)");
  RAYSLAM_CHECK(!(o.calibrated && o.camera == "fisheye"), "--calibrated needs --camera pinhole");
  return o;
}

io::TrajectoryFormat format_of(const std::string& f) {
  if (f == "auto") return io::TrajectoryFormat::automatic;
  if (f == "tum") return io::TrajectoryFormat::tum;
  if (f == "euroc") return io::TrajectoryFormat::euroc;
  if (f == "kitti") return io::TrajectoryFormat::kitti;
  throw Error("--format must be auto, tum, euroc or kitti");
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

struct Keyframe {
  Sim3d T_WC;
  SE3d T_WC_gt;
  track::CanonicalMap map;
  std::vector<float> conf_avg;
};

/// Matching and tracking under the execution policy and residual model chosen on the command line.
struct Frontend {
  virtual ~Frontend() = default;
  virtual void match(const synth::ImagePrediction& Xff, const synth::ImagePrediction& Xkf, const std::int32_t* init,
                     std::int32_t* idx, std::uint8_t* valid, float* p_sub) = 0;
  virtual track::TrackResult track(const track::TrackInput& in, const Sim3d& T0) = 0;
};

template <class Policy, class Model>
struct FrontendImpl : Frontend {
  Policy policy;
  Model model;
  match::MatchWorkspace mws;
  track::TrackWorkspace tws;
  FrontendImpl(Policy p, Model m) : policy(p), model(m) {}
  void match(const synth::ImagePrediction& Xff, const synth::ImagePrediction& Xkf, const std::int32_t* init,
             std::int32_t* idx, std::uint8_t* valid, float* p_sub) override {
    match::match_into(policy, match::MatchParams{}, Xff.points(), Xkf.points(), Xff.desc(), Xkf.desc(), init, idx,
                      valid, p_sub, mws);
  }
  track::TrackResult track(const track::TrackInput& in, const Sim3d& T0) override {
    return track::track(policy, track::TrackParams{}, model, robust::Huber<double>{}, in, T0, &tws);
  }
};

}  // namespace

int main(int argc, char** argv) {
  try {
    const Options opt = parse(argc, argv);
    std::vector<io::StampedPose> traj;
    std::string source = opt.trajectory;
    if (std::ifstream(opt.trajectory).good()) {
      traj = io::read_trajectory(opt.trajectory, format_of(opt.format));
    } else {
      std::fprintf(stderr, "rayslam-demo: '%s' not found, using a synthetic trajectory\n", opt.trajectory.c_str());
      traj = synthetic_loop(opt.frames * opt.stride);
      source = "synthetic";
    }
    std::vector<io::StampedPose> gt;
    for (size_t i = 0; i < traj.size() && int(gt.size()) < opt.frames; i += size_t(opt.stride)) gt.push_back(traj[i]);
    RAYSLAM_CHECK(gt.size() >= 2, "trajectory has fewer than 2 frames at stride " << opt.stride);

    std::vector<Eigen::Vector3d> centres;
    for (const auto& p : gt) centres.push_back(p.T_WC.translation());
    const synth::ImagingModel cam = opt.camera == "fisheye"
                                        ? synth::ImagingModel::fisheye(opt.width, opt.height, 0.45 * opt.width, 1.5)
                                        : synth::ImagingModel::pinhole(opt.width, opt.height, 0.8 * opt.width);
    const synth::Predictor P(synth::Scene::around(centres, opt.seed, 2.0), cam, synth::NoiseModel::preset(opt.noise),
                             opt.seed);

    exec::ThreadPool pool(2);
    std::unique_ptr<Frontend> fe;
    residual::PixelLogDepth<double> calib;
    calib.cam = camera::Pinholed::make(cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height);
    if (opt.policy == "seq") {
      if (opt.calibrated) fe.reset(new FrontendImpl<exec::Seq, residual::PixelLogDepth<double>>(exec::seq, calib));
      else fe.reset(new FrontendImpl<exec::Seq, residual::RayDistance<double>>(exec::seq, {}));
    } else {
      if (opt.calibrated) fe.reset(new FrontendImpl<exec::Par, residual::PixelLogDepth<double>>(exec::Par(pool), calib));
      else fe.reset(new FrontendImpl<exec::Par, residual::RayDistance<double>>(exec::Par(pool), {}));
    }

    // Keyframe 0: the first frame's mono prediction, at the ground-truth pose (the gauge).
    std::vector<Keyframe> kfs;
    auto new_keyframe = [&](const Sim3d& T_WC, const SE3d& T_gt, const synth::ImagePrediction& pred) {
      Keyframe k;
      k.T_WC = T_WC;
      k.T_WC_gt = T_gt;
      track::fuse(exec::seq, track::FusionMode::weighted_pointmap, k.map, pred.points(), pred.conf());
      kfs.push_back(std::move(k));
    };
    new_keyframe(Sim3d(gt[0].T_WC.so3(), gt[0].T_WC.translation(), 1.0), gt[0].T_WC, P.predict_mono(gt[0].T_WC, 0));

    std::vector<Sim3d> est{kfs[0].T_WC};
    std::vector<std::int32_t> prev_idx;
    int lost = 0;
    double frontend_s = 0;
    for (size_t f = 1; f < gt.size(); ++f) {
      Keyframe& kf = kfs.back();
      // "Network": the pair (frame f, keyframe) predicted in f's frame.
      const auto pair = P.predict_pair(gt[f].T_WC, kf.T_WC_gt, f * 7919 + kfs.size());
      const auto t0 = std::chrono::steady_clock::now();
      const auto& Xff = pair.ii;
      const auto& Xkf = pair.ji;
      const int N = Xff.width * Xff.height;
      std::vector<std::int32_t> idx(N);
      std::vector<std::uint8_t> valid(N);
      std::vector<float> psub(2 * N), q(N);
      const std::int32_t* init = prev_idx.size() == size_t(N) ? prev_idx.data() : nullptr;
      fe->match(Xff, Xkf, init, idx.data(), valid.data(), psub.data());
      for (int n = 0; n < N; ++n) q[n] = std::sqrt(Xff.Q[idx[n]] * Xkf.Q[n]);
      kf.conf_avg.resize(N);
      for (int n = 0; n < N; ++n) kf.conf_avg[n] = kf.map.average_conf(n);
      track::TrackInput in;
      in.X_frame = Xff.points();
      in.C_frame = Xff.conf();
      in.X_kf = PointmapView<const float>(kf.map.X.data(), kf.map.width, kf.map.height);
      in.C_kf = ImageView<const float, 1>(kf.conf_avg.data(), kf.map.width, kf.map.height);
      in.idx = idx.data();
      in.valid = valid.data();
      in.q = q.data();
      in.p_sub = psub.data();
      const Sim3d T0 = kf.T_WC.inverse() * est.back();
      const auto r = fe->track(in, T0);
      if (r.status != Status::ok) {
        ++lost;
        est.push_back(est.back());
        frontend_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        std::fprintf(stderr, "frame %zu: tracking %s\n", f, to_string(r.status));
        continue;
      }
      const Sim3d T_WCf = kf.T_WC * r.T_kf;
      est.push_back(T_WCf);
      // Fuse the keyframe's new prediction, moved into the keyframe's frame.
      std::vector<float> Xk(3 * size_t(N));
      for (int n = 0; n < N; ++n) {
        const Eigen::Vector3d x = r.T_kf.act(point_at(Xkf.points(), n).cast<double>());
        for (int c = 0; c < 3; ++c) Xk[3 * n + c] = float(x[c]);
      }
      track::fuse(exec::seq, track::FusionMode::weighted_pointmap, kf.map,
                  PointmapView<const float>(Xk.data(), Xff.width, Xff.height), Xkf.conf());
      prev_idx = idx;
      frontend_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      if (r.needs_new_keyframe()) {
        new_keyframe(T_WCf, gt[f].T_WC, Xff);
        prev_idx.clear();
      }
      if (f % 10 == 0)
        std::fprintf(stderr, "frame %zu/%zu: %d iterations, match %.2f, keyframes %zu\n", f, gt.size() - 1,
                     r.iterations, r.match_frac, kfs.size());
    }

    std::vector<Eigen::Vector3d> e_all, g_all, e_kf, g_kf;
    double path = 0;
    for (size_t f = 0; f < gt.size(); ++f) {
      e_all.push_back(est[f].translation());
      g_all.push_back(gt[f].T_WC.translation());
      if (f) path += (g_all[f] - g_all[f - 1]).norm();
    }
    for (const auto& k : kfs) {
      e_kf.push_back(k.T_WC.translation());
      g_kf.push_back(k.T_WC_gt.translation());
    }
    const auto ate_all = eval::ate(e_all, g_all);
    const double ate_kf = kfs.size() >= 3 ? eval::ate(e_kf, g_kf).rmse : 0.0;
    if (!opt.out.empty()) {
      std::vector<io::StampedPose> fr, kv;
      for (size_t f = 0; f < gt.size(); ++f) fr.push_back({gt[f].timestamp, SE3d(est[f].so3(), est[f].translation())});
      for (const auto& k : kfs) kv.push_back({0.0, SE3d(k.T_WC.so3(), k.T_WC.translation())});
      std::ofstream a(opt.out + "/frames.tum"), b(opt.out + "/keyframes.tum");
      RAYSLAM_CHECK(a.good() && b.good(), "cannot write into --out '" << opt.out << "'");
      io::write_tum(a, fr);
      io::write_tum(b, kv);
    }
    const bool ok = lost == 0;
    std::printf("{\"trajectory\": \"%s\", \"frames\": %zu, \"keyframes\": %zu, \"lost_frames\": %d, \"noise\": \"%s\", "
                "\"camera\": \"%s\", \"mode\": \"%s\", \"policy\": \"%s\", \"resolution\": \"%dx%d\", "
                "\"ate_all_m\": %.6f, \"ate_kf_m\": %.6f, \"path_length_m\": %.4f, \"frontend_ms_per_frame\": %.2f, "
                "\"status\": \"%s\"}\n",
                source.c_str(), gt.size(), kfs.size(), lost, opt.noise.c_str(), opt.camera.c_str(),
                opt.calibrated ? "calibrated" : "ray", opt.policy.c_str(), opt.width, opt.height, ate_all.rmse, ate_kf,
                path, 1e3 * frontend_s / double(gt.size() - 1), ok ? "ok" : "lost_frames");
    return ok ? 0 : 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "rayslam-demo: %s\n", e.what());
    return 1;
  }
}
