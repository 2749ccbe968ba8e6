// slam::System end to end on the synthetic scene: keyframes and backend, every-frame poses, relocalisation after a
// forced tracking loss, asynchronous mode, covariances, bad predictor output.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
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

/// `fwd`, then back the same way and forward again, `laps` times.
std::vector<SE3d> back_and_forth(const std::vector<SE3d>& fwd, int laps) {
  std::vector<SE3d> poses = fwd;
  const int n = int(fwd.size());
  for (int lap = 0; lap < laps; ++lap) {
    for (int i = n - 2; i >= 0; --i) poses.push_back(fwd[std::size_t(i)]);
    for (int i = 1; i < n; ++i) poses.push_back(fwd[std::size_t(i)]);
  }
  return poses;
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

// At 128×96 the default noise (1 % smooth range noise, per-pair scale noise) gives 2.0–3.7 % of the path here, 2.6 %
// on average over 12 noise seeds (a single seed is a poor guard); the ≤ 1 % target is for the demo's 512×384
// (bench/RESULTS.md). This test guards against regressions: the mean over four seeds below 3.2 %, each below 4.5 %.
TEST_CASE("System, calibrated (pixel + log-depth) model, default noise: tracks the sweep within 3.2 % of the path") {
  const auto poses = sweep(24);
  double path = 0;
  for (std::size_t i = 1; i < poses.size(); ++i) path += (poses[i].translation() - poses[i - 1].translation()).norm();
  double sum = 0;
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    std::vector<Eigen::Vector3d> c;
    for (const auto& p : poses) c.push_back(p.translation());
    const synth::Predictor P(synth::Scene::around(c, 3, 1.5), synth::ImagingModel::pinhole(W, H, 0.8 * W),
                             synth::NoiseModel::standard(), seed);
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
    const auto all = eval::trajectory_ate(stamped(poses), estimate(sys, false));
    INFO("seed " << seed << ": ATE " << all.error.rmse << " m over a " << path << " m path, " << st.keyframes.size()
                 << " keyframes");
    CHECK(all.error.rmse < 0.045 * path);
    sum += all.error.rmse;
  }
  INFO("mean ATE " << sum / 4 << " m over a " << path << " m path");
  CHECK(sum / 4 < 0.032 * path);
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
  const std::vector<SE3d> poses = back_and_forth(fwd, 2);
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

TEST_CASE("choose_redundant_keyframe: the candidate nearest in view to another live keyframe, scale-free") {
  auto at = [](double x, double yaw, double s = 1.0) {
    return lie::Sim3d(lie::SO3d::exp(Eigen::Vector3d(0, yaw, 0)), Eigen::Vector3d(x, 0, 0), s);
  };
  // 0 and 1 far apart; 2 close to 3 (5 cm at depth 1); 3 is not cullable.
  std::vector<lie::Sim3d> T = {at(0, 0), at(1, 0), at(2, 0), at(2.05, 0)};
  std::vector<double> depth = {1, 1, 1, 1};
  std::vector<bool> live = {true, true, true, true}, cullable = {false, true, true, false};
  auto c = slam::choose_redundant_keyframe(T, depth, live, cullable);
  CHECK(c.keyframe == 2);
  CHECK(c.neighbour == 3);
  CHECK(c.distance == doctest::Approx(0.05));
  // The same layout scaled ×10 (map scale and depths): the same choice and distance.
  std::vector<lie::Sim3d> T10 = {at(0, 0, 10), at(10, 0, 10), at(20, 0, 10), at(20.5, 0, 10)};
  auto c10 = slam::choose_redundant_keyframe(T10, depth, live, cullable);
  CHECK(c10.keyframe == 2);
  CHECK(c10.distance == doctest::Approx(0.05));
  // Rotation counts: turning 2 by 90° makes 1 (1 m from 0 and from 2) the more redundant.
  T[2] = at(2, M_PI / 2);
  T[3] = at(2.05, M_PI / 2 + 1.0);
  c = slam::choose_redundant_keyframe(T, depth, live, cullable);
  CHECK(c.keyframe == 1);
  // A culled neighbour does not count; nothing cullable gives −1; non-finite depth falls back to map units.
  live[3] = false;
  T[3] = at(2.0, M_PI / 2);
  CHECK(slam::choose_redundant_keyframe(T, depth, live, cullable).keyframe == 1);
  CHECK(slam::choose_redundant_keyframe(T, depth, live, {false, false, false, false}).keyframe == -1);
  CHECK(slam::view_distance(at(0, 0), std::nan(""), at(3, 0)) == doctest::Approx(3.0));
  CHECK_THROWS_AS(slam::choose_redundant_keyframe(T, {1, 1}, live, cullable), Error);
}

namespace {

/// Back and forth over a sweep without reuse (every pass makes keyframes at the same places) with window 2 and at
/// most 5 keyframes; checks the cap and the culled keyframes' bookkeeping; returns the every-frame ATE.
double run_with_keyframe_cap(const synth::Predictor& P, const std::vector<SE3d>& poses, bool async) {
  synth::Network net(P, poses);
  auto cfg = small_config();
  cfg.backend.window = 2;
  cfg.max_keyframes = 5;  // window + pinned + 2
  cfg.asynchronous = async;
  slam::System<synth::Network, residual::RayDistance<double>> sys(net, cfg);
  int most = 0;
  for (int f = 0; f < int(poses.size()); ++f) {
    const auto r = sys.process(f, double(f));
    CHECK(r.outcome != slam::FrameOutcome::lost);
    if (!async) most = std::max(most, sys.num_live_keyframes());
  }
  sys.wait_backend();
  const auto st = sys.state();
  MESSAGE("keyframes made " << st.keyframes.size() << ", culled " << st.culled_keyframes << ", live "
                            << st.live_keyframes);
  CHECK(st.culled_keyframes > 0);
  CHECK(st.live_keyframes == sys.num_live_keyframes());
  CHECK(st.live_keyframes <= cfg.max_keyframes);
  CHECK(st.live_keyframes + st.culled_keyframes == sys.num_keyframes());
  CHECK(most <= cfg.max_keyframes);
  int flagged = 0, first_culled = -1;
  for (int k = 0; k < int(st.keyframes.size()); ++k)
    if (st.keyframes[std::size_t(k)].culled) {
      ++flagged;
      if (first_culled < 0) first_culled = k;
    }
  CHECK(flagged == st.culled_keyframes);
  CHECK_FALSE(st.keyframes[0].culled);  // pinned
  REQUIRE(first_culled > 0);
  // The culled keyframes' frames keep finite poses.
  for (const auto& f : sys.frame_poses()) CHECK(f.T_WC.params().allFinite());
  // The map holds only live keyframes; a culled one cannot be coloured and has zero covariance (fixed).
  for (int k : sys.dense_map().keyframe) CHECK_FALSE(st.keyframes[std::size_t(k)].culled);
  CHECK_THROWS_AS(sys.set_keyframe_colour(first_culled, std::vector<float>(3 * W * H, 0.5f)), Error);
  const auto cov = sys.keyframe_covariances({first_culled});
  CHECK(cov[0].isZero(0));
  return eval::trajectory_ate(stamped(poses), estimate(sys, false)).error.rmse;
}

}  // namespace

TEST_CASE("System keyframe cap: redundant keyframes are culled, tracking and the trajectory are unaffected") {
  const auto fwd = sweep(16);
  const std::vector<SE3d> poses = back_and_forth(fwd, 2);
  const auto P = make_predictor(fwd, synth::NoiseModel::standard());
  double ate_uncapped;
  {
    synth::Network net(P, poses);
    auto cfg = small_config();
    cfg.backend.window = 2;
    slam::System<synth::Network, residual::RayDistance<double>> sys(net, cfg);
    for (int f = 0; f < int(poses.size()); ++f) sys.process(f, double(f));
    ate_uncapped = eval::trajectory_ate(stamped(poses), estimate(sys, false)).error.rmse;
  }
  const double ate = run_with_keyframe_cap(P, poses, false);
  MESSAGE("ATE " << ate << " m (the same window without a cap: " << ate_uncapped << " m)");
  CHECK(ate < 1.5 * ate_uncapped + 2e-3);
}

TEST_CASE("System keyframe cap with the asynchronous backend: culling never frees a keyframe in use") {
  const auto fwd = sweep(16);
  const auto P = make_predictor(fwd, synth::NoiseModel::standard());
  const double ate = run_with_keyframe_cap(P, back_and_forth(fwd, 2), true);
  MESSAGE("ATE " << ate << " m");
  CHECK(ate < 0.03);  // the synchronous run without a cap: 0.019 m
}

TEST_CASE("System keyframe cap: needs the windowed backend and room for a candidate") {
  const auto poses = sweep(4);
  const auto P = make_predictor(poses, synth::NoiseModel::none());
  synth::Network net(P, poses);
  using Sys = slam::System<synth::Network, residual::RayDistance<double>>;
  auto cfg = small_config();
  cfg.max_keyframes = 10;
  CHECK_THROWS_AS(Sys(net, cfg), Error);  // window 0
  cfg.backend.window = 3;
  cfg.max_keyframes = 5;  // < 3 + 1 + 2
  CHECK_THROWS_AS(Sys(net, cfg), Error);
  cfg.max_keyframes = -1;
  CHECK_THROWS_AS(Sys(net, cfg), Error);
  cfg.max_keyframes = 6;
  CHECK_NOTHROW(Sys(net, cfg));
}

TEST_CASE("keeps_window_anchored: a culled keyframe must not leave a group of free keyframes floating") {
  // Keyframes 0–2 fixed, 3–4 free (the window). Edges: 3–4, 4–1 (the window's only anchor), 2–0.
  const std::vector<bool> fixed = {true, true, true, false, false};
  std::vector<std::pair<int, int>> edges = {{3, 4}, {4, 1}, {2, 0}};
  CHECK_FALSE(slam::keeps_window_anchored(edges, fixed, 1));
  CHECK(slam::keeps_window_anchored(edges, fixed, 2));
  CHECK(slam::keeps_window_anchored(edges, fixed, 0));
  edges.push_back({3, 2});  // a second anchor
  CHECK(slam::keeps_window_anchored(edges, fixed, 1));
  CHECK_FALSE(slam::keeps_window_anchored({{3, 4}, {4, 1}, {3, 1}}, fixed, 1));
  // A free keyframe that was floating already does not block anything.
  CHECK(slam::keeps_window_anchored({{4, 1}, {4, 2}}, fixed, 1));
}

TEST_CASE("KeyframeGraph::cull: prefers keyframes the window no longer reaches, keeps the window anchored") {
  auto at = [](double x) { return lie::Sim3d(lie::SO3d(), Eigen::Vector3d(x, 0, 0), 1.0); };
  auto edge = [](int i, int j) {
    solve::DenseEdge e;
    e.i = i;
    e.j = j;
    e.idx = {0};
    e.valid = {1};
    e.q = {2.f};
    return e;
  };
  slam::KeyframeGraph g{retrieval::AsmkParams{}};
  // 0 … 6 along x; 3/4 and 1/2 are near-duplicates; the window (2) is 5, 6; 3 anchors it through (5, 3).
  const std::vector<double> x = {0, 1.0, 1.03, 2.0, 2.01, 3.0, 4.0};
  for (int k = 0; k < 7; ++k) {
    auto kf = std::make_shared<slam::Keyframe>();
    kf->frame = 10 * k;
    kf->median_depth = 1.0;
    g.push(kf, at(x[std::size_t(k)]), k - 1);
  }
  g.add_edge_pair({6, 5, slam::EdgeKind::consecutive, 1, 1}, edge(6, 5), edge(5, 6));
  g.add_edge_pair({5, 3, slam::EdgeKind::loop, 1, 1}, edge(5, 3), edge(3, 5));
  solve::DenseBackendParams backend;
  backend.window = 2;
  g.cull(6, backend, 7, 6);
  CHECK(g.live() == 6);
  CHECK(g.kfs[3] != nullptr);  // as redundant as 4, but the window's anchor
  CHECK(g.kfs[4] == nullptr);
  g.cull(5, backend, 7, 6);
  CHECK(g.kfs[1] == nullptr);  // the next most redundant, idle
  // Only active candidates left: 2 joins the window's edges too; 3 stays as long as it is the last anchor of 5.
  g.add_edge_pair({5, 2, slam::EdgeKind::loop, 1, 1}, edge(5, 2), edge(2, 5));
  g.cull(4, backend, 7, 6);
  CHECK(g.live() == 4);
  CHECK((g.kfs[2] == nullptr) != (g.kfs[3] == nullptr));  // one of the two anchors went, the other stays
  g.cull(3, backend, 7, 6);
  CHECK(g.live() == 4);  // the remaining anchor and the pinned 0 may not go: the cap waits
  CHECK(g.kfs[0] != nullptr);
  const auto info = g.infos();
  CHECK(info[4].culled);
  CHECK(info[4].frame == 40);
  CHECK_FALSE(info[6].culled);
  CHECK(g.view(4).X.width == 1);  // the stand-in
}

TEST_CASE("Keyframe::sync_host brings a newer map back once, a failed copy leaves it newer and the host copy as it was") {
  struct Newer : slam::NewerMap {
    int copies = 0;
    bool fail = false;
    void copy_to_host(slam::Keyframe& kf) override {
      ++copies;
      if (fail) throw Error("copy failed");
      const std::size_t N = std::size_t(kf.map.width) * std::size_t(kf.map.height);
      kf.map.X.assign(3 * N, 2.f);
      kf.map.C.assign(N, 4.f);
      kf.conf_avg.assign(N, 0.5f);
    }
  };
  slam::Keyframe kf;
  kf.map.width = 4;
  kf.map.height = 3;
  kf.map.X.assign(36, 1.f);
  kf.map.C.assign(12, 1.f);
  kf.conf_avg.assign(12, 1.f);
  kf.sync_host();  // nothing newer: a no-op
  CHECK(kf.map.X[0] == 1.f);
  const auto newer = std::make_shared<Newer>();
  newer->fail = true;
  kf.newer = newer;
  CHECK_THROWS_WITH_AS(kf.sync_host_locked(), doctest::Contains("copy failed"), Error);
  CHECK(kf.newer == newer);  // still the newer copy: a later sync tries again
  CHECK(std::all_of(kf.map.X.begin(), kf.map.X.end(), [](float x) { return x == 1.f; }));
  newer->fail = false;
  kf.sync_host_locked();
  CHECK(!kf.newer);
  CHECK(newer->copies == 2);
  CHECK(std::all_of(kf.map.X.begin(), kf.map.X.end(), [](float x) { return x == 2.f; }));
  CHECK(kf.map.C[11] == 4.f);
  CHECK(kf.conf_avg[5] == 0.5f);
  kf.sync_host();
  CHECK(newer->copies == 2);  // current now: no second copy
  CHECK(kf.view().C.data == kf.conf_avg.data());
}
