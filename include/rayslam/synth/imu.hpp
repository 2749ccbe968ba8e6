#pragma once
/// \file imu.hpp
/// Synthetic IMU readings along a real trajectory: a smooth body trajectory fitted to stamped poses (a uniform cubic
/// B-spline, cumulative on SO(3)), whose exact body rates and specific force are sampled at the IMU's rate with white
/// noise and bias random walks at given densities.
///
/// Spline (Qin's cumulative form; Lovegrove et al., "Spline Fusion", BMVC 2013): on segment i, u = (t − t_i)/Δt and
/// control poses (R_k, p_k), k = i−1 … i+2,
///   p(u) = p_{i−1} + Σ_{j=1..3} B̃_j(u)(p_{i−1+j} − p_{i−2+j}),
///   R(u) = R_{i−1} Π_{j=1..3} Exp(B̃_j(u) Ω_j),  Ω_j = Log(R_{i−2+j}ᵀ R_{i−1+j}),
///   B̃_1 = (5 + 3u − 3u² + u³)/6,  B̃_2 = (1 + 3u + 3u² − 2u³)/6,  B̃_3 = u³/6.
/// It is C² in position and rotation, so the body rate ω_B (R⁻¹Ṙ = ω_B^, by the recursion ω ← A_jᵀω + B̃'_j Ω_j with
/// A_j = Exp(B̃_j Ω_j)) and the acceleration are continuous. The spline is the ground truth of a synthetic run (it
/// passes near the control poses, not through them).
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include <Eigen/Core>

#include "rayslam/core/error.hpp"
#include "rayslam/data/stamped_pose.hpp"
#include "rayslam/inertial/imu_types.hpp"
#include "rayslam/lie/se3.hpp"
#include "rayslam/lie/so3.hpp"

namespace rayslam {
namespace synth {

/// Pose, velocity, acceleration (world) and body rate at one time.
struct BodyKinematics {
  lie::SE3d T_WB;
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d a_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d omega_B = Eigen::Vector3d::Zero();
};

class SplineTrajectory {
 public:
  /// Control poses T_WB at times t0 + k·dt (at least 4). Throws rayslam::Error for fewer or dt ≤ 0.
  SplineTrajectory(std::vector<lie::SE3d> control, double t0, double dt)
      : ctrl_(std::move(control)), t0_(t0), dt_(dt) {
    RAYSLAM_CHECK(ctrl_.size() >= 4, "SplineTrajectory: need at least 4 control poses, got " << ctrl_.size());
    RAYSLAM_CHECK(std::isfinite(t0) && std::isfinite(dt) && dt > 0, "SplineTrajectory: need dt > 0, got " << dt);
  }

  /// Fits a spline to stamped poses (sorted, T_WC read as T_WB): control poses every `spacing` seconds, interpolated
  /// from the poses (linear in position, geodesic in rotation). A spacing of several source periods smooths the
  /// motion-capture jitter out of the accelerations.
  static SplineTrajectory fit(const std::vector<StampedPose>& poses, double spacing) {
    RAYSLAM_CHECK(poses.size() >= 2 && spacing > 0, "SplineTrajectory::fit: need 2 poses and spacing > 0");
    const double t0 = poses.front().timestamp, t1 = poses.back().timestamp;
    std::vector<lie::SE3d> ctrl;
    std::size_t k = 0;
    for (double t = t0; t <= t1; t = t0 + spacing * double(ctrl.size())) {
      while (k + 2 < poses.size() && poses[k + 1].timestamp <= t) ++k;
      const StampedPose &a = poses[k], &b = poses[k + 1];
      const double u = std::min(1.0, std::max(0.0, (t - a.timestamp) / (b.timestamp - a.timestamp)));
      const lie::SO3d Ra(a.T_WC.so3()), Rb(b.T_WC.so3());
      const lie::SO3d R = Ra.compose(lie::SO3d::exp(u * Ra.inverse().compose(Rb).log()));
      ctrl.emplace_back(R, (1 - u) * a.T_WC.translation() + u * b.T_WC.translation());
    }
    return SplineTrajectory(std::move(ctrl), t0, spacing);
  }

  /// The times the spline is defined on: [t0 + dt, t0 + (n − 2)·dt].
  double t_begin() const { return t0_ + dt_; }
  double t_end() const { return t0_ + dt_ * double(ctrl_.size() - 2); }

  /// Throws rayslam::Error outside [t_begin, t_end].
  BodyKinematics at(double t) const {
    RAYSLAM_CHECK(t >= t_begin() - 1e-12 && t <= t_end() + 1e-12,
                  "SplineTrajectory: t = " << t << " outside [" << t_begin() << ", " << t_end() << "]");
    const double s = (t - t0_) / dt_;
    std::size_t i = std::size_t(std::floor(s));
    i = std::min(std::max<std::size_t>(i, 1), ctrl_.size() - 3);
    const double u = s - double(i);
    const double B[3] = {(5 + 3 * u - 3 * u * u + u * u * u) / 6, (1 + 3 * u + 3 * u * u - 2 * u * u * u) / 6,
                         u * u * u / 6};
    const double dB[3] = {(3 - 6 * u + 3 * u * u) / 6, (3 + 6 * u - 6 * u * u) / 6, 3 * u * u / 6};
    const double ddB[3] = {(-6 + 6 * u) / 6, (6 - 12 * u) / 6, u};
    BodyKinematics k;
    Eigen::Vector3d p = ctrl_[i - 1].translation();
    lie::SO3d R(ctrl_[i - 1].so3());
    Eigen::Vector3d w = Eigen::Vector3d::Zero();
    for (int j = 0; j < 3; ++j) {
      const lie::SE3d &a = ctrl_[i - 1 + std::size_t(j)], &b = ctrl_[i + std::size_t(j)];
      const Eigen::Vector3d dp = b.translation() - a.translation();
      p += B[j] * dp;
      k.v_W += dB[j] / dt_ * dp;
      k.a_W += ddB[j] / (dt_ * dt_) * dp;
      const Eigen::Vector3d Om = lie::SO3d(a.so3()).inverse().compose(b.so3()).log();
      const lie::SO3d A = lie::SO3d::exp(B[j] * Om);
      R = R.compose(A);
      w = A.matrix().transpose() * w + dB[j] / dt_ * Om;
    }
    k.T_WB = lie::SE3d(R, p);
    k.omega_B = w;
    return k;
  }

 private:
  std::vector<lie::SE3d> ctrl_;
  double t0_, dt_;
};

/// IMU readings every 1/rate_hz seconds over the spline's span: gyro ω_B + b_g + η_g, accelerometer
/// R_WBᵀ(a_W − g) + b_a + η_a, with η white at the noise densities (σ·√rate per sample) and the biases a random walk
/// from `initial` (b += σ_w·√δt·N(0, I) after each sample). `biases` (optional) receives the true bias at each sample.
inline std::vector<inertial::ImuSample<double>> imu_samples(const SplineTrajectory& traj, double rate_hz,
                                                           const inertial::ImuNoise& noise,
                                                           const inertial::ImuBias<double>& initial,
                                                           const Eigen::Vector3d& gravity, std::uint64_t seed,
                                                           std::vector<inertial::ImuBias<double>>* biases = nullptr,
                                                           bool noisy = true) {
  RAYSLAM_CHECK(std::isfinite(rate_hz) && rate_hz > 0, "imu_samples: rate must be > 0, got " << rate_hz);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0, 1);
  auto n3 = [&] { return Eigen::Vector3d(g(rng), g(rng), g(rng)); };
  const double dt = 1.0 / rate_hz;
  const double sg = noisy ? noise.gyro_noise_density / std::sqrt(dt) : 0.0;
  const double sa = noisy ? noise.accel_noise_density / std::sqrt(dt) : 0.0;
  const double wg = noisy ? noise.gyro_random_walk * std::sqrt(dt) : 0.0;
  const double wa = noisy ? noise.accel_random_walk * std::sqrt(dt) : 0.0;
  inertial::ImuBias<double> b = initial;
  std::vector<inertial::ImuSample<double>> out;
  if (biases) biases->clear();
  for (std::size_t k = 0;; ++k) {
    const double t = traj.t_begin() + double(k) * dt;
    if (t > traj.t_end()) break;
    const BodyKinematics x = traj.at(t);
    inertial::ImuSample<double> s;
    s.t = t;
    s.gyro = x.omega_B + b.gyro + sg * n3();
    s.accel = x.T_WB.rotation_matrix().transpose() * (x.a_W - gravity) + b.accel + sa * n3();
    out.push_back(s);
    if (biases) biases->push_back(b);
    b.gyro += wg * n3();
    b.accel += wa * n3();
  }
  return out;
}

/// The readings that come with each frame, as a camera driver hands them over: out[f] holds those in
/// (frame_t[f − 1], frame_t[f]], and out[0] those of the `lead` seconds before the first frame (the IMU chain then
/// starts before it). frame_t must be sorted; readings after the last frame are left out.
inline std::vector<std::vector<inertial::ImuSample<double>>> readings_per_frame(
    const std::vector<inertial::ImuSample<double>>& samples, const std::vector<double>& frame_t, double lead) {
  std::vector<std::vector<inertial::ImuSample<double>>> out(frame_t.size());
  std::size_t s = 0;
  if (!frame_t.empty())
    while (s < samples.size() && samples[s].t < frame_t.front() - lead) ++s;
  for (std::size_t f = 0; f < frame_t.size(); ++f)
    for (; s < samples.size() && samples[s].t <= frame_t[f]; ++s) out[f].push_back(samples[s]);
  return out;
}

}  // namespace synth
}  // namespace rayslam
