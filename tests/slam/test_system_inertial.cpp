// slam::System with IMU readings: initialisation to a metric, gravity-aligned state on a synthetic visual–inertial
// run (noise-free predictions at an unknown scale, so that the inertial pipeline's own error shows; the noisy dense
// front end along EuRoC is the rayslam-demo --imu program cases), the vision-only system unchanged without readings, and bad input
// (non-finite and out-of-order readings, a gap in the readings, frame times that do not increase, an unusable IMU
// configuration).
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/eval/align.hpp"
#include "rayslam/residual/models.hpp"
#include "rayslam/slam/system.hpp"
#include "rayslam/synth/euroc_rig.hpp"
#include "rayslam/synth/imu.hpp"
#include "rayslam/synth/network.hpp"

using namespace rayslam;
using lie::SE3d;

namespace {

using Sys = slam::System<synth::Network, residual::RayDistance<double>>;
constexpr int W = 128, H = 96;
constexpr double kUnits = 0.5;    // the map's unit: half a metre per metre (the true scale is 2 m per unit)
constexpr double kFrameDt = 0.1;  // 10 Hz frames

/// A body that sways on all three axes and turns a little (accelerations of ≈ 1 m/s²: enough for the IMU to fix the
/// scale within seconds), as stamped poses every 50 ms over `seconds`.
std::vector<StampedPose> swaying_body(double seconds) {
  std::vector<StampedPose> v;
  for (double t = 0; t <= seconds + 1e-9; t += 0.05) {
    const Eigen::Vector3d p(0.5 * std::sin(1.3 * t), 0.3 * std::sin(1.7 * t + 0.4), 0.2 * std::sin(2.1 * t + 1.0));
    const Eigen::Vector3d w(0.12 * std::sin(0.9 * t), 0.1 * std::sin(1.1 * t + 0.3), 0.25 * std::sin(0.5 * t));
    v.push_back({t, SE3d(lie::SO3d::exp(w), p)});
  }
  return v;
}

struct Run {
  synth::SplineTrajectory spline;
  SE3d T_BC;
  inertial::ImuNoise noise = inertial::ImuNoise::adis16448();
  std::vector<double> t;                                      ///< frame times
  std::vector<SE3d> camera;                                   ///< true camera poses
  std::vector<std::vector<inertial::ImuSample<double>>> imu;  ///< readings in (t_{f−1}, t_f]
};

Run make_run(double seconds) {
  Run r{synth::SplineTrajectory::fit(swaying_body(seconds + 1.0), 0.1), synth::euroc_T_BC(0),
        inertial::ImuNoise::adis16448(), {}, {}, {}};
  for (double t = r.spline.t_begin() + 0.2; t < r.spline.t_begin() + 0.2 + seconds; t += kFrameDt) {
    r.t.push_back(t);
    r.camera.push_back(r.spline.at(t).T_WB * r.T_BC);
  }
  inertial::ImuBias<double> b0;
  b0.accel = Eigen::Vector3d(0.05, -0.08, 0.1);
  b0.gyro = Eigen::Vector3d(0.003, -0.002, 0.004);
  const auto all = synth::imu_samples(r.spline, 200.0, r.noise, b0, Eigen::Vector3d(0, 0, -9.81), 5u);
  r.imu = synth::readings_per_frame(all, r.t, 0.1);
  return r;
}

synth::Predictor make_predictor(const Run& r) {
  std::vector<Eigen::Vector3d> c;
  for (const SE3d& p : r.camera) c.push_back(p.translation());
  return synth::Predictor(synth::Scene::around(c, 3, 1.5), synth::ImagingModel::pinhole(W, H, 0.8 * W),
                          synth::NoiseModel::none(), 3);
}

slam::SystemConfig vi_config(const Run& r) {
  slam::SystemConfig cfg;
  cfg.width = W;
  cfg.height = H;
  cfg.feature_stride = 8;
  cfg.inertial.noise = r.noise;
  cfg.inertial.T_BC = r.T_BC;
  return cfg;
}

double angle_deg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b)) * 180 / M_PI;
}

}  // namespace

TEST_CASE("System with IMU readings: a metric, gravity-aligned state from an exact map at an unknown scale") {
  const Run r = make_run(14.0);
  const synth::Predictor pred = make_predictor(r);
  synth::Network net(pred, r.camera, kUnits);
  Sys sys(net, vi_config(r));
  std::vector<Eigen::Vector3d> est, truth, v_est, v_true, map_init, truth_init;
  double tilt2 = 0;
  int vi = 0;
  std::vector<slam::FrameResult> results;
  for (std::size_t f = 0; f < r.t.size(); ++f) {
    const slam::FrameResult fr = sys.process(int(f), r.t[f], r.imu[f]);
    results.push_back(fr);
    REQUIRE(fr.keyframe >= 0);
    if (fr.inertial.source != slam::InertialSource::visual_inertial) {
      CHECK(vi == 0);  // once initialised, every tracked frame has its estimate
      continue;
    }
    ++vi;
    const synth::BodyKinematics k = r.spline.at(r.t[f]);
    est.push_back(fr.inertial.T_WC.translation());
    truth.push_back(r.camera[f].translation());
    CHECK((fr.inertial.T_WB * r.T_BC).params().isApprox(fr.inertial.T_WC.params(), 1e-12));
    const Eigen::Vector3d up(0, 0, 1);
    tilt2 += std::pow(angle_deg(fr.inertial.T_WB.so3().inverse().act(up), k.T_WB.so3().inverse().act(up)), 2);
    v_est.push_back(fr.inertial.velocity);
    v_true.push_back(k.v_W);
  }
  const slam::InertialState st = sys.inertial_state();
  MESSAGE("frames with a visual-inertial estimate: " << vi << " of " << r.t.size() << ", initial scale "
                                                     << st.initial_scale << " (true " << 1 / kUnits << "), scale "
                                                     << st.scale << ", " << st.alignments << " alignments");
  REQUIRE(st.mode == slam::InertialMode::running);
  // The map's true scale over the initialisation's span: its frames there aligned to the truth.
  for (std::size_t f = 0; f < r.t.size(); ++f)
    if (r.t[f] >= st.init_begin - 1e-9 && r.t[f] <= st.init_end + 1e-9) {
      map_init.push_back(results[f].T_WC.translation());
      truth_init.push_back(r.camera[f].translation());
    }
  const double true_scale = eval::align(map_init, truth_init, true).scale();
  CHECK(st.initializations == 1);
  CHECK(st.chain_breaks == 0);
  CHECK(st.rejected_samples == 0);
  CHECK(st.init_end - st.init_begin >= vi_config(r).inertial.init_seconds - 1e-9);
  std::vector<Eigen::Vector3d> map_all, truth_all;
  for (std::size_t f = 0; f < r.t.size(); ++f) {
    map_all.push_back(results[f].T_WC.translation());
    truth_all.push_back(r.camera[f].translation());
  }
  const eval::Ate map_ate = eval::ate(map_all, truth_all, true);
  MESSAGE("the map's true scale over the initialisation's span: " << true_scale << ", over the run "
                                                                   << map_ate.scale << ", map ATE (Sim(3)) " << map_ate.rmse << " m");
  CHECK(std::abs(st.initial_scale / true_scale - 1) < 0.01);
  CHECK(std::abs(st.scale / true_scale - 1) < 0.01);
  CHECK(int(st.window.size()) >= 2);
  REQUIRE(vi >= 40);
  // The metric trajectory: its own scale within 0.5 % of the truth, 5 mm after a rigid alignment (the world's yaw
  // is the map's; velocities compared after the same alignment).
  const lie::Sim3d A = eval::align(est, truth, true);
  const lie::Sim3d R = eval::align(est, truth, false);
  double v2 = 0;
  for (std::size_t i = 0; i < v_est.size(); ++i) v2 += (R.so3().act(v_est[i]) - v_true[i]).squaredNorm();
  const double tilt = std::sqrt(tilt2 / vi), v_rms = std::sqrt(v2 / vi);
  const eval::Ate ate = eval::ate(est, truth, false);
  MESSAGE("tilt " << tilt << " deg RMS, velocity " << v_rms << " m/s RMS, trajectory scale " << A.scale()
                  << ", ATE (SE(3)) " << ate.rmse << " m");
  CHECK(tilt < 0.2);
  CHECK(v_rms < 0.02);
  CHECK(std::abs(A.scale() - 1) < 0.005);
  CHECK(ate.rmse < 0.005);
  // The gravity in the map's frame against the truth's, through the map's alignment to the truth at its scale.
  CHECK(angle_deg(st.gravity_map, st.T_gW.so3().inverse().act(Eigen::Vector3d(0, 0, -1))) < 1e-6);
  CHECK(st.gravity_map.norm() == doctest::Approx(9.81).epsilon(1e-9));
}

TEST_CASE("System without IMU readings: the vision-only system, bit for bit") {
  const Run r = make_run(3.0);
  const synth::Predictor pred = make_predictor(r);
  synth::Network n1(pred, r.camera, kUnits), n2(pred, r.camera, kUnits);
  Sys a(n1, vi_config(r)), b(n2, vi_config(r));
  for (std::size_t f = 0; f < r.t.size(); ++f) {
    const slam::FrameResult ra = a.process(int(f), r.t[f]);
    const slam::FrameResult rb = b.process(int(f), r.t[f], {});
    CHECK(ra.outcome == rb.outcome);
    CHECK(ra.keyframe == rb.keyframe);
    CHECK(ra.T_WC.params() == rb.T_WC.params());
    CHECK(rb.inertial.source == slam::InertialSource::none);
  }
  CHECK(b.inertial_state().mode == slam::InertialMode::off);
  CHECK(b.inertial_frames().empty());
}

TEST_CASE("System with IMU readings: bad readings are dropped and counted, bad frame times and configs are errors") {
  const Run r = make_run(2.0);
  const synth::Predictor pred = make_predictor(r);
  synth::Network net(pred, r.camera, kUnits);

  SUBCASE("zero noise density: an error on the first readings, the system still usable without them") {
    slam::SystemConfig cfg = vi_config(r);
    cfg.inertial.noise.accel_noise_density = 0;
    Sys sys(net, cfg);
    CHECK_THROWS_AS(sys.process(0, r.t[0], r.imu[0]), Error);
    CHECK(sys.inertial_state().mode == slam::InertialMode::off);
    CHECK(sys.process(0, r.t[0]).keyframe == 0);
  }
  SUBCASE("non-finite and out-of-order readings") {
    Sys sys(net, vi_config(r));
    long long given = 0;
    for (std::size_t f = 0; f < r.t.size(); ++f) {
      std::vector<inertial::ImuSample<double>> s = r.imu[f];
      given += (long long)s.size();
      if (f == 5) {
        s[3].accel.x() = std::nan("");
        s.insert(s.begin() + 7, s[2]);  // a duplicate of an earlier reading
      }
      const slam::FrameResult fr = sys.process(int(f), r.t[f], s);
      CHECK(fr.keyframe >= 0);
    }
    const slam::InertialState st = sys.inertial_state();
    CHECK(st.rejected_samples == 2);
    CHECK(st.samples == given - 1);
    CHECK(st.last_rejection.find("not after the previous reading") != std::string::npos);
  }
  SUBCASE("a frame time that does not increase: an error, changing nothing") {
    Sys sys(net, vi_config(r));
    sys.process(0, r.t[0], r.imu[0]);
    sys.process(1, r.t[1], r.imu[1]);
    const long long before = sys.inertial_state().samples;
    CHECK_THROWS_AS(sys.process(2, r.t[1], r.imu[2]), Error);
    CHECK_THROWS_AS(sys.process(2, std::nan(""), r.imu[2]), Error);
    CHECK(sys.inertial_state().samples == before);
    CHECK(sys.frame_poses().size() == 2);
    CHECK(sys.process(2, r.t[2], r.imu[2]).keyframe >= 0);
    CHECK(sys.inertial_state().samples == before + (long long)r.imu[2].size());
  }
}

TEST_CASE("System with IMU readings: a gap breaks the IMU chain, vision goes on, the state re-initialises") {
  const Run r = make_run(16.0);
  const synth::Predictor pred = make_predictor(r);
  synth::Network net(pred, r.camera, kUnits);
  Sys sys(net, vi_config(r));
  const double gap_from = r.t.front() + 7.0, gap_to = gap_from + 0.5;
  bool saw_break = false;
  int after_break_vi = 0;
  for (std::size_t f = 0; f < r.t.size(); ++f) {
    std::vector<inertial::ImuSample<double>> s;
    for (const auto& x : r.imu[f])
      if (x.t < gap_from || x.t > gap_to) s.push_back(x);
    const slam::FrameResult fr = sys.process(int(f), r.t[f], s);
    REQUIRE(fr.keyframe >= 0);  // vision alone goes on through the gap
    if (r.t[f] >= gap_from && r.t[f] <= gap_to) {
      CHECK(fr.inertial.source == slam::InertialSource::none);
    }
    if (sys.inertial_state().chain_breaks > 0) {
      if (!saw_break) CHECK(sys.inertial_state().status == Status::data_gap);
      saw_break = true;
      if (fr.inertial.source == slam::InertialSource::visual_inertial) ++after_break_vi;
    }
  }
  const slam::InertialState st = sys.inertial_state();
  MESSAGE("chain breaks " << st.chain_breaks << ", initialisations " << st.initializations << ", frames after the "
                          << "break with an estimate " << after_break_vi);
  CHECK(st.chain_breaks == 1);
  CHECK(st.initializations == 2);
  CHECK(st.mode == slam::InertialMode::running);
  CHECK(st.init_begin > gap_to);
  CHECK(after_break_vi > 0);
  CHECK(st.initial_scale * kUnits == doctest::Approx(1).epsilon(0.2));
}
