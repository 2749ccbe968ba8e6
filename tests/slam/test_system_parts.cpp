// slam::System's collaborators, each alone: the scoped timer and its pauses, the timed and checked predictor, the
// edge builder (both directions, the thresholds per kind, batched = one at a time) and the shared keyframe graph
// (front-end steps, the snapshot's in-place protocol, the backend's write-back with the correction carried over).
#include <doctest/doctest.h>

#include <chrono>
#include <memory>
#include <thread>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/slam/edges.hpp"
#include "rayslam/slam/scoped_timer.hpp"
#include "rayslam/slam/shared_keyframe_graph.hpp"
#include "rayslam/slam/timed_predictor.hpp"
#include "rayslam/synth/network.hpp"

using namespace rayslam;
using lie::SE3d;

namespace {

constexpr int W = 64, H = 48;

std::vector<SE3d> short_sweep(int n) {
  std::vector<SE3d> v;
  for (int i = 0; i < n; ++i)
    v.emplace_back(lie::SO3d::exp(Eigen::Vector3d(0, 0.04 * i, 0)), Eigen::Vector3d(0.05 * i, 0, 0));
  return v;
}

synth::Predictor predictor_for(const std::vector<SE3d>& poses) {
  std::vector<Eigen::Vector3d> c;
  for (const auto& p : poses) c.push_back(p.translation());
  return synth::Predictor(synth::Scene::around(c, 3, 1.5), synth::ImagingModel::pinhole(W, H, 0.8 * W),
                          synth::NoiseModel::none(), 3);
}

slam::SystemConfig config() {
  slam::SystemConfig cfg;
  cfg.width = W;
  cfg.height = H;
  return cfg;
}

void sleep_ms(int ms) { std::this_thread::sleep_for(std::chrono::milliseconds(ms)); }
double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

std::shared_ptr<slam::Keyframe> keyframe(int frame) {
  auto k = std::make_shared<slam::Keyframe>();
  k->frame = frame;
  k->timestamp = 0.1 * frame;
  return k;
}

retrieval::FeatureSet one_feature(float x) {
  retrieval::FeatureSet f;
  f.dim = 2;
  f.data = {x, std::sqrt(1 - x * x)};
  return f;
}

}  // namespace

TEST_CASE("ScopedTimer adds its scope's time less its pauses, and a null pause is a no-op") {
  // Bounds that hold on any machine load: sleeps last at least their time, the outer clock spans the timer.
  slam::TimingsLog log;
  const auto t0 = std::chrono::steady_clock::now();
  {
    slam::ScopedTimer t(log, &slam::Timings::frontend_s);
    sleep_ms(20);
    {
      const slam::ScopedTimer::Pause p(&t);
      sleep_ms(60);
    }
    const slam::ScopedTimer::Pause none(nullptr);
  }
  const double wall = seconds_since(t0);
  const slam::Timings tm = log.get();
  CHECK(tm.frontend_s >= 0.02);
  CHECK(tm.frontend_s <= wall - 0.06);
  log.count(&slam::Timings::frames);
  log.count(&slam::Timings::frames);
  CHECK(log.get().frames == 2);
  CHECK(log.get().backend_s == 0);
}

namespace {
struct SlowNetwork {
  synth::Network* net;
  int width_error = 0;
  ImagePrediction mono(int f) {
    sleep_ms(30);
    auto p = net->mono(f);
    p.width -= width_error;
    return p;
  }
  PairPrediction pair(int i, int j) {
    sleep_ms(30);
    return net->pair(i, j);
  }
};
}  // namespace

TEST_CASE("TimedPredictor checks every prediction, times it apart and pauses its caller") {
  static_assert(slam::is_predictor<SlowNetwork>::value, "SlowNetwork is a predictor");
  static_assert(!slam::is_predictor<int>::value, "int is not");
  const auto poses = short_sweep(3);
  const auto P = predictor_for(poses);
  synth::Network net(P, poses);
  SlowNetwork slow{&net};
  slam::TimingsLog log;
  slam::TimedPredictor<SlowNetwork> pred(slow, W, H, log);
  const auto t0 = std::chrono::steady_clock::now();
  {
    slam::ScopedTimer caller(log, &slam::Timings::backend_s);
    const PairPrediction p = pred.pair(0, 1, &caller);
    CHECK(p.ii.width == W);
    CHECK(pred.mono(2, &caller).height == H);
  }
  const double wall = seconds_since(t0);
  const slam::Timings t = log.get();
  CHECK(t.predict_s >= 0.06);
  CHECK(t.check_s > 0);
  CHECK(t.backend_s <= wall - t.predict_s - t.check_s);  // the caller was paused for both calls
  slow.width_error = 1;
  CHECK_THROWS_AS(pred.mono(1, nullptr), Error);
}

TEST_CASE("EdgeBuilder: both directions as match_pair gives them, one build_edge_pair = the batch, kinds' thresholds") {
  const auto poses = short_sweep(4);
  const auto P = predictor_for(poses);
  synth::Network net(P, poses);
  const slam::SystemConfig cfg = config();
  slam::EdgeBuilder<exec::Seq> builder(exec::seq, cfg);
  const PairPrediction p01 = net.pair(0, 1), p10 = net.pair(1, 0), p03 = net.pair(0, 3), p30 = net.pair(3, 0);

  match::MatchWorkspace ws;
  const slam::DirectedEdge a = slam::match_pair(exec::seq, cfg, p01, 0, 1, ws);
  const slam::DirectedEdge b = slam::match_pair(exec::seq, cfg, p10, 1, 0, ws);
  const slam::EdgePair one = builder.build_edge_pair(0, 1, slam::EdgeKind::loop, p01, p10);
  CHECK(one.info.i == 0);
  CHECK(one.info.j == 1);
  CHECK(one.ij.i == 0);
  CHECK(one.ij.j == 1);
  CHECK(one.ji.i == 1);
  CHECK(one.ji.j == 0);
  CHECK(one.info.frac_ij == a.frac);
  CHECK(one.info.frac_ji == b.frac);
  CHECK(one.ij.idx == a.edge.idx);
  CHECK(one.ji.q == b.edge.q);
  CHECK(one.ij.p_sub == a.edge.p_sub);
  CHECK(one.ij.uid != one.ji.uid);
  CHECK(one.info.frac_ij > 0.5);
  CHECK(one.accepted);

  const auto batch = builder.build_edge_pairs<PairPrediction>(
      {{0, 1, slam::EdgeKind::loop, &p01, &p10}, {0, 3, slam::EdgeKind::reloc, &p03, &p30}});
  REQUIRE(batch.size() == 2);
  CHECK(batch[0].ij.idx == one.ij.idx);
  CHECK(batch[0].info.frac_ji == one.info.frac_ji);
  const double far = std::min(batch[1].info.frac_ij, batch[1].info.frac_ji);
  CHECK(batch[1].accepted == (far >= cfg.reloc_min_match_frac));

  // Thresholds by kind: with every threshold above 1 only the consecutive edge passes.
  slam::SystemConfig strict = cfg;
  strict.edge_min_match_frac = strict.reloc_min_match_frac = 1.01;
  slam::EdgeBuilder<exec::Seq> picky(exec::seq, strict);
  CHECK(picky.build_edge_pair(0, 1, slam::EdgeKind::consecutive, p01, p10).accepted);
  CHECK_FALSE(picky.build_edge_pair(0, 1, slam::EdgeKind::loop, p01, p10).accepted);
  CHECK_FALSE(picky.build_edge_pair(0, 1, slam::EdgeKind::reloc, p01, p10).accepted);
  CHECK_THROWS_AS(builder.build_edge_pairs<PairPrediction>({{0, 1, slam::EdgeKind::loop, &p01, nullptr}}), Error);
}

TEST_CASE("SharedKeyframeGraph: front-end steps, the in-place protocol and the backend's write-back") {
  slam::SharedKeyframeGraph g(retrieval::AsmkParams{});
  CHECK(g.current() == -1);
  CHECK(g.start(keyframe(0), one_feature(1.f)) == 0);
  CHECK(g.current() == 0);
  const lie::Sim3d step(lie::SO3d::exp(Eigen::Vector3d(0, 0.1, 0)), Eigen::Vector3d(1, 0, 0), 1.0);
  const lie::Sim3d T1 = g.record_tracked(1, 0.1, 0, step);
  CHECK((T1.translation() - step.translation()).norm() < 1e-12);
  lie::Sim3d T_WC;
  CHECK(g.add_tracked_keyframe(keyframe(2), step * step, T_WC) == 1);
  CHECK(g.current() == 1);
  CHECK((T_WC.translation() - (step * step).translation()).norm() < 1e-12);
  g.record_lost(3, 0.3);
  CHECK_THROWS_AS(g.keyframe(7), Error);
  CHECK_THROWS_AS(g.pose(-1), Error);
  CHECK_THROWS_AS(g.switch_to(9, 4, 0.4, lie::Sim3d(), T_WC), Error);

  // While a snapshot lives every keyframe but the current one is read in place: the front end may not switch to it.
  {
    const auto snap = g.snapshot();
    CHECK(snap.kfs.size() == 2);
    CHECK(snap.current == 1);
    CHECK_FALSE(g.switch_to(0, 4, 0.4, lie::Sim3d(), T_WC));
  }
  CHECK(g.switch_to(0, 4, 0.4, lie::Sim3d(), T_WC));
  CHECK(g.current() == 0);

  // A keyframe made during a backend run is carried along with its parent's correction.
  const auto snap = g.snapshot();
  lie::Sim3d T_k2;
  CHECK(g.add_tracked_keyframe(keyframe(5), step, T_k2) == 2);  // parent: 0, made after the snapshot
  std::vector<lie::Sim3d> T = snap.T_WC;
  const lie::Sim3d correction(lie::SO3d(), Eigen::Vector3d(0, 0.5, 0), 1.0);
  for (auto& t : T) t = correction * t;
  g.apply(snap.T_WC, T, solve::DenseBackendResult{}, 0);
  CHECK((g.pose(2).translation() - (correction * T_k2).translation()).norm() < 1e-12);
  CHECK((g.pose(1).translation() - (correction * (step * step)).translation()).norm() < 1e-12);

  const auto poses = g.frame_poses();
  REQUIRE(poses.size() == 6);
  CHECK(poses[3].keyframe == -1);
  CHECK((poses[1].T_WC.translation() - (correction * step).translation()).norm() < 1e-12);
  slam::SystemState s;
  g.report(s);
  CHECK(s.frames == 6);
  CHECK(s.lost_frames == 1);
  CHECK(s.keyframes.size() == 3);
  CHECK(s.live_keyframes == 3);
}

TEST_CASE("SharedKeyframeGraph: relocalisation adds the keyframe, its retrieval entry and its partners' edges") {
  slam::SharedKeyframeGraph g(retrieval::AsmkParams{});
  g.start(keyframe(0), one_feature(1.f));
  const lie::Sim3d step(lie::SO3d(), Eigen::Vector3d(1, 0, 0), 1.0);
  lie::Sim3d T_WC;
  g.add_tracked_keyframe(keyframe(1), step, T_WC);
  g.record_lost(2, 0.2);

  auto pair = [](int i, int j) {
    slam::EdgePair e;
    e.info = {i, j, slam::EdgeKind::reloc, 0.5, 0.5};
    e.ij.i = i;
    e.ij.j = j;
    e.ij.idx = {0};
    e.ji.i = j;
    e.ji.j = i;
    e.ji.idx = {0};
    return e;
  };
  const int n_new = g.next_id();
  CHECK(n_new == 2);
  const lie::Sim3d T_rel(lie::SO3d(), Eigen::Vector3d(0, 0, 0.5), 1.0);
  std::vector<slam::EdgePair> edges;
  edges.push_back(pair(1, n_new));
  edges.push_back(pair(0, n_new));
  CHECK(g.add_relocalized_keyframe(keyframe(3), n_new, 1, &T_rel, one_feature(0.6f), std::move(edges), T_WC));
  CHECK(g.current() == n_new);
  CHECK((T_WC.translation() - (step * T_rel).translation()).norm() < 1e-12);
  slam::SystemState s;
  g.report(s);
  CHECK(s.reloc_count == 1);
  CHECK(s.edges.size() == 2);
  CHECK(s.keyframes.size() == 3);
  // The new keyframe's retrieval entry is in: a query with its features finds it first.
  const auto c = g.query(one_feature(0.6f), 1, 0.0);
  REQUIRE(c.size() == 1);
  CHECK(c.front().id == n_new);

  // An edge naming a keyframe that was never made is an error, not an out-of-range read.
  CHECK_THROWS_AS(g.add_edge_pair(pair(0, 7)), Error);
  CHECK(g.add_edge_pair(pair(0, 1)));
  g.report(s);
  CHECK(s.edges.size() == 3);
}
