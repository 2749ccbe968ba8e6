// The synthetic scene and MASt3R-like predictor: ray casting, determinism, descriptor consistency across views,
// confidence behaviour, noise knobs, fisheye imaging, and matching + tracking in uncalibrated mode on a fisheye.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "rayslam/match/match.hpp"
#include "rayslam/residual/models.hpp"
#include "rayslam/track/tracker.hpp"
#include "rayslam/synth/overlap.hpp"
#include "support/synth_pairs.hpp"

using namespace rayslam;
using namespace rayslam::synth;

TEST_CASE("ray casting: nearest hit, inside the room, normals face the camera") {
  Scene sc;
  sc.room = {Eigen::Vector3d(-2, -2, -2), Eigen::Vector3d(2, 2, 2)};
  sc.spheres.push_back({Eigen::Vector3d(0, 0, 1), 0.5});
  sc.boxes.push_back({Eigen::Vector3d(-0.25, -0.25, -1.5), Eigen::Vector3d(0.25, 0.25, -1.0)});
  Hit h;
  REQUIRE(sc.cast(Eigen::Vector3d::Zero(), Eigen::Vector3d(0, 0, 1), &h));
  CHECK(h.t == doctest::Approx(0.5));
  CHECK(h.normal.z() == doctest::Approx(-1.0));
  REQUIRE(sc.cast(Eigen::Vector3d::Zero(), Eigen::Vector3d(0, 0, -1), &h));
  CHECK(h.t == doctest::Approx(1.0));  // the box's near face
  REQUIRE(sc.cast(Eigen::Vector3d::Zero(), Eigen::Vector3d(1, 0, 0), &h));
  CHECK(h.t == doctest::Approx(2.0));  // the wall
  CHECK(h.surface == 0);
  CHECK(h.normal.x() == doctest::Approx(-1.0));
}

TEST_CASE("predictor: deterministic, same surface point gives the same descriptor in both views") {
  const auto P = rayslam_test::make_predictor(NoiseModel::standard(), 64, 48);
  std::mt19937_64 r1(3), r2(3);
  const auto a = rayslam_test::make_pair(P, r1, 5.0, 0.1, 42);
  const auto b = rayslam_test::make_pair(P, r2, 5.0, 0.1, 42);
  CHECK(a.pred.ii.X == b.pred.ii.X);
  CHECK(a.pred.ji.D == b.pred.ji.D);
  // Noise-free: D_ji[n] equals D_ii at the true match up to the sub-pixel offset (descriptors are smooth).
  const auto Pn = rayslam_test::make_predictor(NoiseModel::none(), 64, 48);
  std::mt19937_64 r3(5);
  const auto s = rayslam_test::make_pair(Pn, r3, 3.0, 0.05, 1);
  int n_checked = 0;
  double mean_dot = 0;
  for (int n = 0; n < 64 * 48; ++n) {
    Eigen::Vector2d p;
    if (!Pn.true_match(s.T_WCi, s.ri, s.rj, n, &p)) continue;
    const Eigen::Vector3d world = s.rj.world[n];
    const auto d1 = Pn.scene().descriptors(world);
    double dot = 0;
    for (int c = 0; c < 24; ++c) dot += d1[c] * s.pred.ji.D[24 * n + c];
    mean_dot += dot;
    ++n_checked;
  }
  REQUIRE(n_checked > 100);
  CHECK(mean_dot / n_checked == doctest::Approx(1.0).epsilon(1e-5));
  // Unit norm.
  double nrm = 0;
  for (int c = 0; c < 24; ++c) nrm += s.pred.ii.D[c] * s.pred.ii.D[c];
  CHECK(nrm == doctest::Approx(1.0).epsilon(1e-5));
}

TEST_CASE("predictor: both pointmaps in frame i, scale factor, confidences") {
  auto noise = NoiseModel::none();
  noise.scale_sigma = 0.2;
  const auto P = rayslam_test::make_predictor(noise, 64, 48);
  std::mt19937_64 rng(9);
  const auto s = rayslam_test::make_pair(P, rng, 3.0, 0.05, 77);
  CHECK(s.pred.scale != doctest::Approx(1.0));
  const lie::SE3d T_iW = s.T_WCi.inverse();
  for (int n = 0; n < 64 * 48; n += 97) {
    const Eigen::Vector3d xi = point_at(s.pred.ii.points(), n).cast<double>();
    const Eigen::Vector3d xj = point_at(s.pred.ji.points(), n).cast<double>();
    CHECK((xi - s.pred.scale * T_iW.act(s.ri.world[n])).norm() < 1e-5 * xi.norm());
    CHECK((xj - s.pred.scale * T_iW.act(s.rj.world[n])).norm() < 1e-5 * xj.norm());
    CHECK(s.pred.ii.C[n] >= 1.0f);
    CHECK(s.pred.ii.Q[n] >= 0.0f);
  }
  // Depth edges get low confidence: a sphere in front of a wall, seen head-on.
  Scene sc;
  sc.room = {Eigen::Vector3d(-3, -3, -1), Eigen::Vector3d(3, 3, 4)};
  sc.spheres.push_back({Eigen::Vector3d(0, 0, 2), 0.6});
  const Predictor Ps(sc, ImagingModel::pinhole(64, 48, 50), NoiseModel::none());
  const auto m = Ps.predict_mono(lie::SE3d(), 1);
  const auto r = Ps.render(lie::SE3d());
  std::vector<float> edge, flat;
  for (int v = 1; v < 47; ++v)
    for (int u = 1; u < 63; ++u) {
      const int k = u + 64 * v;
      const double rr = r.range[k];
      const bool e = std::abs(r.range[k + 1] - rr) > 0.05 * rr || std::abs(r.range[k - 1] - rr) > 0.05 * rr ||
                     std::abs(r.range[k + 64] - rr) > 0.05 * rr || std::abs(r.range[k - 64] - rr) > 0.05 * rr;
      (e ? edge : flat).push_back(m.C[k]);
    }
  REQUIRE(edge.size() > 20);
  std::sort(edge.begin(), edge.end());
  std::sort(flat.begin(), flat.end());
  CHECK(edge[edge.size() / 2] < 0.5f * flat[flat.size() / 2]);
}

TEST_CASE("predictor: the outlier knob replaces that fraction of points") {
  auto noise = NoiseModel::none();
  noise.outlier_fraction = 0.2;
  const auto P = rayslam_test::make_predictor(noise, 64, 48);
  const auto Pc = rayslam_test::make_predictor(NoiseModel::none(), 64, 48);
  const lie::SE3d T;
  const auto a = P.predict_mono(T, 1), b = Pc.predict_mono(T, 1);
  int moved = 0;
  for (int n = 0; n < 64 * 48; ++n)
    moved += (point_at(a.points(), n) - point_at(b.points(), n)).norm() > 1e-3f;
  CHECK(double(moved) / (64 * 48) == doctest::Approx(0.2).epsilon(0.15));
  CHECK_THROWS_AS(NoiseModel::preset("loud"), Error);
}

TEST_CASE("fisheye: rays and projections invert, and pixels outside the field of view are NaN") {
  const auto cam = ImagingModel::fisheye(128, 96, 40.0, 1.4);
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(0, 127), v(0, 95);
  for (int i = 0; i < 500; ++i) {
    Eigen::Vector3d d;
    const double uu = u(rng), vv = v(rng);
    if (!cam.ray(uu, vv, &d)) continue;
    Eigen::Vector2d p;
    REQUIRE(cam.project(2.5 * d, &p));
    CHECK((p - Eigen::Vector2d(uu, vv)).norm() < 1e-9);
  }
  const Predictor P(rayslam_test::make_predictor(NoiseModel::none()).scene(), cam, NoiseModel::none());
  const auto m = P.predict_mono(lie::SE3d(), 1);
  CHECK(std::isnan(m.X[0]));  // the image corner is outside a 1.5 rad fisheye
  CHECK(m.C[0] == 0.f);
  CHECK(std::isfinite(m.X[3 * (64 + 128 * 48)]));
}

TEST_CASE("uncalibrated mode on a fisheye: matching and ray tracking need no pinhole") {
  const auto P = rayslam_test::make_predictor(NoiseModel::none(), 256, 192, 4, true);
  std::mt19937_64 rng(12);
  const auto s = rayslam_test::make_pair(P, rng, 5.0, 0.08, 3);
  const auto m = match::match(exec::seq, match::MatchParams{}, s.pred.ii.points(), s.pred.ji.points(),
                              s.pred.ii.desc(), s.pred.ji.desc());
  int covis = 0, right = 0;
  for (int n = 0; n < 256 * 192; ++n) {
    Eigen::Vector2d pt;
    if (!P.true_match(s.T_WCi, s.ri, s.rj, n, &pt)) continue;
    if (pt.x() < 1 || pt.y() < 1 || pt.x() > 254 || pt.y() > 190) continue;
    ++covis;
    right += (Eigen::Vector2d(m.idx[n] % 256, m.idx[n] / 256) - pt).cwiseAbs().maxCoeff() <= 0.5 + 1e-9;
  }
  CHECK(double(right) / covis > 0.99);
  // Track image j against image i with the matches: X_frame = X_ii (frame i = image 1), keyframe = image j seen
  // through the pair (X_ji is image j's points in frame i, so the pose to find is the identity in i's frame).
  std::vector<float> q(m.idx.size());
  for (size_t n = 0; n < q.size(); ++n) q[n] = std::sqrt(s.pred.ii.Q[m.idx[n]] * s.pred.ji.Q[n]);
  track::TrackInput in;
  in.X_frame = s.pred.ii.points();
  in.C_frame = s.pred.ii.conf();
  in.X_kf = s.pred.ji.points();
  in.C_kf = s.pred.ji.conf();
  in.idx = m.idx.data();
  in.valid = m.valid.data();
  in.q = q.data();
  in.p_sub = m.p.data();
  const lie::Sim3d T0 = lie::Sim3d::exp(0.02 * lie::Sim3d::Tangent::Ones());
  const auto r = track::track(exec::seq, track::TrackParams{}, residual::RayDistance<double>{}, robust::Huber<double>{},
                              in, T0);
  REQUIRE(r.status == Status::ok);
  CHECK(r.T_kf.log().norm() < 1e-3);
}

TEST_CASE("predictor: confidences are scale-invariant (far range relative to the mean range), absolute when asked") {
  // The same room, camera path and noise at 1× and 4× the size: MASt3R's confidence does not see the metric scale.
  auto scaled = [](double k) {
    Scene sc;
    sc.room = {Eigen::Vector3d(-3, -2, -1) * k, Eigen::Vector3d(3, 2, 9) * k};
    sc.spheres.push_back({Eigen::Vector3d(0.5, 0, 3) * k, 0.6 * k});
    return sc;
  };
  auto noise = NoiseModel::none();
  const Predictor small(scaled(1.0), ImagingModel::pinhole(64, 48, 50), noise);
  const Predictor big(scaled(4.0), ImagingModel::pinhole(64, 48, 50), noise);
  const auto a = small.predict_mono(lie::SE3d(), 1), b = big.predict_mono(lie::SE3d(), 1);
  int far_low = 0;
  for (std::size_t k = 0; k < a.Q.size(); ++k) {
    CHECK(a.Q[k] == doctest::Approx(b.Q[k]).epsilon(1e-4));
    CHECK(a.C[k] == doctest::Approx(b.C[k]).epsilon(1e-4));
  }
  // far_ratio 0: R = far_range metres, so the big room's far wall (≈ 36 m) loses its confidence.
  noise.far_ratio = 0;
  const Predictor big_abs(scaled(4.0), ImagingModel::pinhole(64, 48, 50), noise);
  const auto c = big_abs.predict_mono(lie::SE3d(), 1);
  for (std::size_t k = 0; k < c.Q.size(); ++k) far_low += c.Q[k] < 1.5f && a.Q[k] > 1.5f;
  CHECK(far_low > int(c.Q.size()) / 2);
}

TEST_CASE("view overlap and lost runs: a view overlaps itself fully, its reverse not at all, a zoomed view only its part (mutual), delays count from overlap") {
  Scene sc;
  sc.room = {Eigen::Vector3d(-3, -3, -3), Eigen::Vector3d(3, 3, 3)};
  const Predictor P(sc, ImagingModel::pinhole(64, 48, 50), NoiseModel::none());
  const lie::SE3d a, turned(lie::SO3d::exp(Eigen::Vector3d(0, M_PI, 0)), Eigen::Vector3d::Zero());
  const Render ra = P.render(a), rt = P.render(turned);
  CHECK(view_overlap(P, a, ra, ra) == doctest::Approx(1.0));
  CHECK(view_overlap(P, a, ra, rt) == 0.0);
  CHECK_THROWS_AS(view_overlap(P, a, ra, ra, 0), Error);
  // Zoomed in on the wall ahead (3 m closer to it, 1 m from it): all of the near view lies in the far one, but the
  // near view holds only a small part of the far one, and the mutual overlap is that small part.
  const lie::SE3d near(lie::SO3d(), Eigen::Vector3d(0, 0, 2));
  const Render rn = P.render(near);
  const double in_far = view_overlap(P, a, ra, rn), in_near = view_overlap(P, near, rn, ra);
  CHECK(in_far > 0.9);
  CHECK(in_near < 0.5);
  CHECK(mutual_view_overlap(P, a, ra, near, rn) == doctest::Approx(in_near));
  CHECK(mutual_view_overlap(P, near, rn, a, ra) == doctest::Approx(in_near));
  // Frames 0–9: 0–2 tracked facing forward (keyframe at 0), 3–4 lost facing backward, 5–7 lost facing forward
  // again, 8–9 tracked: one lost run [3, 8), overlapping from frame 5, relocalised 3 frames later.
  std::vector<lie::SE3d> poses;
  std::vector<bool> has_pose;
  for (int f = 0; f < 10; ++f) {
    poses.push_back(f == 3 || f == 4 ? turned : a);
    has_pose.push_back(f < 3 || f >= 8);
  }
  const auto runs = relocalization_delays(P, poses, has_pose, {0}, 0.5);
  REQUIRE(runs.size() == 1);
  CHECK(runs[0].first == 3);
  CHECK(runs[0].end == 8);
  CHECK(runs[0].overlapping == 5);
  CHECK(runs[0].delay == 3);
  CHECK(runs[0].best_overlap == doctest::Approx(1.0));
  // A run that never ends counts to the last frame; one whose views never overlap has no delay.
  has_pose = {true, false, false, false};
  poses = {a, turned, turned, a};
  const auto open = relocalization_delays(P, poses, has_pose, {0}, 0.5);
  REQUIRE(open.size() == 1);
  CHECK(open[0].end == 4);
  CHECK(open[0].delay == 1);
  has_pose = {true, false, true};
  poses = {a, turned, a};
  const auto apart = relocalization_delays(P, poses, has_pose, {0}, 0.5);
  REQUIRE(apart.size() == 1);
  CHECK(apart[0].overlapping == -1);
  CHECK(apart[0].delay == 0);
}
