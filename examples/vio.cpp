// rayslam-vio — monocular visual–inertial odometry on synthetic data along a real trajectory: the motion is a spline
// through EuRoC's ground truth (synth/imu.hpp), the IMU an ADIS16448 at 200 Hz (its datasheet noise, biases walking
// from an offset), and the vision a monocular odometry whose relative poses between keyframes carry noise and an
// unknown scale (the map of a MASt3R-style front end). The first seconds initialise the inertial state
// (inertial/vi_alignment.hpp: scale, gravity, velocities, biases); from there a fixed-lag smoother
// (inertial/vi_smoother.hpp) runs on the IMU and the metric relative poses. Prints the ATE of the VIO (SE(3)
// alignment: the scale is the estimate's own) beside the monocular odometry's (Sim(3) alignment).
// rayslam-vio [--trajectory FILE] [--start S] [--seconds S] [--keyframe-every S] [--init-seconds S] [--scale S]
//             [--rot-noise DEG] [--pos-noise M] [--window K] [--seed S]
// The last stdout line is JSON: keyframes, init_keyframes, scale_error (|s/s_true − 1|), gravity_error_deg (against
// the odometry world at its first keyframe; the odometry drifts from it), accel_bias_error,
// gyro_bias_error, tilt_rms_deg (the VIO's roll/pitch error: gravity's direction in the body frame), ate_vio_se3_m,
// ate_vo_sim3_m, smoother_ms, status.
// Exit codes: 0 initialised and run; 1 bad arguments or input; 2 the motion did not determine scale and gravity.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "rayslam/eval/align.hpp"
#include "rayslam/inertial/vi_alignment.hpp"
#include "rayslam/inertial/vi_smoother.hpp"
#include "rayslam/io/command_line.hpp"
#include "rayslam/io/json.hpp"
#include "rayslam/io/trajectory.hpp"
#include "rayslam/synth/euroc_rig.hpp"
#include "rayslam/synth/imu.hpp"

using namespace rayslam;
using namespace rayslam::inertial;


int main(int argc, char** argv) {
  try {
    std::string trajectory;
    double start = 1.0, seconds = 60.0, every = 0.25, init_seconds = 10.0, scale = 0.37, rot_deg = 0.1, pos_m = 0.002;
    int window = 10;
    long long seed = 1;
    io::CommandLine cl("rayslam-vio",
                       "rayslam-vio [--trajectory FILE] [--start S] [--seconds S] [--keyframe-every S] "
                       "[--init-seconds S] [--scale S] [--rot-noise DEG] [--pos-noise M] [--window K] [--seed S]\n");
    cl.text("--trajectory", &trajectory)
        .real("--start", &start, 0.0, 1e6)
        .real("--seconds", &seconds, 1.0, 1e6)
        .real("--keyframe-every", &every, 0.02, 10.0)
        .real("--init-seconds", &init_seconds, 0.5, 1e6)
        .real("--scale", &scale, 1e-3, 1e3)
        .real("--rot-noise", &rot_deg, 0.0, 10.0)
        .real("--pos-noise", &pos_m, 0.0, 1.0)
        .integer("--window", &window, 2, 1000)
        .integer("--seed", &seed, 0, 1LL << 53);
    if (!cl.parse(argc, argv)) return 0;
    RAYSLAM_CHECK(init_seconds < seconds, "--init-seconds " << init_seconds << " must be below --seconds " << seconds);
    if (trajectory.empty())
      trajectory = std::string(RAYSLAM_SOURCE_DIR) + "/../shared/data/trajectories/euroc/droid_slam_20hz/MH_01_easy.txt";
    const synth::SplineTrajectory tr = synth::SplineTrajectory::fit(io::read_trajectory(trajectory), 0.1);
    const double t0 = tr.t_begin() + start;
    RAYSLAM_CHECK(t0 + seconds <= tr.t_end(), trajectory << ": " << tr.t_end() - tr.t_begin() << " s of motion, "
                                                         << start + seconds << " s asked for");
    const ImuNoise noise = ImuNoise::adis16448();
    const Eigen::Vector3d gravity(0, 0, -9.81);
    ImuBias<double> b0;
    b0.accel = Eigen::Vector3d(0.05, -0.08, 0.1);
    b0.gyro = Eigen::Vector3d(0.003, -0.002, 0.004);
    std::vector<ImuBias<double>> true_bias;
    const auto samples = synth::imu_samples(tr, 200.0, noise, b0, gravity, std::uint64_t(seed), &true_bias);

    // Keyframes; the monocular odometry: noisy relative camera poses, translations in units of 1/scale metres,
    // chained from an arbitrary world frame.
    const int K = int(std::floor(seconds / every)) + 1, M = int(std::floor(init_seconds / every)) + 1;
    const lie::SE3d T_BC = synth::euroc_T_BC(0), T_CB = T_BC.inverse();
    std::mt19937_64 rng(std::uint64_t(seed) + 1);
    std::normal_distribution<double> n01(0, 1);
    auto n3 = [&] { return Eigen::Vector3d(n01(rng), n01(rng), n01(rng)); };
    const std::size_t nk = static_cast<std::size_t>(K);
    std::vector<double> t(nk);
    std::vector<lie::SE3d> T_WB(nk), Z(nk), V(nk);
    for (int k = 0; k < K; ++k) {
      t[std::size_t(k)] = t0 + every * k;
      T_WB[std::size_t(k)] = tr.at(t[std::size_t(k)]).T_WB;
    }
    V[0] = lie::SE3d(lie::SO3d::exp(Eigen::Vector3d(0.7, -0.4, 2.1)), Eigen::Vector3d(3, -1, 0.5));
    for (int k = 1; k < K; ++k) {
      const lie::SE3d Zc = (T_WB[std::size_t(k - 1)] * T_BC).inverse() * (T_WB[std::size_t(k)] * T_BC);
      Eigen::Matrix<double, 6, 1> xi;
      xi << pos_m * n3(), rot_deg * M_PI / 180 * n3();
      const lie::SE3d noisy = lie::SE3d::exp(xi) * Zc;
      Z[std::size_t(k)] = lie::SE3d(noisy.so3(), noisy.translation() / scale);
      V[std::size_t(k)] = V[std::size_t(k - 1)] * Z[std::size_t(k)];
    }
    auto preintegrate = [&](int k, const ImuBias<double>& b) {  // keyframe k − 1 → k, midpoint steps
      ImuPreintegration<double> pre(noise, b);
      ImuIntervalOptions mid;
      mid.integration = ImuIntegration::midpoint;
      RAYSLAM_CHECK(pre.integrate(samples, t[std::size_t(k - 1)], t[std::size_t(k)], mid) == Status::ok,
                    "the IMU readings do not cover keyframes " << k - 1 << " to " << k);
      return pre;
    };

    // 1. Initialisation on the first M keyframes.
    ViAlignmentInput in;
    in.T_CB = T_CB;
    for (int k = 0; k < M; ++k) {
      in.T_WC.push_back(V[std::size_t(k)]);
      if (k > 0) in.imu.push_back(preintegrate(k, ImuBias<double>()));
    }
    ViAlignmentOptions ao;
    ao.visual_position_sigma = std::max(pos_m, 1e-4) / scale;  // the odometry's noise, in map units
    ao.visual_rotation_sigma = std::max(rot_deg, 0.01) * M_PI / 180;
    const ViAlignment a = align_visual_inertial(in, ao);
    const double scale_error = std::abs(a.scale / scale - 1);
    const lie::SO3d R_true = V[0].so3().compose((T_WB[0] * T_BC).so3().inverse());  // true world → odometry world
    const double gravity_error = eval::angle_deg(a.gravity_W, R_true.act(gravity));
    std::fprintf(stderr,
                 "rayslam-vio: initialised on %d keyframes (%.1f s): %s, scale %.4f (true %.4f, error %.2f %%, "
                 "std %.2f %%), gravity error %.3f° (std %.3f°)\n",
                 M, init_seconds, to_string(a.status), a.scale, scale, 100 * scale_error, 100 * a.scale_std / a.scale,
                 gravity_error, a.gravity_std_deg);
    io::JsonObject j;
    j.add("keyframes", K).add("init_keyframes", M).fixed("scale_error", scale_error, 6)
        .fixed("gravity_error_deg", gravity_error, 4);
    if (a.status != Status::ok) {
      j.add("status", std::string("init_") + to_string(a.status));
      std::printf("%s\n", j.str().c_str());
      return 2;
    }

    // 2. The smoother from the last initialisation keyframe, in the metric gravity-aligned world.
    ViSmootherOptions so;
    so.window = window;
    so.gravity = gravity;
    ViSmoother sm(noise, so);
    ViKeyframe k0;
    k0.id = M - 1;
    k0.t = t[std::size_t(M - 1)];
    k0.x.pose = a.to_metric(V[std::size_t(M - 1)]) * T_CB;
    k0.x.velocity = a.R_gW().act(a.velocities.back());
    k0.b = a.bias;
    Mat15 info = Mat15::Zero();  // the initialisation's own uncertainty, roughly: 1 cm, 0.5°, 5 cm/s, biases
    Eigen::Matrix<double, 15, 1> sd;
    sd << Eigen::Vector3d::Constant(0.01), Eigen::Vector3d::Constant(0.5 * M_PI / 180), Eigen::Vector3d::Constant(0.05),
        Eigen::Vector3d::Constant(0.05), Eigen::Vector3d::Constant(0.002);
    info.diagonal() = sd.cwiseInverse().cwiseAbs2();
    sm.start(k0, info);
    std::vector<Eigen::Vector3d> vio, vio_true, vo, vo_true;
    vio.push_back(k0.x.pose.translation()), vio_true.push_back(T_WB[std::size_t(M - 1)].translation());
    // Tilt: the angle between the estimated and the true "up" in the body frame (gravity's direction as the VIO
    // sees it; yaw is unobservable and not in it).
    auto tilt_deg = [&](const lie::SE3d& est, const lie::SE3d& truth) {
      return eval::angle_deg(est.so3().inverse().act(Eigen::Vector3d::UnitZ()),
                             truth.so3().inverse().act(Eigen::Vector3d::UnitZ()));
    };
    double tilt2 = 0;
    Eigen::Matrix<double, 6, 1> w;  // the edges' information: the odometry's noise, metric
    w << Eigen::Vector3d::Constant(1 / std::max(pos_m, 1e-4)), Eigen::Vector3d::Constant(180 / (M_PI * std::max(rot_deg, 0.01)));
    double smoother_s = 0;
    for (int k = M; k < K; ++k) {
      graph::PoseEdge e;
      e.a = k - 1, e.b = k;
      e.Z = T_BC * lie::SE3d(Z[std::size_t(k)].so3(), a.scale * Z[std::size_t(k)].translation()) * T_CB;
      e.sqrt_information = w.asDiagonal();
      e.information = e.sqrt_information * e.sqrt_information;
      const ImuPreintegration<double> pre = preintegrate(k, sm.newest().b);
      const auto c0 = std::chrono::steady_clock::now();
      sm.add(k, t[std::size_t(k)], pre, {e});
      smoother_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - c0).count();
      vio.push_back(sm.newest().x.pose.translation());
      vio_true.push_back(T_WB[std::size_t(k)].translation());
      tilt2 += std::pow(tilt_deg(sm.newest().x.pose, T_WB[std::size_t(k)]), 2);
    }
    for (int k = M - 1; k < K; ++k) {
      vo.push_back(V[std::size_t(k)].translation());
      vo_true.push_back((T_WB[std::size_t(k)] * T_BC).translation());
    }
    const eval::Ate ate_vio = eval::ate(vio, vio_true, false), ate_vo = eval::ate(vo, vo_true, true);
    const ViKeyframe& last = sm.newest();
    const ImuBias<double>& bt = true_bias[std::size_t(std::lround((last.t - tr.t_begin()) * 200.0))];
    std::fprintf(stderr, "rayslam-vio: %d keyframes over %.0f s: ATE %.4f m (VIO, SE(3)), %.4f m (monocular, Sim(3)); "
                         "%.3f ms per smoother update\n",
                 K - M + 1, seconds - init_seconds, ate_vio.rmse, ate_vo.rmse, 1e3 * smoother_s / (K - M));
    j.fixed("accel_bias_error", (last.b.accel - bt.accel).norm(), 5)
        .fixed("gyro_bias_error", (last.b.gyro - bt.gyro).norm(), 6)
        .fixed("tilt_rms_deg", std::sqrt(tilt2 / (K - M)), 4)
        .fixed("ate_vio_se3_m", ate_vio.rmse, 5)
        .fixed("ate_vo_sim3_m", ate_vo.rmse, 5)
        .fixed("smoother_ms", 1e3 * smoother_s / (K - M), 3)
        .add("status", "ok");
    std::printf("%s\n", j.str().c_str());
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "rayslam-vio: %s\n", e.what());
    std::printf("%s\n", io::JsonObject().add("status", "error").add("error", e.what()).str().c_str());
    return 1;
  }
}
