// rayslam-stereo-vo — stereo visual odometry with local bundle adjustment, a miniature of cuVSLAM's stereo mode: a
// synthetic landmark scene (a furnished room around a real trajectory, synth/landmarks.hpp) seen by EuRoC's stereo
// rig (its published calibration: two radial-tangential cameras, 11 cm apart) along the trajectory; the 2D tracking
// (which landmark each pixel is) comes from the scene. Per frame: PnP on the left camera's pixels of mapped
// landmarks (RANSAC + robust refinement, a constant-velocity prior); every few frames, or when the tracked share drops,
// a keyframe: its observations enter the map (ba/bundle_map.hpp), new landmarks are triangulated from the stereo
// pair, and a local bundle adjustment moves the newest keyframes and their landmarks. Prints the ATE (SE(3) alignment:
// stereo has metric scale) of every frame and of the keyframes, with and without the adjustments.
// rayslam-stereo-vo [--trajectory FILE] [--frames N] [--stride S] [--landmarks N] [--noise PX] [--outliers F]
//                   [--window K] [--keyframe-every N] [--no-ba] [--global-ba] [--seed S] [--out DIR]
// The last stdout line is JSON: frames, keyframes, points, observations, outlier_observations, lost_frames,
// ate_rmse_m, ate_keyframes_rmse_m, ate_keyframes_before_ba_rmse_m, local_ba_ms, ms_per_frame, status.
// Exit codes: 0 every frame tracked; 1 bad arguments or input; 2 some frame could not be tracked (status lost).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "rayslam/ba/bundle_map.hpp"
#include "rayslam/camera/radial_tangential.hpp"
#include "rayslam/eval/trajectory_error.hpp"
#include "rayslam/geometry/absolute_pose.hpp"
#include "rayslam/geometry/triangulation.hpp"
#include "rayslam/io/command_line.hpp"
#include "rayslam/io/json.hpp"
#include "rayslam/io/trajectory.hpp"
#include "rayslam/io/tum.hpp"
#include "rayslam/synth/euroc_rig.hpp"
#include "rayslam/synth/landmarks.hpp"
#include "rayslam/synth/scene.hpp"

using namespace rayslam;
using Cam = camera::RadialTangential<double>;

int main(int argc, char** argv) {
  try {
    std::string trajectory, out;
    int frames = 300, stride = 10, landmarks = 1500, window = 5, keyframe_every = 5;
    long long seed = 1;
    double noise = 0.5, outliers = 0.02;
    bool no_ba = false, global_ba = false;
    io::CommandLine cl("rayslam-stereo-vo",
                       "rayslam-stereo-vo [--trajectory FILE] [--frames N] [--stride S] [--landmarks N] [--noise PX] "
                       "[--outliers F] [--window K] [--keyframe-every N] [--no-ba] [--global-ba] [--seed S] "
                       "[--out DIR]\n");
    cl.text("--trajectory", &trajectory)
        .integer("--frames", &frames, 3, 1000000)
        .integer("--stride", &stride, 1, 100000)
        .integer("--landmarks", &landmarks, 10, 10000000)
        .real("--noise", &noise, 0.0, 100.0)
        .real("--outliers", &outliers, 0.0, 0.5)
        .integer("--window", &window, 1, 1000)
        .integer("--keyframe-every", &keyframe_every, 1, 1000)
        .flag("--no-ba", &no_ba)
        .flag("--global-ba", &global_ba)
        .integer("--seed", &seed, 0, 1LL << 53)
        .text("--out", &out);
    if (!cl.parse(argc, argv)) return 0;
    if (trajectory.empty())
      trajectory = std::string(RAYSLAM_SOURCE_DIR) +
                   "/../shared/data/trajectories/euroc/full_csv/V1_02_medium_state_groundtruth_estimate0.csv";
    const std::vector<StampedPose> all = io::read_trajectory(trajectory, io::TrajectoryReadOptions{});
    std::vector<StampedPose> gt;  // body (IMU) poses T_WB of the frames
    for (std::size_t i = 0; i < all.size() && int(gt.size()) < frames; i += std::size_t(stride)) gt.push_back(all[i]);
    RAYSLAM_CHECK(gt.size() >= 3, trajectory << ": fewer than 3 frames at stride " << stride);
    const int F = int(gt.size());
    std::vector<lie::SE3d> T_WB_true;
    std::vector<Eigen::Vector3d> centres;
    for (const auto& p : gt) T_WB_true.push_back(p.T_WC), centres.push_back(p.T_WC.translation());

    // The world: a furnished room around the path, landmarks on it, every visible observation (noisy, some outliers).
    const auto rig = synth::euroc_rig();
    const synth::Scene scene = synth::Scene::around(centres, std::uint64_t(seed), 2.5);
    const synth::Landmarks lm = synth::sample_landmarks(scene, T_WB_true, rig, landmarks, std::uint64_t(seed) + 1);
    synth::ObservationParams op;
    op.noise_px = noise, op.outlier_fraction = outliers, op.border = 4, op.seed = std::uint64_t(seed) + 2;
    const std::vector<synth::Observation> obs = synth::observe(scene, lm, T_WB_true, rig, op);
    std::vector<std::vector<int>> by_frame(static_cast<std::size_t>(F));
    for (int k = 0; k < int(obs.size()); ++k) by_frame[std::size_t(obs[std::size_t(k)].frame)].push_back(k);
    std::fprintf(stderr, "rayslam-stereo-vo: %d frames, %zu landmarks, %zu observations (%.0f %% outliers)\n", F,
                 lm.points.size(), obs.size(), 100 * outliers);

    ba::BundleMap<Cam> map;
    for (const auto& rc : rig) map.sensors.push_back(rc.camera), map.T_BC.push_back(rc.T_BC);
    std::vector<int> map_point(lm.points.size(), -1);  // landmark → map point
    std::vector<lie::SE3d> T_WB(static_cast<std::size_t>(F));
    std::vector<int> frame_keyframe(static_cast<std::size_t>(F), -1);
    std::vector<lie::SE3d> keyframe_before_ba;
    const double w = 1.0 / std::max(noise * noise, 1e-4);  // information of a pixel
    const robust::Huber<double> huber{std::sqrt(5.991)};    // on √w·r: σ units
    int lost = 0, last_kf_tracked = 0;
    double ba_s = 0;
    int ba_runs = 0;

    // The adjusted keyframes move their frames.
    auto sync_keyframe_frames = [&] {
      for (int g = 0; g < F; ++g)
        if (frame_keyframe[std::size_t(g)] >= 0) T_WB[std::size_t(g)] = map.T_WB[std::size_t(frame_keyframe[std::size_t(g)])];
    };
    int last_kf_frame = 0;
    // A keyframe at frame f with pose T: its observations of mapped landmarks (the PnP inliers for the left camera,
    // within 3σ + 1 px for the right), and new landmarks triangulated from the stereo pair.
    auto make_keyframe = [&](int f, const std::vector<std::uint8_t>* left_inlier, const std::vector<int>& left_obs) {
      const int kf = map.add_keyframe(T_WB[std::size_t(f)]);
      frame_keyframe[std::size_t(f)] = kf;
      last_kf_frame = f;
      keyframe_before_ba.push_back(T_WB[std::size_t(f)]);
      std::vector<std::uint8_t> ok_left(lm.points.size(), 0);
      for (std::size_t i = 0; i < left_obs.size(); ++i)
        if (!left_inlier || (*left_inlier)[i]) ok_left[std::size_t(obs[std::size_t(left_obs[i])].landmark)] = 1;
      std::vector<int> left_of(lm.points.size(), -1), right_of(lm.points.size(), -1);
      for (int k : by_frame[std::size_t(f)]) (obs[std::size_t(k)].camera == 0 ? left_of : right_of)[std::size_t(obs[std::size_t(k)].landmark)] = k;
      const lie::SE3d T_WC0 = T_WB[std::size_t(f)] * rig[0].T_BC, T_WC1 = T_WB[std::size_t(f)] * rig[1].T_BC;
      for (std::size_t l = 0; l < lm.points.size(); ++l) {
        const int kl = left_of[l], kr = right_of[l];
        if (kl < 0 && kr < 0) continue;
        if (map_point[l] >= 0) {
          const Eigen::Vector3d X = map.points[std::size_t(map_point[l])];
          if (kl >= 0 && ok_left[l]) map.add_observation(kf, 0, map_point[l], obs[std::size_t(kl)].uv, w);
          if (kr >= 0) {
            const Eigen::Vector3d P = T_WC1.inverse().act(X);
            if (rig[1].camera.valid_point(P) &&
                (rig[1].camera.project(P) - obs[std::size_t(kr)].uv).norm() < 3 * noise + 1)
              map.add_observation(kf, 1, map_point[l], obs[std::size_t(kr)].uv, w);
          }
          continue;
        }
        if (kl < 0 || kr < 0) continue;  // a new landmark needs both views
        Status s0 = Status::ok, s1 = Status::ok;
        const Eigen::Vector3d b0 = rig[0].camera.unproject(obs[std::size_t(kl)].uv, &s0);
        const Eigen::Vector3d b1 = rig[1].camera.unproject(obs[std::size_t(kr)].uv, &s1);
        if (s0 != Status::ok || s1 != Status::ok) continue;
        geometry::TriangulationParams<double> tp;
        tp.min_parallax = 0.2 * M_PI / 180;
        const auto t = geometry::triangulate_midpoint(T_WC0, b0, T_WC1, b1, tp);
        if (t.status != Status::ok) continue;
        const Eigen::Vector3d P0 = T_WC0.inverse().act(t.X), P1 = T_WC1.inverse().act(t.X);
        if (!rig[0].camera.valid_point(P0) || !rig[1].camera.valid_point(P1) ||
            (rig[0].camera.project(P0) - obs[std::size_t(kl)].uv).norm() > 3 * noise + 1 ||
            (rig[1].camera.project(P1) - obs[std::size_t(kr)].uv).norm() > 3 * noise + 1 || P0.z() > 20)
          continue;
        map_point[l] = map.add_point(t.X);
        map.add_observation(kf, 0, map_point[l], obs[std::size_t(kl)].uv, w);
        map.add_observation(kf, 1, map_point[l], obs[std::size_t(kr)].uv, w);
      }
      if (!no_ba && map.T_WB.size() >= 2) {
        const auto t0 = std::chrono::steady_clock::now();
        const ba::BundleAdjustmentReport r = ba::local_bundle_adjustment(map, window, huber);
        ba_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        ++ba_runs;
        (void)r;
        sync_keyframe_frames();
      }
    };

    const auto t_start = std::chrono::steady_clock::now();
    T_WB[0] = T_WB_true[0];  // the odometry's origin
    make_keyframe(0, nullptr, {});
    for (int f = 1; f < F; ++f) {
      // Constant velocity from the last two frames.
      const lie::SE3d prior_WB = f >= 2 ? T_WB[std::size_t(f - 1)] * (T_WB[std::size_t(f - 2)].inverse() * T_WB[std::size_t(f - 1)])
                                        : T_WB[std::size_t(f - 1)];
      std::vector<Eigen::Vector2d> uv;
      std::vector<Eigen::Vector3d> X;
      std::vector<int> left_obs;
      for (int k : by_frame[std::size_t(f)]) {
        const synth::Observation& o = obs[std::size_t(k)];
        if (o.camera != 0 || map_point[std::size_t(o.landmark)] < 0) continue;
        uv.push_back(o.uv);
        X.push_back(map.points[std::size_t(map_point[std::size_t(o.landmark)])]);
        left_obs.push_back(k);
      }
      geometry::AbsolutePoseParams pp;
      pp.ransac.threshold = 3 * noise + 1;
      const lie::SE3d prior_CW = (prior_WB * rig[0].T_BC).inverse();
      geometry::AbsolutePose pose;
      if (uv.size() >= 6) pose = geometry::estimate_pose(rig[0].camera, uv, X, pp, &prior_CW);
      const bool tracked = pose.status == Status::ok && pose.num_inliers >= 12;
      if (tracked) {
        T_WB[std::size_t(f)] = pose.T_CW.inverse() * rig[0].T_BC.inverse();
      } else {
        T_WB[std::size_t(f)] = prior_WB;
        ++lost;
      }
      if (f - last_kf_frame >= keyframe_every || !tracked || pose.num_inliers < last_kf_tracked / 2) {
        make_keyframe(f, tracked ? &pose.inliers : nullptr, tracked ? left_obs : std::vector<int>{});
        last_kf_tracked = tracked ? pose.num_inliers : 0;
      }
    }
    if (global_ba && !no_ba) {
      const auto t0 = std::chrono::steady_clock::now();
      ba::global_bundle_adjustment(map, huber);
      ba_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      sync_keyframe_frames();
    }
    const double total_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();

    // Accuracy: every frame, the keyframes after and before the adjustments.
    std::vector<StampedPose> est, kf_gt, kf_est, kf_raw;
    for (int f = 0; f < F; ++f) {
      est.push_back({gt[std::size_t(f)].timestamp, T_WB[std::size_t(f)]});
      const int kf = frame_keyframe[std::size_t(f)];
      if (kf < 0) continue;
      kf_gt.push_back(gt[std::size_t(f)]);
      kf_est.push_back({gt[std::size_t(f)].timestamp, map.T_WB[std::size_t(kf)]});
      kf_raw.push_back({gt[std::size_t(f)].timestamp, keyframe_before_ba[std::size_t(kf)]});
    }
    const auto ate = eval::trajectory_ate(gt, est, eval::Alignment::se3);
    const auto ate_kf = eval::trajectory_ate(kf_gt, kf_est, eval::Alignment::se3);
    const auto ate_raw = eval::trajectory_ate(kf_gt, kf_raw, eval::Alignment::se3);
    int outlier_obs = 0;
    for (const auto& m : map.observations) outlier_obs += m.inlier ? 0 : 1;
    if (!out.empty()) {
      io::write_tum(out + "/frames.tum", est);
      io::write_tum(out + "/keyframes.tum", kf_est);
    }
    std::fprintf(stderr, "rayslam-stereo-vo: ATE %.4f m over %d frames, keyframes %.4f m (%.4f m before BA)\n",
                 ate.error.rmse, F, ate_kf.error.rmse, ate_raw.error.rmse);
    io::JsonObject j;
    j.add("frames", F)
        .add("keyframes", map.T_WB.size())
        .add("points", map.points.size())
        .add("observations", map.observations.size())
        .add("outlier_observations", outlier_obs)
        .add("lost_frames", lost)
        .fixed("ate_rmse_m", ate.error.rmse, 6)
        .fixed("ate_keyframes_rmse_m", ate_kf.error.rmse, 6)
        .fixed("ate_keyframes_before_ba_rmse_m", ate_raw.error.rmse, 6)
        .fixed("local_ba_ms", ba_runs ? 1e3 * ba_s / ba_runs : 0.0, 3)
        .fixed("ms_per_frame", 1e3 * total_s / F, 3)
        .add("status", lost ? "lost" : "ok");
    std::printf("%s\n", j.str().c_str());
    return lost ? 2 : 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "rayslam-stereo-vo: %s\n", e.what());
    std::printf("%s\n", io::JsonObject().add("status", "error").add("error", e.what()).str().c_str());
    return 1;
  }
}
