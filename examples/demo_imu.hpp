#pragma once
// rayslam-demo --imu: the frames along a spline through the trajectory's poses (read as the IMU body's), the camera
// at T_WB·T_BC with EuRoC's extrinsics, ADIS16448 readings at 200 Hz along the same spline, and the scores of the
// system's inertial estimates against that ground truth.
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "rayslam/eval/align.hpp"
#include "rayslam/eval/trajectory_error.hpp"
#include "rayslam/inertial/imu_types.hpp"
#include "rayslam/io/json.hpp"
#include "rayslam/io/trajectory.hpp"
#include "rayslam/slam/config.hpp"
#include "rayslam/synth/euroc_rig.hpp"
#include "rayslam/synth/imu.hpp"

namespace rayslam_demo {

struct ImuRun {
  rayslam::synth::SplineTrajectory spline;
  rayslam::lie::SE3d T_BC = rayslam::synth::euroc_T_BC(0);
  rayslam::inertial::ImuNoise noise = rayslam::inertial::ImuNoise::adis16448();
  std::vector<std::vector<rayslam::inertial::ImuSample<double>>> per_frame;  ///< readings in (t_{f−1}, t_f]
};

/// Frames every `stride` poses of `traj` (its times), at least 0.5 s inside the spline's span; gt receives the
/// camera poses. Biases start at an offset and walk; the seed makes the readings' noise.
inline ImuRun make_imu_run(const std::vector<rayslam::StampedPose>& traj, int frames, int stride, unsigned seed,
                           std::vector<rayslam::StampedPose>& gt) {
  using namespace rayslam;
  ImuRun run{synth::SplineTrajectory::fit(traj, 0.1), synth::euroc_T_BC(0), inertial::ImuNoise::adis16448(), {}};
  gt.clear();
  for (std::size_t i = 0; i < traj.size() && int(gt.size()) < frames; i += std::size_t(stride)) {
    const double t = traj[i].timestamp;
    if (t < run.spline.t_begin() + 0.5 || t > run.spline.t_end() - 0.5) continue;
    gt.push_back({t, run.spline.at(t).T_WB * run.T_BC});
  }
  RAYSLAM_CHECK(gt.size() >= 3, "--imu: the trajectory gives " << gt.size() << " frames inside its spline's span");
  inertial::ImuBias<double> b0;
  b0.accel = Eigen::Vector3d(0.05, -0.08, 0.1);
  b0.gyro = Eigen::Vector3d(0.003, -0.002, 0.004);
  const auto all = synth::imu_samples(run.spline, 200.0, run.noise, b0, Eigen::Vector3d(0, 0, -9.81), seed + 17u);
  std::vector<double> t;
  for (const StampedPose& p : gt) t.push_back(p.timestamp);
  run.per_frame = synth::readings_per_frame(all, t, 0.1);
  return run;
}

struct InertialSummary {
  std::string mode = "off", status = "ok";
  int alignments = 0, initializations = 0, chain_breaks = 0, vi_frames = 0;
  double init_after_s = 0;       ///< from the first frame to the first frame with a visual–inertial estimate
  double map_scale = 0;          ///< metres per map unit, as the initialisation found
  double scale_error = 0;        ///< |map_scale / true − 1|, the truth from the map's frames in the init's span
  /// The initialisation's gravity in the map against the truth's, carried into the map by its own orientations over
  /// the same frames (the chordal mean of R_true·R_mapᵀ), and by the position-only alignment (Umeyama on the frames'
  /// centres: over a few seconds of a nearly straight path its rotation is poorly determined — 2° from the
  /// orientations' on V1_01's 150-frame run — so that measure mixes the alignment's error into the estimate's).
  double gravity_error_deg = 0, gravity_error_posalign_deg = 0;
  double tilt_rms_deg = 0;       ///< roll/pitch error of the frames' body poses
  double vio_scale_error = 0;    ///< |s − 1| of the Sim(3) alignment of the metric trajectory to the truth
  double ate_vio_se3 = 0;        ///< the metric trajectory, SE(3)-aligned (its scale its own)
  double velocity_rms = 0;       ///< m/s
};

template <class System>
InertialSummary score_inertial(const System& sys, const ImuRun& run, const std::vector<rayslam::StampedPose>& gt,
                               const std::vector<rayslam::StampedPose>& map_frames) {
  using namespace rayslam;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  InertialSummary s;
  const slam::InertialState st = sys.inertial_state();
  s.mode = slam::to_string(st.mode);
  s.status = to_string(st.status);
  s.alignments = st.alignments;
  s.initializations = st.initializations;
  s.chain_breaks = st.chain_breaks;
  s.init_after_s = s.map_scale = s.scale_error = s.gravity_error_deg = s.gravity_error_posalign_deg = s.tilt_rms_deg =
      s.vio_scale_error = s.ate_vio_se3 = s.velocity_rms = nan;
  std::vector<Eigen::Vector3d> est, truth;
  double tilt2 = 0, t_init = nan;
  std::vector<Eigen::Vector3d> v_est, v_true;
  for (const slam::InertialFramePose& f : sys.inertial_frames()) {
    if (f.state.source != slam::InertialSource::visual_inertial) continue;
    if (std::isnan(t_init)) t_init = f.timestamp;
    const synth::BodyKinematics k = run.spline.at(f.timestamp);
    est.push_back(f.state.T_WC.translation());
    truth.push_back((k.T_WB * run.T_BC).translation());
    const Eigen::Vector3d up_est = f.state.T_WB.so3().inverse().act(Eigen::Vector3d::UnitZ());
    const Eigen::Vector3d up_true = k.T_WB.so3().inverse().act(Eigen::Vector3d::UnitZ());
    tilt2 += std::pow(eval::angle_deg(up_est, up_true), 2);
    v_est.push_back(f.state.velocity);
    v_true.push_back(k.v_W);
  }
  s.vi_frames = int(est.size());
  if (s.vi_frames > 0) {
    s.init_after_s = t_init - gt.front().timestamp;
    s.tilt_rms_deg = std::sqrt(tilt2 / s.vi_frames);
  }
  if (s.vi_frames >= 3) {
    s.ate_vio_se3 = eval::ate(est, truth, false).rmse;
    // The estimate's world has the map's yaw: velocities are compared after the trajectory's rigid alignment.
    const lie::SO3d R = eval::align(est, truth, false).so3();
    double v2 = 0;
    for (std::size_t i = 0; i < v_est.size(); ++i) v2 += (R.act(v_est[i]) - v_true[i]).squaredNorm();
    s.velocity_rms = std::sqrt(v2 / double(v_est.size()));
    s.vio_scale_error = std::abs(eval::ate(est, truth, true).scale - 1);
  }
  if (st.mode == slam::InertialMode::running) {
    // The map's true scale and orientation over the initialisation's time span: the map's frame poses then against
    // the truth's (positions for the scale; orientations, and positions as a second measure, for gravity).
    std::vector<Eigen::Vector3d> map_est, map_true;
    Eigen::Matrix3d Rsum = Eigen::Matrix3d::Zero();  // Σ R_true R_mapᵀ over the span's frames
    for (const StampedPose& p : map_frames)
      if (p.timestamp >= st.init_begin - 1e-9 && p.timestamp <= st.init_end + 1e-9) {
        const lie::SE3d T_true = run.spline.at(p.timestamp).T_WB * run.T_BC;
        map_est.push_back(p.T_WC.translation());
        map_true.push_back(T_true.translation());
        Rsum += T_true.rotation_matrix() * p.T_WC.rotation_matrix().transpose();
      }
    s.map_scale = st.initial_scale;
    if (map_est.size() >= 3) {
      const lie::Sim3d A = eval::align(map_est, map_true, true);
      s.scale_error = std::abs(st.initial_scale / A.scale() - 1);
      const Eigen::Vector3d g_true = A.so3().inverse().act(Eigen::Vector3d(0, 0, -1));
      const Eigen::Vector3d g_map = lie::SO3d::from_matrix(Rsum).inverse().act(Eigen::Vector3d(0, 0, -1));
      s.gravity_error_deg = eval::angle_deg(st.gravity_map, g_map);
      s.gravity_error_posalign_deg = eval::angle_deg(st.gravity_map, g_true);
    }
  }
  return s;
}

inline void add_inertial_json(rayslam::io::JsonObject& j, const InertialSummary& s) {
  j.add("inertial_mode", s.mode)
      .add("inertial_status", s.status)
      .add("inertial_initializations", s.initializations)
      .add("inertial_chain_breaks", s.chain_breaks)
      .add("vi_frames", s.vi_frames)
      .fixed("init_after_s", s.init_after_s, 3)
      .fixed("map_scale", s.map_scale, 6)
      .fixed("scale_error", s.scale_error, 6)
      .fixed("gravity_error_deg", s.gravity_error_deg, 4)
      .fixed("gravity_error_posalign_deg", s.gravity_error_posalign_deg, 4)
      .fixed("tilt_rms_deg", s.tilt_rms_deg, 4)
      .fixed("vio_scale_error", s.vio_scale_error, 6)
      .fixed("ate_vio_se3_m", s.ate_vio_se3, 6)
      .fixed("velocity_rms_mps", s.velocity_rms, 5);
}

}  // namespace rayslam_demo
