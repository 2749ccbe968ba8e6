#pragma once
// slam::System on a device policy against exec::seq over the same synthetic sweep: the same keyframes and edges,
// every frame's pose within kPoseTolerance, and the same ATE within 1e-4 m. The including test defines GpuContext (a
// context type constructible with no arguments) and GpuPolicy (the policy, constructed from a GpuContext&) before it,
// and gets the test cases.
#include <doctest/doctest.h>

#include <cmath>
#include <sstream>
#include <vector>

#include "rayslam/eval/trajectory_error.hpp"
#include "rayslam/residual/models.hpp"
#include "rayslam/slam/system.hpp"
#include "rayslam/synth/network.hpp"

namespace system_parity {

using namespace rayslam;
using lie::SE3d;

constexpr int W = 160, H = 120;

/// Frame poses of two arithmetics (the device contracts to FMA, the host build does not) agree to what a few
/// differently matched pixels move an optimum by, not to rounding: the matching parity cases allow 0.1 % of pixels to
/// match differently (a sub-pixel LM result rounding the other way). Measured on an H200 with this sweep: poses
/// relative to their keyframes agree to 3e-7, keyframe world poses to 3.5e-5, the gap entering at the second
/// keyframe's backend solve (its edge's matches: 2 of 19 200 pixels differ, as match_pairs reports). The host alone
/// moves these poses by up to 6.4e-5 between an FMA-contracted and a plain build of the same code.
constexpr double kPoseTolerance = 2e-4;

std::vector<SE3d> sweep(int n) {
  std::vector<SE3d> v;
  for (int i = 0; i < n; ++i) {
    const double a = 0.9 * i / (n - 1);
    v.emplace_back(lie::SO3d::exp(Eigen::Vector3d(0.05 * std::sin(3.0 * a), a, 0)),
                   Eigen::Vector3d(0.8 * i / (n - 1), 0.05 * std::sin(2.0 * a), 0.1 * a));
  }
  return v;
}

/// The synthetic predictor the cases share: a room around the sweep's camera centres, pinhole W×H, default noise.
synth::Predictor sweep_predictor(const std::vector<SE3d>& poses) {
  std::vector<Eigen::Vector3d> c;
  for (const auto& p : poses) c.push_back(p.translation());
  return synth::Predictor(synth::Scene::around(c, 3, 1.5), synth::ImagingModel::pinhole(W, H, 0.8 * W),
                          synth::NoiseModel::standard(), 3);
}

struct Run {
  std::vector<lie::Sim3d> frames;
  std::vector<lie::Sim3d> relative;  ///< each frame's tracked pose in its keyframe (T_kf_f)
  std::vector<int> keyframe;
  int keyframes = 0, edges = 0;
  double ate = 0;
};

template <class Model, class Policy>
Run run(const synth::Predictor& P, const std::vector<SE3d>& poses, const Model& model, const Policy& policy,
        bool async) {
  synth::Network net(P, poses);
  slam::SystemConfig cfg;
  cfg.width = W;
  cfg.height = H;
  cfg.feature_stride = 8;
  cfg.asynchronous = async;
  slam::System<synth::Network, Model, Policy> sys(net, cfg, model, policy);
  for (int f = 0; f < int(poses.size()); ++f) sys.process(f, double(f));
  sys.wait_backend();
  Run r;
  std::vector<io::StampedPose> gt, est;
  for (const auto& f : sys.frame_poses()) {
    r.frames.push_back(f.T_WC);
    r.relative.push_back(f.T_kf);
    r.keyframe.push_back(f.keyframe);
    est.push_back({f.timestamp, SE3d(f.T_WC.so3(), f.T_WC.translation())});
  }
  for (std::size_t i = 0; i < poses.size(); ++i) gt.push_back({double(i), poses[i]});
  r.keyframes = sys.num_keyframes();
  r.edges = int(sys.state().edges.size());
  r.ate = eval::trajectory_ate(gt, est, eval::Alignment::sim3).error.rmse;
  return r;
}

template <class Model>
void compare(const synth::Predictor& P, const std::vector<SE3d>& poses, const Model& model, bool async) {
  GpuContext ctx;
  const Run a = run(P, poses, model, exec::seq, false);
  const Run b = run(P, poses, model, GpuPolicy(ctx), async);
  REQUIRE(a.frames.size() == b.frames.size());
  double worst = 0;
  std::ostringstream per_frame;  // world pose / pose in its keyframe: tells the backend's share from the front end's
  for (std::size_t k = 0; k < a.frames.size(); ++k) {
    const double d = (a.frames[k].params() - b.frames[k].params()).cwiseAbs().maxCoeff();
    const double r = (a.relative[k].params() - b.relative[k].params()).cwiseAbs().maxCoeff();
    worst = std::max(worst, d);
    per_frame << " " << k << ":kf" << a.keyframe[k] << "/" << b.keyframe[k] << ":" << d << "/" << r;
  }
  MESSAGE("per frame (keyframe, world / relative difference):" << per_frame.str());
  MESSAGE("keyframes " << a.keyframes << " / " << b.keyframes << ", edges " << a.edges << " / " << b.edges
                       << ", ATE " << a.ate << " / " << b.ate << " m, largest pose parameter difference " << worst);
  CHECK(a.keyframes >= 3);
  if (async) {
    // The asynchronous backend shares the context with the front end; its timing differs from run to run, so it
    // reaches the synchronous result only approximately (as on the CPU).
    CHECK(std::abs(b.keyframes - a.keyframes) <= 1);
    CHECK(std::abs(a.ate - b.ate) < 5e-3);
  } else {
    CHECK(b.keyframes == a.keyframes);
    CHECK(b.edges == a.edges);
    CHECK(std::abs(a.ate - b.ate) < 1e-4);
    CHECK(worst < kPoseTolerance);
  }
}

}  // namespace system_parity

using namespace system_parity;

TEST_CASE("System on " GPU_POLICY_NAME " equals exec::seq: ray + distance, default noise") {
  const auto poses = sweep(24);
  const synth::Predictor P = sweep_predictor(poses);
  compare(P, poses, residual::RayDistance<double>{}, false);
}

TEST_CASE("System on " GPU_POLICY_NAME " equals exec::seq: calibrated pixel + log-depth, and the asynchronous backend") {
  const auto poses = sweep(24);
  std::vector<Eigen::Vector3d> c;
  for (const auto& p : poses) c.push_back(p.translation());
  const auto cam = synth::ImagingModel::pinhole(W, H, 0.8 * W);
  const synth::Predictor P(synth::Scene::around(c, 3, 1.5), cam, synth::NoiseModel::standard(), 3);
  residual::PixelLogDepth<double> calib;
  calib.cam = camera::Pinholed::make(cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height);
  compare(P, poses, calib, false);
  compare(P, poses, residual::RayDistance<double>{}, true);
}

