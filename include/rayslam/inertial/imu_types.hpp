#pragma once
/// \file imu_types.hpp
/// What the inertial code passes around: IMU samples, sensor biases, noise densities and the navigation state.
///
/// Conventions (the whole inertial folder):
///  * The body frame B is the IMU's. A gyroscope measures ω̃ = ω_B + b_g + η_g (body rate), an accelerometer the
///    specific force ã = R_WBᵀ(a_W − g_W) + b_a + η_a, with g_W the gravity vector in the world frame
///    (e.g. (0, 0, −9.81) for a z-up world).
///  * Bias vectors are ordered [accelerometer(3), gyroscope(3)] (GTSAM's imuBias::ConstantBias order).
///  * 9-vectors of the preintegrated delta and of the IMU residual are ordered [rotation(3), position(3),
///    velocity(3)] (GTSAM's NavState order); the rotation row is the right-perturbation of ΔR in its own frame,
///    position and velocity rows are additive in the frame of the first keyframe (Forster et al. 2017, §VI).
///  * Poses are T_WB as lie::SE3 with the library's left update; velocities are world-frame, additive.
#include <cmath>
#include <string>

#include <Eigen/Core>

#include "rayslam/core/error.hpp"
#include "rayslam/core/hd.hpp"
#include "rayslam/lie/se3.hpp"

namespace rayslam {
namespace inertial {

/// One IMU reading at time t (seconds; always double, so Unix-epoch stamps keep their microseconds under float S).
template <class S>
struct ImuSample {
  double t = 0.0;
  Eigen::Matrix<S, 3, 1> gyro = Eigen::Matrix<S, 3, 1>::Zero();   ///< rad/s
  Eigen::Matrix<S, 3, 1> accel = Eigen::Matrix<S, 3, 1>::Zero();  ///< m/s², specific force
};

/// Accelerometer and gyroscope biases.
template <class S>
struct ImuBias {
  using Vec3 = Eigen::Matrix<S, 3, 1>;
  Vec3 accel = Vec3::Zero();
  Vec3 gyro = Vec3::Zero();

  RAYSLAM_HD Eigen::Matrix<S, 6, 1> vector() const {
    Eigen::Matrix<S, 6, 1> v;
    v << accel, gyro;
    return v;
  }
  RAYSLAM_HD static ImuBias from_vector(const Eigen::Matrix<S, 6, 1>& v) {
    ImuBias b;
    b.accel = v.template head<3>();
    b.gyro = v.template tail<3>();
    return b;
  }
};

/// Continuous-time noise of the IMU, isotropic per sensor (the four numbers of a datasheet or a Kalibr imu.yaml).
/// A white-noise density σ gives a discrete standard deviation σ/√Δt per sample; a random walk σ_w gives a bias
/// change with covariance σ_w²·Δt over Δt.
struct ImuNoise {
  double gyro_noise_density = 0.0;   ///< rad/s/√Hz
  double accel_noise_density = 0.0;  ///< m/s²/√Hz
  double gyro_random_walk = 0.0;     ///< rad/s²/√Hz
  double accel_random_walk = 0.0;    ///< m/s³/√Hz

  /// EuRoC's ADIS16448 datasheet values (as in the dataset's sensor.yaml).
  static ImuNoise adis16448() { return {1.6968e-4, 2.0e-3, 1.9393e-5, 3.0e-3}; }

  /// Throws rayslam::Error unless every density is finite and positive (a zero density makes the factor's
  /// information infinite).
  void check(const char* where) const {
    auto ok = [](double v) { return std::isfinite(v) && v > 0.0; };
    RAYSLAM_CHECK(ok(gyro_noise_density) && ok(accel_noise_density) && ok(gyro_random_walk) &&
                      ok(accel_random_walk),
                  where << ": IMU noise densities must be finite and > 0, got gyro " << gyro_noise_density
                        << ", accel " << accel_noise_density << ", gyro random walk " << gyro_random_walk
                        << ", accel random walk " << accel_random_walk);
  }

  /// Covariance of b_j − b_i over dt seconds, [accel, gyro] order.
  template <class S>
  Eigen::Matrix<S, 6, 6> bias_walk_covariance(double dt) const {
    Eigen::Matrix<S, 6, 6> c = Eigen::Matrix<S, 6, 6>::Zero();
    c.diagonal() << Eigen::Matrix<S, 3, 1>::Constant(S(accel_random_walk * accel_random_walk * dt)),
        Eigen::Matrix<S, 3, 1>::Constant(S(gyro_random_walk * gyro_random_walk * dt));
    return c;
  }
};

/// Pose T_WB and world-frame velocity of the body.
template <class S>
struct NavState {
  lie::SE3<S> pose;
  Eigen::Matrix<S, 3, 1> velocity = Eigen::Matrix<S, 3, 1>::Zero();
};

}  // namespace inertial
}  // namespace rayslam
