#pragma once
/// \file inertial_config.hpp
/// What slam::System needs to use IMU readings (SystemConfig::inertial) and what it reports from them
/// (FrameResult::inertial, System::inertial_state()). The estimation itself is slam/inertial_tracker.hpp.
#include <string>
#include <vector>

#include <Eigen/Core>

#include "rayslam/core/status.hpp"
#include "rayslam/inertial/imu_types.hpp"
#include "rayslam/inertial/preintegration.hpp"
#include "rayslam/inertial/vi_alignment.hpp"
#include "rayslam/inertial/vi_smoother.hpp"
#include "rayslam/lie/se3.hpp"
#include "rayslam/lie/sim3.hpp"

namespace rayslam {
namespace slam {

/// The IMU and how the system uses it. Only read once System::process receives IMU readings; `noise` has no
/// default (the sensor's datasheet or Kalibr imu.yaml: ImuNoise::adis16448() is EuRoC's), and the first readings
/// with a zero or negative density are an error.
struct InertialConfig {
  inertial::ImuNoise noise;
  lie::SE3d T_BC;                   ///< the camera in the IMU body frame (metric; EuRoC's sensor.yaml T_BS)
  double gravity_magnitude = 9.81;  ///< m/s²; the gravity-aligned world has gravity along −z
  /// A tracked frame becomes an inertial state (a keyframe of the inertial estimation, not of the map) once this
  /// long has passed since the previous state.
  double state_interval = 0.25;
  /// Initialisation: once the states since the IMU chain began span init_seconds (and number init_min_states),
  /// inertial::align_visual_inertial runs on each new state until it succeeds; states older than init_max_seconds
  /// leave its window (a long hover before the motion does not weigh it down, and the map's scale drifts less within it).
  double init_seconds = 4.0;
  int init_min_states = 8;
  double init_max_seconds = 8.0;
  /// While running, the alignment runs again every rescale_interval seconds (0: never) over the states of the last
  /// rescale_window_seconds, and a result that determines the scale becomes the scale of the visual edges that
  /// follow: a monocular map's scale drifts (5 % over MH_01's first 30 s for the synthetic dense front end).
  double rescale_interval = 2.0;
  double rescale_window_seconds = 8.0;
  /// The visual map's noise: standard deviations of keyframe positions (map units) and rotations (radians), for the
  /// alignment's position/rotation corrections and the smoother's relative-pose edges (positions made metric by the
  /// recovered scale). The dense front end on its synthetic predictions is at about this level.
  double visual_position_sigma = 0.004;
  double visual_rotation_sigma = 0.1 * 3.14159265358979323846 / 180;
  /// The relative standard deviation of the length of a visual step in the smoother (the map's scale drift between
  /// rescalings): along the motion a visual edge's position sigma grows by this times the step's length.
  double visual_scale_drift = 0.05;
  /// Standard deviations of the smoother's start from the initialisation: position (m), rotation (rad), velocity
  /// (m/s), accelerometer bias (m/s²), gyroscope bias (rad/s).
  double start_position_sigma = 0.01, start_rotation_sigma = 0.5 * 3.14159265358979323846 / 180;
  double start_velocity_sigma = 0.05, start_accel_bias_sigma = 0.05, start_gyro_bias_sigma = 0.002;
  /// How readings become preintegrated deltas: midpoint steps; a gap above interval.max_gap between readings (or
  /// readings at interval.gyro_range / accel_range: saturation) breaks the IMU chain.
  inertial::ImuIntervalOptions interval = [] {
    inertial::ImuIntervalOptions o;
    o.integration = inertial::ImuIntegration::midpoint;
    return o;
  }();
  /// While tracking is lost, frames get the IMU's prediction from the newest keyframe for at most this long.
  double max_inertial_only_seconds = 1.0;
  inertial::ViAlignmentOptions alignment;  ///< its position/rotation sigmas and gravity magnitude are set from above
  inertial::ViSmootherOptions smoother;    ///< its gravity is set from gravity_magnitude
};

enum class InertialMode {
  off,           ///< no IMU readings received yet (the vision-only system)
  initializing,  ///< collecting keyframes on an unbroken IMU chain, trying the visual–inertial alignment
  running        ///< initialised: the smoother runs on every new keyframe
};
inline const char* to_string(InertialMode m) {
  switch (m) {
    case InertialMode::off: return "off";
    case InertialMode::initializing: return "initializing";
    case InertialMode::running: return "running";
  }
  return "?";
}

/// Where a frame's inertial estimate comes from.
enum class InertialSource {
  none,             ///< no estimate: not initialised, or the IMU chain is broken
  visual_inertial,  ///< the smoother's newest keyframe and the visual pose relative to it; velocity from the IMU
  inertial_only     ///< tracking lost: the IMU's prediction from the newest keyframe (max_inertial_only_seconds)
};
inline const char* to_string(InertialSource s) {
  switch (s) {
    case InertialSource::none: return "none";
    case InertialSource::visual_inertial: return "visual_inertial";
    case InertialSource::inertial_only: return "inertial_only";
  }
  return "?";
}

/// A frame's metric state in the gravity-aligned world (z up, gravity −z; the yaw is the visual map's).
struct InertialFrame {
  InertialSource source = InertialSource::none;
  lie::SE3d T_WB;                                        ///< the IMU body
  lie::SE3d T_WC;                                        ///< the camera (T_WB·T_BC)
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();    ///< world frame, m/s
  inertial::ImuBias<double> bias;
};

struct InertialFramePose {
  int frame = 0;
  double timestamp = 0;
  InertialFrame state;
};

/// One state of the smoother's window.
struct InertialKeyframe {
  int frame = -1;  ///< the frame it was made at
  double timestamp = 0;
  lie::SE3d T_WB;
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();
  inertial::ImuBias<double> bias;
};

struct InertialState {
  InertialMode mode = InertialMode::off;
  /// The latest event: ok; degenerate (the last alignment could not fix scale and gravity: more motion needed);
  /// data_gap or saturated (the IMU chain broke: the system fell back to vision alone until re-initialised).
  Status status = Status::ok;
  double scale = 1.0;  ///< running: metres per map unit, as last estimated (the initialisation, then rescaling)
  double initial_scale = 1.0;             ///< running: the initialisation's
  double init_begin = 0, init_end = 0;    ///< running: the time span of the states the initialisation used
  int rescales = 0, rescales_ok = 0;      ///< rescaling alignments run, and those that determined the scale
  double scale_std = 0, gravity_std_deg = 0;  ///< the initialisation's
  Eigen::Vector3d gravity_map = Eigen::Vector3d::Zero();  ///< running: gravity in the map's world frame
  /// running: the map's world into the gravity-aligned metric one as of the initialisation (p ↦ s·R·p; the
  /// smoother's estimates depart from it as the map drifts).
  lie::Sim3d T_gW;
  std::vector<InertialKeyframe> window;  ///< the smoother's keyframes, oldest first
  int alignments = 0;       ///< alignment attempts
  int initializations = 0;  ///< successful ones (more than one after a chain break)
  int chain_breaks = 0;     ///< gaps or saturations that broke the IMU chain
  long long samples = 0;           ///< IMU readings accepted
  long long rejected_samples = 0;  ///< readings dropped: non-finite, or not after the previous reading
  std::string last_rejection;      ///< why the latest reading was dropped
};

}  // namespace slam
}  // namespace rayslam
