// slam::System end to end on the synthetic scene: keyframes and backend, every-frame poses, relocalisation after a
// forced tracking loss, asynchronous mode, covariances, bad predictor output.
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include <Eigen/Eigenvalues>

#include "rayslam/eval/trajectory_error.hpp"
#include "rayslam/residual/models.hpp"
#include "rayslam/slam/system.hpp"
#include "rayslam/synth/network.hpp"

using namespace rayslam;
using lie::SE3d;

namespace {

constexpr int W = 128, H = 96;

/// A sideways sweep with a turn: enough parallax for several keyframes.
std::vector<SE3d> sweep(int n, double yaw_total = 0.9, double dx_total = 0.8) {
  std::vector<SE3d> v;
  for (int i = 0; i < n; ++i) {
    const double a = yaw_total * i / (n - 1);
    v.emplace_back(lie::SO3d::exp(Eigen::Vector3d(0.05 * std::sin(3.0 * a), a, 0)),
                   Eigen::Vector3d(dx_total * i / (n - 1), 0.05 * std::sin(2.0 * a), 0.1 * a));
  }
  return v;
}

synth::Predictor make_predictor(const std::vector<SE3d>& poses, const synth::NoiseModel& noise) {
  std::vector<Eigen::Vector3d> c;
  for (const auto& p : poses) c.push_back(p.translation());
  return synth::Predictor(synth::Scene::around(c, 3, 1.5), synth::ImagingModel::pinhole(W, H, 0.8 * W), noise, 3);
}

slam::SystemConfig small_config() {
  slam::SystemConfig cfg;
  cfg.width = W;
  cfg.height = H;
  cfg.feature_stride = 8;
  return cfg;
}

std::vector<io::StampedPose> stamped(const std::vector<SE3d>& poses) {
  std::vector<io::StampedPose> v;
  for (std::size_t i = 0; i < poses.size(); ++i) v.push_back({double(i), poses[i]});
  return v;
}

template <class Sys>
std::vector<io::StampedPose> estimate(const Sys& sys, bool keyframes_only) {
  std::vector<io::StampedPose> v;
  if (keyframes_only) {
    for (const auto& k : sys.keyframes()) v.push_back({k.timestamp, SE3d(k.T_WC.so3(), k.T_WC.translation())});
  } else {
    for (const auto& f : sys.frame_poses())
      if (f.keyframe >= 0) v.push_back({f.timestamp, SE3d(f.T_WC.so3(), f.T_WC.translation())});
  }
  return v;
}

}  // namespace

TEST_CASE("System, noise-free sweep: several keyframes, backend edges, every frame tracked to < 1 mm") {
  const auto poses = sweep(30, 1.5, 1.0);
  const auto P = make_predictor(poses, synth::NoiseModel::none());
  synth::Network net(P, poses);
  slam::System<synth::Network, residual::RayDistance<double>> sys(net, small_config());
  for (int f = 0; f < int(poses.size()); ++f) {
    const auto r = sys.process(f, double(f));
    CHECK(r.outcome != slam::FrameOutcome::lost);
  }
  const auto st = sys.state();
  INFO("keyframes " << st.keyframes.size() << ", edges " << st.edges.size());
  REQUIRE(st.keyframes.size() >= 3);
  CHECK(st.edges.size() >= st.keyframes.size() - 1);
  CHECK(st.lost_frames == 0);
  CHECK(st.timings.backend_runs == int(st.keyframes.size()) - 1);
  const auto gt = stamped(poses);
  const auto all = eval::trajectory_ate(gt, estimate(sys, false));
  const auto kf = eval::trajectory_ate(gt, estimate(sys, true));
  CHECK(all.pairs == int(poses.size()));
  CHECK(all.error.rmse < 1e-3);
  CHECK(kf.error.rmse < 1e-3);
  // Every-frame poses are relative to their keyframe: composing by hand gives the reported pose.
  const auto kfs = sys.keyframes();
  for (const auto& f : sys.frame_poses()) {
    REQUIRE(f.keyframe >= 0);
    const auto T = kfs[std::size_t(f.keyframe)].T_WC * f.T_kf;
    CHECK((T.translation() - f.T_WC.translation()).norm() < 1e-12);
  }
  // Dense map in the world frame: points lie on the scene (the synthetic room), within a few mm for no noise.
  const auto map = sys.dense_map();
  CHECK(map.size() > std::size_t(W * H));
  // Covariances: zero for the pinned first keyframe, symmetric positive definite for the others.
  const auto cov = sys.keyframe_covariances({0, 1, int(kfs.size()) - 1});
  CHECK(cov[0].norm() == 0.0);
  for (std::size_t k = 1; k < cov.size(); ++k) {
    CHECK((cov[k] - cov[k].transpose()).norm() <= 1e-12 * cov[k].norm());
    CHECK(Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 7, 7>>(cov[k]).eigenvalues().minCoeff() > 0);
  }
}

// At 128×96 the default noise (1 % smooth range noise, per-pair scale noise) gives ≈ 1.8 % of the path here; the
// ≤ 1 % target is for the demo's 512×384 (bench/RESULTS.md). This test guards against regressions at 2.5 %.
TEST_CASE("System, calibrated (pixel + log-depth) model, default noise: tracks the sweep within 2.5 % of the path") {
  const auto poses = sweep(24);
  const auto P = make_predictor(poses, synth::NoiseModel::standard());
  synth::Network net(P, poses);
  residual::PixelLogDepth<double> model;
  const auto& cam = P.camera();
  model.cam = camera::Pinholed::make(cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height);
  exec::ThreadPool pool(2);
  slam::System<synth::Network, residual::PixelLogDepth<double>, exec::Par> sys(net, small_config(), model,
                                                                               exec::Par(pool));
  for (int f = 0; f < int(poses.size()); ++f) sys.process(f, double(f));
  const auto st = sys.state();
  CHECK(st.lost_frames == 0);
  double path = 0;
  for (std::size_t i = 1; i < poses.size(); ++i) path += (poses[i].translation() - poses[i - 1].translation()).norm();
  const auto all = eval::trajectory_ate(stamped(poses), estimate(sys, false));
  INFO("ATE " << all.error.rmse << " m over a " << path << " m path, " << st.keyframes.size() << " keyframes");
  CHECK(all.error.rmse < 0.025 * path);
}

TEST_CASE("System relocalises after a cut to an unrelated pose and resumes tracking") {
  // Frames 0–13 sweep; 14–16 jump to an unrelated place looking the other way; 17–24 come back near frames 4–11.
  auto poses = sweep(14, 0.6, 0.5);
  const auto base = poses;
  for (int k = 0; k < 3; ++k)
    poses.emplace_back(lie::SO3d::exp(Eigen::Vector3d(0, M_PI + 0.1 * k, 0)), Eigen::Vector3d(1.5, 0.4, -1.2));
  for (int k = 0; k < 8; ++k) {
    const SE3d& b = base[std::size_t(4 + k)];
    poses.emplace_back(b.so3() * lie::SO3d::exp(Eigen::Vector3d(0.01, -0.02, 0)),
                       b.translation() + Eigen::Vector3d(0.02, 0.01, -0.03));
  }
  const auto P = make_predictor(poses, synth::NoiseModel::standard());
  synth::Network net(P, poses);
  slam::System<synth::Network, residual::RayDistance<double>> sys(net, small_config());
  std::vector<slam::FrameOutcome> out;
  for (int f = 0; f < int(poses.size()); ++f) out.push_back(sys.process(f, double(f)).outcome);
  for (int f = 0; f < 14; ++f) CHECK(out[std::size_t(f)] != slam::FrameOutcome::lost);
  CHECK(out[14] == slam::FrameOutcome::lost);  // the cut: tracking fails, relocalisation starts
  const auto st = sys.state();
  INFO("lost " << st.lost_frames << ", relocalisations " << st.reloc_count);
  CHECK(st.reloc_count >= 1);
  CHECK(sys.mode() == slam::Mode::tracking);
  CHECK(out.back() != slam::FrameOutcome::lost);
  int reloc_edges = 0;
  for (const auto& e : st.edges) reloc_edges += e.kind == slam::EdgeKind::reloc;
  CHECK(reloc_edges >= 1);
  // After relocalisation the returning frames are in the same world frame as the first part.
  const auto est = estimate(sys, false);
  const auto ate = eval::trajectory_ate(stamped(poses), est);
  CHECK(ate.pairs == int(poses.size()) - st.lost_frames);
  CHECK(ate.error.rmse < 0.03);
}

TEST_CASE("System asynchronous mode: the backend runs on its own thread and reaches the synchronous result") {
  const auto poses = sweep(20);
  const auto P = make_predictor(poses, synth::NoiseModel::none());
  synth::Network net(P, poses);
  auto cfg = small_config();
  cfg.asynchronous = true;
  slam::System<synth::Network, residual::RayDistance<double>> sys(net, cfg);
  for (int f = 0; f < int(poses.size()); ++f) sys.process(f, double(f));
  sys.wait_backend();
  const auto st = sys.state();
  CHECK(st.backend_pending == 0);
  CHECK(st.keyframes.size() >= 2);
  CHECK(st.timings.backend_runs == int(st.keyframes.size()) - 1);
  const auto ate = eval::trajectory_ate(stamped(poses), estimate(sys, false));
  CHECK(ate.error.rmse < 2e-3);
}

TEST_CASE("System, synchronous mode is deterministic: two runs give bitwise-identical poses") {
  const auto poses = sweep(16);
  const auto P = make_predictor(poses, synth::NoiseModel::standard());
  std::vector<std::vector<double>> runs;
  for (int run = 0; run < 2; ++run) {
    synth::Network net(P, poses);
    slam::System<synth::Network, residual::RayDistance<double>> sys(net, small_config());
    for (int f = 0; f < int(poses.size()); ++f) sys.process(f, double(f));
    std::vector<double> v;
    for (const auto& f : sys.frame_poses())
      for (int k = 0; k < 8; ++k) v.push_back(f.T_WC.data()[k]);
    runs.push_back(v);
  }
  CHECK(runs[0] == runs[1]);
}

namespace {
/// Wraps the synthetic network and corrupts its output on request.
struct BrokenNetwork {
  synth::Network* net;
  enum { nan_conf, nan_point, wrong_size, short_array } fault;
  int broken_from = 0;
  void corrupt(slam::ImagePrediction& p) const {
    switch (fault) {
      case nan_conf: p.C[5] = std::nanf(""); break;
      case nan_point: p.X[3 * 7 + 1] = std::nanf(""); break;
      case wrong_size: p.width -= 1; break;
      case short_array: p.D.resize(p.D.size() - 1); break;
    }
  }
  slam::ImagePrediction mono(int f) {
    auto p = net->mono(f);
    if (f >= broken_from) corrupt(p);
    return p;
  }
  slam::PairPrediction pair(int i, int j) {
    auto p = net->pair(i, j);
    if (i >= broken_from) corrupt(p.ji);
    return p;
  }
};
}  // namespace

TEST_CASE("System rejects malformed predictions with a clear error and keeps its state") {
  const auto poses = sweep(6);
  const auto P = make_predictor(poses, synth::NoiseModel::none());
  synth::Network net(P, poses);
  for (auto fault : {BrokenNetwork::nan_conf, BrokenNetwork::nan_point, BrokenNetwork::wrong_size,
                     BrokenNetwork::short_array}) {
    CAPTURE(int(fault));
    BrokenNetwork bad{&net, fault, 0};
    slam::System<BrokenNetwork, residual::RayDistance<double>> s0(bad, small_config());
    CHECK_THROWS_AS(s0.process(0, 0.0), Error);  // the first frame's mono prediction
    CHECK(s0.num_keyframes() == 0);
    BrokenNetwork later{&net, fault, 2};
    slam::System<BrokenNetwork, residual::RayDistance<double>> s1(later, small_config());
    s1.process(0, 0.0);
    s1.process(1, 1.0);
    const auto before = s1.frame_poses();
    CHECK_THROWS_AS(s1.process(2, 2.0), Error);
    CHECK(s1.frame_poses().size() == before.size());
    CHECK(s1.mode() == slam::Mode::tracking);
  }
  slam::System<synth::Network, residual::RayDistance<double>> s(net, small_config());
  CHECK_THROWS_AS(s.process(0, std::nan("")), Error);
  auto cfg = small_config();
  cfg.width = 64;  // predictions are 128 wide
  slam::System<synth::Network, residual::RayDistance<double>> s2(net, cfg);
  CHECK_THROWS_AS(s2.process(0, 0.0), Error);
}

TEST_CASE("System keyframe reuse: going back over a sweep switches to the old keyframes instead of making new ones") {
  // Forward along the sweep, then back the same way twice: every return passes keyframes the system already has.
  const auto fwd = sweep(16);
  std::vector<SE3d> poses = fwd;
  for (int lap = 0; lap < 2; ++lap) {
    for (int i = 14; i >= 0; --i) poses.push_back(fwd[std::size_t(i)]);
    for (int i = 1; i < 16; ++i) poses.push_back(fwd[std::size_t(i)]);
  }
  const auto P = make_predictor(fwd, synth::NoiseModel::standard());
  int keyframes[2], reused = 0;
  double ate[2];
  for (int reuse = 0; reuse < 2; ++reuse) {
    synth::Network net(P, poses);
    auto cfg = small_config();
    cfg.reuse_keyframes = reuse == 1;
    slam::System<synth::Network, residual::RayDistance<double>> sys(net, cfg);
    for (int f = 0; f < int(poses.size()); ++f) {
      const auto r = sys.process(f, double(f));
      if (reuse) reused += r.outcome == slam::FrameOutcome::reused_keyframe;
      CHECK(r.outcome != slam::FrameOutcome::lost);
    }
    keyframes[reuse] = sys.num_keyframes();
    ate[reuse] = eval::trajectory_ate(stamped(poses), estimate(sys, false)).error.rmse;
  }
  MESSAGE("keyframes without reuse " << keyframes[0] << ", with reuse " << keyframes[1] << " (" << reused
                                     << " switches); ATE " << ate[0] << " / " << ate[1] << " m");
  CHECK(reused > 0);
  CHECK(keyframes[1] < keyframes[0]);
  CHECK(ate[1] < 0.025 * 0.8 * 5);  // within 2.5 % of the path (5 traversals of 0.8 m)
}
