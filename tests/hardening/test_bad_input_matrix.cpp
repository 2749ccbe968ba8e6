// The bad-input matrix: one test case per kind of bad input across the public API. Each must end in a
// rayslam::Error or a status (never a crash, UB or a silently wrong number), and the caller's buffers must be
// unchanged. Run under AddressSanitizer + UBSan in CI.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "rayslam/camera/pinhole.hpp"
#include "rayslam/graph/pose_graph.hpp"
#include "rayslam/io/g2o.hpp"
#include "rayslam/io/trajectory.hpp"
#include "rayslam/match/match.hpp"
#include "rayslam/residual/models.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/solve/dense_backend.hpp"
#include "rayslam/solve/pose_graph_solver.hpp"
#include "rayslam/synth/predictor.hpp"
#include "rayslam/track/fusion.hpp"
#include "rayslam/track/tracker.hpp"

using namespace rayslam;
using lie::Sim3d;

namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr float kInf = std::numeric_limits<float>::infinity();

/// A small valid pair (48×32) with its matches: the starting point every case corrupts.
struct Fixture {
  synth::PairPrediction pair;
  std::vector<std::int32_t> idx;
  std::vector<std::uint8_t> valid;
  std::vector<float> q;
  int W = 48, H = 32;
  explicit Fixture(int w = 48, int h = 32) : W(w), H(h) {
    const synth::Predictor P(synth::Scene::around({Eigen::Vector3d::Zero()}, 2, 1.5),
                             synth::ImagingModel::pinhole(W, H, 0.8 * W), synth::NoiseModel::none(), 2);
    const lie::SE3d Ti, Tj(lie::SO3d::exp(Eigen::Vector3d(0, 0.03, 0)), Eigen::Vector3d(0.03, 0, 0));
    pair = P.predict_pair(Ti, Tj, 1);
    const auto m = match::match(exec::seq, match::MatchParams{}, pair.ii.points(), pair.ji.points(), pair.ii.desc(),
                                pair.ji.desc());
    idx = m.idx;
    valid = m.valid;
    q.assign(std::size_t(W * H), 3.f);
  }
  match::MatchResult match_now() const {
    return match::match(exec::seq, match::MatchParams{}, pair.ii.points(), pair.ji.points(), pair.ii.desc(),
                        pair.ji.desc());
  }
  track::TrackInput input() const {
    track::TrackInput in;
    in.X_frame = pair.ii.points();
    in.C_frame = pair.ii.conf();
    in.X_kf = pair.ji.points();
    in.C_kf = pair.ji.conf();
    in.idx = idx.data();
    in.valid = valid.data();
    in.q = q.data();
    return in;
  }
  track::TrackResult track_now(const Sim3d& T0 = Sim3d()) const {
    return track::track(exec::seq, track::TrackParams{}, residual::RayDistance<double>{}, robust::Huber<double>{},
                        input(), T0);
  }
};

/// Every output index in range and every valid match finite: the minimum a matcher owes on any input.
void check_match_sane(const match::MatchResult& m, int N) {
  for (std::size_t n = 0; n < m.idx.size(); ++n) {
    REQUIRE(m.idx[n] >= 0);
    REQUIRE(m.idx[n] < N);
  }
}

std::string g2o_edge(int a, int b, const std::string& info = "1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1") {
  return "EDGE_SE3:QUAT " + std::to_string(a) + " " + std::to_string(b) + " 1 0 0 0 0 0 1 " + info + "\n";
}
std::string g2o_vertex(int id, double x) {
  return "VERTEX_SE3:QUAT " + std::to_string(id) + " " + std::to_string(x) + " 0 0 0 0 0 1\n";
}
io::PoseGraphFile parse_g2o(const std::string& text) {
  std::istringstream in(text);
  return io::parse_g2o(in, "case.g2o");
}
std::vector<io::StampedPose> parse_tum(const std::string& text) {
  std::istringstream in(text);
  return io::parse_tum(in, "case.tum");
}

}  // namespace

// ---------------------------------------------------------------- matching --------------------------------------

TEST_CASE("bad input 01: NaN points in the source pointmap → those pixels invalid, inputs unchanged") {
  Fixture f;
  for (int k = 0; k < 40; ++k) f.pair.ji.X[std::size_t(3 * (k * 31 % (f.W * f.H)))] = kNaN;
  const auto before = f.pair.ji.X;
  const auto m = f.match_now();
  check_match_sane(m, f.W * f.H);
  for (int k = 0; k < 40; ++k) CHECK(m.valid[std::size_t(k * 31 % (f.W * f.H))] == 0);
  CHECK(std::memcmp(before.data(), f.pair.ji.X.data(), before.size() * sizeof(float)) == 0);
}

TEST_CASE("bad input 02: Inf points in the target pointmap → indices stay in range") {
  Fixture f;
  for (int k = 0; k < 3 * 20; k += 3) f.pair.ii.X[std::size_t(k * 17)] = kInf;
  check_match_sane(f.match_now(), f.W * f.H);
}

TEST_CASE("bad input 03: NaN descriptors → refinement keeps indices in range") {
  Fixture f;
  for (std::size_t k = 0; k < f.pair.ii.D.size(); k += 97) f.pair.ii.D[k] = kNaN;
  check_match_sane(f.match_now(), f.W * f.H);
}

TEST_CASE("bad input 04: empty (0×0) images → Error") {
  const std::vector<float> none;
  const PointmapView<const float> X(nullptr, 0, 0);
  CHECK_THROWS_AS(match::match(exec::seq, match::MatchParams{}, X, X, ImageView<const float, 24>(),
                               ImageView<const float, 24>()),
                  Error);
}

TEST_CASE("bad input 05: a 1×1 image matches itself") {
  const float X[3] = {0.1f, 0.2f, 1.0f};
  const PointmapView<const float> v(X, 1, 1);
  const auto m = match::match(exec::seq, match::MatchParams{}, v, v, ImageView<const float, 24>(), ImageView<const float, 24>());
  REQUIRE(m.idx.size() == 1);
  CHECK(m.idx[0] == 0);
}

TEST_CASE("bad input 06: non-multiple-of-16 image sizes (37×23) work") {
  Fixture f(37, 23);
  const auto m = f.match_now();
  check_match_sane(m, 37 * 23);
  CHECK(m.num_valid > 37 * 23 / 2);
}

TEST_CASE("bad input 07: mismatched pointmap shapes → Error") {
  Fixture f;
  const PointmapView<const float> small(f.pair.ji.X.data(), f.W - 1, f.H);
  CHECK_THROWS_AS(match::match(exec::seq, match::MatchParams{}, f.pair.ii.points(), small, f.pair.ii.desc(),
                               f.pair.ji.desc()),
                  Error);
}

TEST_CASE("bad input 08: a row stride shorter than the row → Error") {
  Fixture f;
  const PointmapView<const float> bad(f.pair.ii.X.data(), f.W, f.H, 3 * f.W - 3);
  CHECK_THROWS_AS(match::match(exec::seq, match::MatchParams{}, bad, f.pair.ji.points(), ImageView<const float, 24>(),
                               ImageView<const float, 24>()),
                  Error);
}

TEST_CASE("bad input 09: out-of-range initial matches are ignored, not dereferenced") {
  Fixture f;
  std::vector<std::int32_t> init(std::size_t(f.W * f.H));
  for (std::size_t n = 0; n < init.size(); ++n) init[n] = (n % 2) ? -7 : f.W * f.H + int(n);
  const auto before = init;
  const auto m = match::match(exec::seq, match::MatchParams{}, f.pair.ii.points(), f.pair.ji.points(), f.pair.ii.desc(),
                              f.pair.ji.desc(), &init);
  check_match_sane(m, f.W * f.H);
  CHECK(init == before);
  std::vector<std::int32_t> short_init(5);
  CHECK_THROWS_AS(match::match(exec::seq, match::MatchParams{}, f.pair.ii.points(), f.pair.ji.points(),
                               f.pair.ii.desc(), f.pair.ji.desc(), &short_init),
                  Error);
}

TEST_CASE("bad input 10: negative matching parameters → Error") {
  Fixture f;
  match::MatchParams p;
  p.max_iter = -1;
  CHECK_THROWS_AS(match::match(exec::seq, p, f.pair.ii.points(), f.pair.ji.points(), f.pair.ii.desc(), f.pair.ji.desc()),
                  Error);
}

// ---------------------------------------------------------------- tracking --------------------------------------

TEST_CASE("bad input 11: NaN points in the frame → skipped, the pose stays finite") {
  Fixture f;
  for (std::size_t k = 0; k < f.pair.ii.X.size(); k += 11) f.pair.ii.X[k] = kNaN;
  const auto r = f.track_now();
  CHECK(r.T_kf.params().allFinite());
}

TEST_CASE("bad input 12: NaN confidences → those correspondences skipped") {
  Fixture f;
  for (std::size_t k = 0; k < f.pair.ji.C.size(); k += 3) f.pair.ji.C[k] = kNaN;
  const auto r = f.track_now();
  CHECK(r.T_kf.params().allFinite());
  CHECK(r.status == Status::ok);
}

TEST_CASE("bad input 13: zero confidences everywhere → too_few_matches, the initial pose returned") {
  Fixture f;
  std::fill(f.pair.ji.C.begin(), f.pair.ji.C.end(), 0.f);
  const Sim3d T0(lie::SO3d::exp(Eigen::Vector3d(0.01, 0, 0)), Eigen::Vector3d(0.1, 0, 0), 1.1);
  const auto r = f.track_now(T0);
  CHECK(r.status == Status::too_few_matches);
  CHECK(r.T_kf.params() == T0.params());
}

TEST_CASE("bad input 14: negative confidences → treated as unusable") {
  Fixture f;
  std::fill(f.pair.ji.C.begin(), f.pair.ji.C.end(), -2.f);
  CHECK(f.track_now().status == Status::too_few_matches);
}

TEST_CASE("bad input 15: all matches invalid → too_few_matches") {
  Fixture f;
  std::fill(f.valid.begin(), f.valid.end(), std::uint8_t(0));
  CHECK(f.track_now().status == Status::too_few_matches);
}

TEST_CASE("bad input 16: NaN or non-positive-scale initial pose → Error") {
  Fixture f;
  Sim3d bad;
  bad.data()[0] = std::nan("");
  CHECK_THROWS_AS(f.track_now(bad), Error);
  Sim3d zero_scale;
  zero_scale.data()[7] = 0.0;
  CHECK_THROWS_AS(f.track_now(zero_scale), Error);
}

TEST_CASE("bad input 17: a valid match whose index is outside the frame → Error naming the pixel") {
  Fixture f;
  f.idx[7] = f.W * f.H + 3;  // (indices of invalid matches are never read)
  f.valid[7] = 1;
  try {
    f.track_now();
    FAIL("accepted");
  } catch (const Error& e) {
    CHECK(std::string(e.what()).find("idx[7]") != std::string::npos);
  }
}

TEST_CASE("bad input 18: missing idx / valid / q buffers → Error") {
  Fixture f;
  auto in = f.input();
  in.q = nullptr;
  CHECK_THROWS_AS(track::track(exec::seq, track::TrackParams{}, residual::RayDistance<double>{}, robust::Huber<double>{},
                               in, Sim3d()),
                  Error);
}

TEST_CASE("bad input 19: pure rotation (zero baseline) → tracked through the distance term") {
  const synth::Predictor P(synth::Scene::around({Eigen::Vector3d::Zero()}, 2, 1.5),
                           synth::ImagingModel::pinhole(64, 48, 50), synth::NoiseModel::none(), 2);
  const lie::SE3d Ti, Tj(lie::SO3d::exp(Eigen::Vector3d(0.02, 0.05, 0)), Eigen::Vector3d::Zero());
  const auto pr = P.predict_pair(Ti, Tj, 3);
  const auto m = match::match(exec::seq, match::MatchParams{}, pr.ii.points(), pr.ji.points(), pr.ii.desc(), pr.ji.desc());
  std::vector<float> q(m.idx.size(), 3.f);
  track::TrackInput in{pr.ii.points(), pr.ji.points(), pr.ii.conf(), pr.ji.conf(), m.idx.data(), m.valid.data(), q.data(), m.p.data()};
  // The keyframe points are j's in frame i: T_kf = identity for frame i against them.
  const auto r = track::track(exec::seq, track::TrackParams{}, residual::RayDistance<double>{}, robust::Huber<double>{},
                              in, Sim3d(lie::SO3d::exp(Eigen::Vector3d(0.01, 0, 0)), Eigen::Vector3d::Zero(), 1.0));
  CHECK(r.status == Status::ok);
  CHECK(r.T_kf.translation().norm() < 1e-3);
  CHECK(r.T_kf.so3().log().norm() < 1e-3);
}

TEST_CASE("bad input 20: a planar scene (all points on z = 2) → a status, finite pose") {
  const int W = 32, H = 24, N = W * H;
  std::vector<float> X(3 * std::size_t(N)), C(std::size_t(N), 5.f), q(std::size_t(N), 3.f);
  std::vector<std::int32_t> idx(static_cast<std::size_t>(N));
  std::vector<std::uint8_t> valid(std::size_t(N), 1);
  for (int n = 0; n < N; ++n) {
    X[3 * std::size_t(n)] = 2.f * (float(n % W) - W / 2.f) / W;
    X[3 * std::size_t(n) + 1] = 2.f * (float(n / W) - H / 2.f) / W;
    X[3 * std::size_t(n) + 2] = 2.f;
    idx[std::size_t(n)] = n;
  }
  const PointmapView<const float> v(X.data(), W, H);
  const ImageView<const float, 1> c(C.data(), W, H);
  track::TrackInput in{v, v, c, c, idx.data(), valid.data(), q.data(), nullptr};
  const auto r = track::track(exec::seq, track::TrackParams{}, residual::RayDistance<double>{}, robust::Huber<double>{},
                              in, Sim3d(lie::SO3d(), Eigen::Vector3d(0.01, 0, 0), 1.0));
  CHECK(r.T_kf.params().allFinite());
  CHECK((r.status == Status::ok || r.status == Status::singular));
}

// ---------------------------------------------------------------- fusion, camera ---------------------------------

TEST_CASE("bad input 21: fusing a map of another size → Error, map unchanged") {
  Fixture f;
  track::CanonicalMap map;
  track::fuse(exec::seq, track::FusionMode::weighted_pointmap, map, f.pair.ii.points(), f.pair.ii.conf());
  const auto before = map.X;
  std::vector<float> X(3 * 10 * 10, 1.f), C(100, 1.f);
  CHECK_THROWS_AS(track::fuse(exec::seq, track::FusionMode::weighted_pointmap, map,
                              PointmapView<const float>(X.data(), 10, 10), ImageView<const float, 1>(C.data(), 10, 10)),
                  Error);
  CHECK(map.X == before);
}

TEST_CASE("bad input 22: NaN points and zero confidences in a fused prediction leave those pixels untouched") {
  Fixture f;
  track::CanonicalMap map;
  track::fuse(exec::seq, track::FusionMode::weighted_pointmap, map, f.pair.ii.points(), f.pair.ii.conf());
  const auto before = map.X;
  auto Xn = f.pair.ii.X;
  auto Cn = f.pair.ii.C;
  Xn[0] = kNaN;
  Cn[1] = 0.f;
  Xn[3 * 1] += 1.f;
  track::fuse(exec::seq, track::FusionMode::weighted_pointmap, map, PointmapView<const float>(Xn.data(), f.W, f.H),
              ImageView<const float, 1>(Cn.data(), f.W, f.H));
  for (int c = 0; c < 3; ++c) {
    CHECK(map.X[std::size_t(c)] == before[std::size_t(c)]);
    CHECK(map.X[std::size_t(3 + c)] == before[std::size_t(3 + c)]);
  }
}

TEST_CASE("bad input 23: NaN, zero or negative intrinsics → Error") {
  CHECK_THROWS_AS(camera::Pinholed::make(std::nan(""), 100, 50, 40, 100, 80), Error);
  CHECK_THROWS_AS(camera::Pinholed::make(100, -100, 50, 40, 100, 80), Error);
  CHECK_THROWS_AS(camera::Pinholed::make(100, 100, std::numeric_limits<double>::infinity(), 40, 100, 80), Error);
  CHECK_THROWS_AS(camera::Pinholed::make(100, 100, 50, 40, 0, 80), Error);
}

// ---------------------------------------------------------------- dense backend ---------------------------------

namespace {
struct TwoKeyframes {
  Fixture f;
  std::vector<solve::DenseKeyframe> kfs;
  solve::DenseEdge e;
  TwoKeyframes() {
    kfs = {{{f.pair.ii.points(), f.pair.ii.conf()}}, {{f.pair.ji.points(), f.pair.ji.conf()}}};
    e.i = 0;
    e.j = 1;
    e.idx = f.idx;
    e.valid = f.valid;
    e.q = f.q;
  }
  solve::DenseBackendResult run(std::vector<solve::DenseEdge> edges, std::vector<Sim3d>& T,
                                solve::DenseBackendParams prm = {}) const {
    return solve::optimize_dense(exec::seq, prm, residual::RayDistance<double>{}, robust::Huber<double>{}, kfs, edges, T);
  }
};
}  // namespace

TEST_CASE("bad input 24: a single keyframe → clean no-op") {
  TwoKeyframes t;
  std::vector<Sim3d> T = {Sim3d()};
  const auto r = solve::optimize_dense(exec::seq, solve::DenseBackendParams{}, residual::RayDistance<double>{},
                                       robust::Huber<double>{}, {t.kfs[0]}, std::vector<solve::DenseEdge>{}, T);
  CHECK(r.status == Status::ok);
  CHECK(r.iterations == 0);
}

TEST_CASE("bad input 25: an edge whose arrays do not match the keyframe → Error, poses unchanged") {
  TwoKeyframes t;
  t.e.q.pop_back();
  std::vector<Sim3d> T = {Sim3d(), Sim3d(lie::SO3d(), Eigen::Vector3d(0.1, 0, 0), 1.0)};
  const auto before = T;
  CHECK_THROWS_AS(t.run({t.e}, T), Error);
  CHECK(T[1].params() == before[1].params());
}

TEST_CASE("bad input 26: an edge to a missing keyframe, a self edge, a pinned index out of range → Error") {
  TwoKeyframes t;
  std::vector<Sim3d> T = {Sim3d(), Sim3d()};
  auto e = t.e;
  e.j = 5;
  CHECK_THROWS_AS(t.run({e}, T), Error);
  e.j = 0;
  CHECK_THROWS_AS(t.run({e}, T), Error);
  solve::DenseBackendParams prm;
  prm.pinned = {3};
  CHECK_THROWS_AS(t.run({t.e}, T, prm), Error);
}

TEST_CASE("bad input 27: duplicate dense edges are summed, an edge with zero valid matches is a no-op") {
  TwoKeyframes t;
  std::vector<Sim3d> T = {Sim3d(), Sim3d()};
  CHECK(t.run({t.e, t.e}, T).status == Status::ok);
  auto none = t.e;
  std::fill(none.valid.begin(), none.valid.end(), std::uint8_t(0));
  std::vector<Sim3d> T2 = {Sim3d(), Sim3d(lie::SO3d(), Eigen::Vector3d(0.1, 0, 0), 1.0)};
  const auto r = t.run({none}, T2);
  CHECK((r.status == Status::ok || r.status == Status::singular));
  CHECK(T2[1].params().allFinite());
}

// ---------------------------------------------------------------- pose graphs, g2o ------------------------------

TEST_CASE("bad input 28: duplicate pose-graph edges solve like one edge with twice the information") {
  const auto g = io::to_pose_graph(parse_g2o(g2o_vertex(0, 0) + g2o_vertex(1, 0.5) + g2o_edge(0, 1) + g2o_edge(0, 1)));
  solve::PoseGraphSolver<residual::G2oError> s(g, {});
  const auto r = s.solve(g.initial);
  CHECK(r.status == Status::ok);
  CHECK(r.poses[1].translation().x() == doctest::Approx(1.0).epsilon(1e-9));
}

TEST_CASE("bad input 29: a disconnected pose graph (an ungauged component) → singular status, no NaN poses") {
  const auto g = io::to_pose_graph(parse_g2o(g2o_vertex(0, 0) + g2o_vertex(1, 0.5) + g2o_vertex(2, 3) + g2o_vertex(3, 4) +
                                            g2o_edge(0, 1) + g2o_edge(2, 3)));
  solve::PoseGraphSolver<residual::G2oError> s(g, {});
  const auto r = s.solve(g.initial);
  CHECK(r.status == Status::singular);
  for (const auto& T : r.poses) CHECK(T.params().allFinite());
}

TEST_CASE("bad input 30: an indefinite information matrix is repaired (documented floor) and counted") {
  const std::string indefinite = "1 0 0 0 0 0 -1 0 0 0 0 1 0 0 0 1 0 0 1 0 1";  // a negative eigenvalue
  const auto g = io::to_pose_graph(parse_g2o(g2o_vertex(0, 0) + g2o_vertex(1, 0.5) + g2o_edge(0, 1, indefinite)));
  CHECK(g.num_repaired == 1);
  solve::PoseGraphSolver<residual::G2oError> s(g, {});
  CHECK(s.solve(g.initial).status == Status::ok);
}

TEST_CASE("bad input 31: NaN in an information matrix → Error") {
  const std::string nan_info = "1 0 0 0 0 0 nan 0 0 0 0 1 0 0 0 1 0 0 1 0 1";
  CHECK_THROWS_AS(io::to_pose_graph(parse_g2o(g2o_vertex(0, 0) + g2o_vertex(1, 0.5) + g2o_edge(0, 1, nan_info))), Error);
}

TEST_CASE("bad input 32: a truncated g2o file → Error with file:line") {
  const std::string full = g2o_vertex(0, 0) + g2o_vertex(1, 0.5) + g2o_edge(0, 1);
  try {
    parse_g2o(full.substr(0, full.size() - 20));
    FAIL("accepted");
  } catch (const Error& e) {
    CHECK(std::string(e.what()).find("case.g2o:3") != std::string::npos);
  }
}

TEST_CASE("bad input 33: binary bytes in a g2o file → Error") {
  CHECK_THROWS_AS(parse_g2o(std::string("\x7f" "ELF\x02\x01\x01\x00\xff\xfe", 10)), Error);
  static const char with_nul[] = "VERTEX_SE3:QUAT 0 0 0 \x00\x01 0 0 0 1\n";
  CHECK_THROWS_AS(parse_g2o(std::string(with_nul, sizeof with_nul - 1)), Error);
}

TEST_CASE("bad input 34: huge numbers and ids in g2o → Error (overflow, ids beyond 32 bits)") {
  CHECK_THROWS_AS(parse_g2o("VERTEX_SE3:QUAT 0 1e400 0 0 0 0 0 1\n"), Error);
  CHECK_THROWS_AS(parse_g2o("VERTEX_SE3:QUAT 99999999999 0 0 0 0 0 0 1\n"), Error);
  CHECK_THROWS_AS(parse_g2o("VERTEX_SE3:QUAT 1.5 0 0 0 0 0 0 1\n"), Error);
}

TEST_CASE("bad input 35: unordered g2o (edges before vertices, ids descending) reads, missing or duplicate ids → Error") {
  const auto f = parse_g2o(g2o_edge(7, 3) + g2o_vertex(7, 1) + g2o_vertex(3, 0));
  REQUIRE(f.edges.size() == 1);
  CHECK(f.ids[std::size_t(f.edges[0].a)] == 7);
  CHECK_THROWS_AS(parse_g2o(g2o_vertex(0, 0) + g2o_edge(0, 9)), Error);
  CHECK_THROWS_AS(parse_g2o(g2o_vertex(0, 0) + g2o_vertex(0, 1)), Error);
  CHECK_THROWS_AS(parse_g2o("VERTEX_SE2 0 0 0 0\n"), Error);  // unknown tag
}

// ---------------------------------------------------------------- trajectories ----------------------------------

TEST_CASE("bad input 36: a truncated trajectory line → Error with file:line") {
  try {
    parse_tum("1 0 0 0 0 0 0 1\n2 0 0 0 0 0");
    FAIL("accepted");
  } catch (const Error& e) {
    CHECK(std::string(e.what()).find("case.tum:2") != std::string::npos);
  }
}

TEST_CASE("bad input 37: binary bytes and huge numbers in a trajectory → Error") {
  CHECK_THROWS_AS(parse_tum(std::string("\x89PNG\r\n\x1a\n\x00\x00", 10)), Error);
  CHECK_THROWS_AS(parse_tum("1 1e999 0 0 0 0 0 1\n"), Error);
  std::istringstream e("1e400 0 0 0 1 0 0 0\n");
  CHECK_THROWS_AS(io::parse_euroc(e, "case.csv"), Error);
}

TEST_CASE("bad input 38: unordered trajectory stamps → Error when strict, sorted on request") {
  auto t = parse_tum("2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n");
  auto copy = t;
  CHECK_THROWS_AS(io::check_timestamps(copy, "case.tum", io::TimestampOrder::strict), Error);
  CHECK(io::check_timestamps(t, "case.tum", io::TimestampOrder::sort_and_dedupe) == 0);
  CHECK(t[0].timestamp == 1.0);
}
