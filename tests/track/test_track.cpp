// Frame-to-keyframe tracking: recovery of random Sim(3) poses for every residual model and robust loss, graceful
// degradation with outliers, residual Jacobians against central differences, a user-written residual model,
// statuses for singular systems and bad input.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <string>

#include "rayslam/core/cast.hpp"
#include "rayslam/residual/models.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/track/tracker.hpp"
#include "support/property.hpp"
#include "support/synth_pairs.hpp"

using namespace rayslam;
using lie::Sim3d;
using rayslam_test::check_property;
using rayslam_test::Trial;

namespace {

/// A keyframe k and a frame f related by a random Sim(3) (rotation ≤ 10°, translation ≤ 10 % of the median depth,
/// scale 0.8–1.25), with ground-truth correspondences. X_frame is the frame's metric pointmap divided by the scale,
/// so the true T_kf is (R, t, s).
struct TrackCase {
  synth::ImagePrediction kf, fr;
  std::vector<std::int32_t> idx;
  std::vector<std::uint8_t> valid;
  std::vector<float> q;
  std::vector<float> p_sub;  ///< true sub-pixel matches
  Sim3d T_true;
  double depth = 2.0;
  camera::Pinholed cam;
};

template <class Rng>
TrackCase make_case(const synth::Predictor& P, Rng& rng, double outliers = 0.0) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), us(std::log(0.8), std::log(1.25));
  TrackCase c;
  const auto& im = P.camera();
  c.cam = camera::Pinholed::make(im.fx, im.fy, im.cx, im.cy, im.width, im.height);
  const lie::SE3d T_WCk(lie::SO3d::exp(Eigen::Vector3d(0.2 * u(rng), 3.0 * u(rng), 0.1 * u(rng))),
                        Eigen::Vector3d(0.2 * u(rng), 0.2 * u(rng), 0.2 * u(rng)));
  const auto rk = P.render(T_WCk);
  std::vector<double> ranges;
  for (int n = 0; n < rk.width * rk.height; n += 7)
    if (rk.hit[n]) ranges.push_back(rk.range[n]);
  std::nth_element(ranges.begin(), ranges.begin() + ranges.size() / 2, ranges.end());
  c.depth = ranges[ranges.size() / 2];
  Eigen::Vector3d w(u(rng), u(rng), u(rng)), t(u(rng), u(rng), u(rng));
  w = w.normalized() * (10.0 * M_PI / 180.0) * std::abs(u(rng));
  t = t.normalized() * 0.1 * c.depth * std::abs(u(rng));
  const double s = std::exp(us(rng));
  const lie::SE3d T_kf_rigid(lie::SO3d::exp(w), t);
  const lie::SE3d T_WCf = T_WCk * T_kf_rigid;
  c.T_true = Sim3d(T_kf_rigid.so3(), T_kf_rigid.translation(), s);
  c.kf = P.predict_mono(T_WCk, 1);
  c.fr = P.predict_mono(T_WCf, 2);
  for (auto& x : c.fr.X) x = float(x / s);
  const auto rf = P.render(T_WCf);
  const int N = rk.width * rk.height, W = rk.width;
  c.idx.assign(N, 0);
  c.valid.assign(N, 0);
  c.q.assign(N, 0.f);
  c.p_sub.assign(2 * N, 0.f);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  for (int n = 0; n < N; ++n) {
    Eigen::Vector2d p;
    if (!P.true_match(T_WCf, rf, rk, n, &p)) continue;  // keyframe pixel n seen from the frame
    const int j = int(std::lround(p.x())) + W * int(std::lround(p.y()));
    c.idx[n] = j;
    c.valid[n] = 1;
    c.q[n] = std::sqrt(c.fr.Q[j] * c.kf.Q[n]);
    c.p_sub[2 * n] = float(p.x());
    c.p_sub[2 * n + 1] = float(p.y());
    if (outliers > 0 && u01(rng) < outliers) {  // a wrong match: a random frame pixel
      c.idx[n] = int(u01(rng) * (N - 1));
    }
  }
  return c;
}

track::TrackInput input_of(const TrackCase& c, bool sub_pixel = false) {
  track::TrackInput in;
  in.X_frame = c.fr.points();
  in.X_kf = c.kf.points();
  in.C_frame = c.fr.conf();
  in.C_kf = c.kf.conf();
  in.idx = c.idx.data();
  in.valid = c.valid.data();
  in.q = c.q.data();
  in.p_sub = sub_pixel ? c.p_sub.data() : nullptr;
  return in;
}

/// Pose error: the largest of the rotation angle, the translation error relative to depth and |log scale ratio|.
double pose_error(const Sim3d& a, const Sim3d& b, double depth) {
  return std::max({(a.so3().inverse() * b.so3()).log().norm(), (a.translation() - b.translation()).norm() / depth,
                   std::abs(std::log(a.scale() / b.scale()))});
}

residual::RayDistance<double> ray_model() { return {}; }
residual::PixelLogDepth<double> calib_model(const camera::Pinholed& cam) {
  residual::PixelLogDepth<double> m;
  m.cam = cam;
  return m;
}

template <class Model, class Loss>
void check_recovery(const std::string& name, const Model& model_proto, const Loss& loss, bool anneal) {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::none());
  check_property("track noise-free " + name, 6, [&](auto& rng, int) {
    const TrackCase c = make_case(P, rng);
    Model model = model_proto;
    if constexpr (std::is_same<Model, residual::PixelLogDepth<double>>::value) model.cam = c.cam;
    track::TrackParams prm;
    prm.anneal_robust_scale = anneal;
    prm.rel_error = 1e-12;
    prm.delta_norm = 1e-12;
    prm.max_iters = 60;
    const auto r = track::track(exec::seq, prm, model, loss, input_of(c, true), Sim3d());
    const double e = r.status == Status::ok ? pose_error(r.T_kf, c.T_true, c.depth) : 1e9;
    return Trial{e, 1e-4, std::string("status ") + to_string(r.status) + ", iterations " + std::to_string(r.iterations)};
  });
}

}  // namespace

TEST_CASE("tracking recovers a random Sim(3) from identity, noise-free, ray + distance, every loss") {
  check_recovery("ray/none", ray_model(), robust::NoLoss<double>{}, false);
  check_recovery("ray/huber", ray_model(), robust::Huber<double>{}, false);
  check_recovery("ray/cauchy", ray_model(), robust::Cauchy<double>{}, true);
  check_recovery("ray/tukey", ray_model(), robust::Tukey<double>{}, true);
  check_recovery("ray/geman-mcclure", ray_model(), robust::GemanMcClure<double>{}, true);
  check_recovery("ray/student-t", ray_model(), robust::StudentT<double>{}, true);
}

TEST_CASE("tracking recovers a random Sim(3) from identity, noise-free, pixel + log-depth, every loss") {
  const camera::Pinholed cam;  // replaced per case
  check_recovery("calib/none", calib_model(cam), robust::NoLoss<double>{}, false);
  check_recovery("calib/huber", calib_model(cam), robust::Huber<double>{}, false);
  check_recovery("calib/cauchy", calib_model(cam), robust::Cauchy<double>{}, true);
  check_recovery("calib/tukey", calib_model(cam), robust::Tukey<double>{}, true);
  check_recovery("calib/geman-mcclure", calib_model(cam), robust::GemanMcClure<double>{}, true);
  check_recovery("calib/student-t", calib_model(cam), robust::StudentT<double>{}, true);
}

TEST_CASE("tracking with 20 % wrong matches: Huber beats no robust loss") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::none());
  check_property("huber vs none at 20% outliers", 5, [&](auto& rng, int) {
    const TrackCase c = make_case(P, rng, 0.2);
    track::TrackParams prm;
    const auto rn = track::track(exec::seq, prm, ray_model(), robust::NoLoss<double>{}, input_of(c), Sim3d());
    const auto rh = track::track(exec::seq, prm, ray_model(), robust::Huber<double>{}, input_of(c), Sim3d());
    const double en = pose_error(rn.T_kf, c.T_true, c.depth), eh = pose_error(rh.T_kf, c.T_true, c.depth);
    if (rayslam_test::verbose()) MESSAGE("20% outliers: error none " << en << ", huber " << eh);
    // Huber must be better, and by a margin.
    return Trial{eh / en, 0.5, "huber error / none error"};
  });
}

TEST_CASE("tracking: par equals seq to rounding") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::standard());
  std::mt19937_64 rng(9);
  const TrackCase c = make_case(P, rng);
  exec::ThreadPool pool(2);
  const auto a = track::track(exec::seq, track::TrackParams{}, ray_model(), robust::Huber<double>{}, input_of(c), Sim3d());
  const auto b = track::track(exec::Par(pool), track::TrackParams{}, ray_model(), robust::Huber<double>{}, input_of(c),
                              Sim3d());
  CHECK(a.iterations == b.iterations);
  CHECK((a.T_kf.params() - b.T_kf.params()).norm() < 1e-9);
  CHECK(pose_error(a.T_kf, c.T_true, c.depth) < 0.05);  // default noise: still tracks
}

namespace {

/// A residual model written by a user: bearing + log-range, r = [ψ(P) − ψ(X_m); log‖P‖ − log‖X_m‖] (a distance
/// error relative to the range). Nothing else changes to use it.
struct RayLogRange {
  using Scalar = double;
  static constexpr int Dim = 4;
  using Vec3 = Eigen::Vector3d;
  using Residual = Eigen::Vector4d;
  using Jacobian = Eigen::Matrix<double, 4, 3>;
  double sigma_ray = 0.003, sigma_log_range = 0.01;
  Vec3 prepare_measurement(const Vec3& X, double, double) const { return X; }
  Vec3 prepare_source(const Vec3& X, double, double) const { return X; }
  bool evaluate(const Vec3& P, const Vec3& Xm, double, double, double q, Residual* r, Jacobian* J, Residual* s) const {
    const double n = P.norm(), nm = Xm.norm();
    if (!(n > 1e-9) || !(nm > 1e-9)) return false;
    r->head<3>() = P / n - Xm / nm;
    (*r)[3] = std::log(n) - std::log(nm);
    J->topRows<3>() = (Eigen::Matrix3d::Identity() - (P / n) * (P / n).transpose()) / n;
    J->row(3) = P.transpose() / (n * n);
    *s << std::sqrt(q) / sigma_ray, std::sqrt(q) / sigma_ray, std::sqrt(q) / sigma_ray, std::sqrt(q) / sigma_log_range;
    return true;
  }
};

template <class Model>
double max_jacobian_error(const Model& model, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  double worst = 0;
  for (int trial = 0; trial < 1000; ++trial) {
    const Sim3d T = Sim3d::exp((Sim3d::Tangent() << 0.1 * u(rng), 0.1 * u(rng), 0.1 * u(rng), 0.2 * u(rng),
                                0.2 * u(rng), 0.2 * u(rng), 0.2 * u(rng)).finished());
    const Eigen::Vector3d Xs(u(rng), 0.7 * u(rng), 2.0 + u(rng));
    const Eigen::Vector3d Xm = T.act(Xs) + 0.01 * Eigen::Vector3d(u(rng), u(rng), u(rng));
    typename Model::Residual r, s;
    Eigen::Matrix<double, Model::Dim, 7> J, Jn;
    const double um = 100 + 50 * u(rng), vm = 80 + 40 * u(rng);
    if (!residual::residual_and_jacobian(model, T, Xs, Xm, um, vm, 2.0, &r, &J, &s)) continue;
    bool ok = true;
    for (int i = 0; i < 7; ++i) {
      Sim3d::Tangent d = Sim3d::Tangent::Zero();
      d[i] = 1e-6;
      typename Model::Residual rp = Model::Residual::Zero(), rm = Model::Residual::Zero();
      Eigen::Matrix<double, Model::Dim, 7> Jx;
      ok = ok && residual::residual_and_jacobian(model, Sim3d::exp(d) * T, Xs, Xm, um, vm, 2.0, &rp, &Jx, &s);
      ok = ok && residual::residual_and_jacobian(model, Sim3d::exp(-d) * T, Xs, Xm, um, vm, 2.0, &rm, &Jx, &s);
      Jn.col(i) = (rp - rm) / 2e-6;
    }
    if (!ok) continue;  // the perturbation crossed the model's validity border
    worst = std::max(worst, (J - Jn).norm() / std::max(1.0, J.norm()));
  }
  return worst;
}

}  // namespace

TEST_CASE("residual Jacobians equal central differences") {
  std::mt19937_64 rng(rayslam_test::seed_for("residual jacobians"));
  INFO("seed " << rayslam_test::seed_for("residual jacobians"));
  CHECK(max_jacobian_error(residual::RayDistance<double>{}, rng) < 1e-6);
  CHECK(max_jacobian_error(calib_model(camera::Pinholed::make(200, 190, 127.5, 95.5, 256, 192)), rng) < 1e-6);
  CHECK(max_jacobian_error(residual::PointError<double>{}, rng) < 1e-6);
  CHECK(max_jacobian_error(RayLogRange{}, rng) < 1e-6);
}

TEST_CASE("a user-written residual model plugs into the tracker unchanged") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::none());
  std::mt19937_64 rng(21);
  const TrackCase c = make_case(P, rng);
  track::TrackParams prm;
  prm.rel_error = prm.delta_norm = 1e-12;
  const auto r = track::track(exec::seq, prm, RayLogRange{}, robust::Huber<double>{}, input_of(c, true), Sim3d());
  INFO("status " << std::string(to_string(r.status)));
  REQUIRE(r.status == Status::ok);
  CHECK(pose_error(r.T_kf, c.T_true, c.depth) < 1e-4);
}

TEST_CASE("tracking statuses: too few matches, singular, and bad input") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::none(), 64, 48);
  std::mt19937_64 rng(5);
  TrackCase c = make_case(P, rng);
  const track::TrackParams prm;

  SUBCASE("all matches invalid → too_few_matches, pose unchanged") {
    std::fill(c.valid.begin(), c.valid.end(), 0);
    const Sim3d T0 = Sim3d::exp(Sim3d::Tangent::Constant(0.01));
    const auto r = track::track(exec::seq, prm, ray_model(), robust::Huber<double>{}, input_of(c), T0);
    CHECK(r.status == Status::too_few_matches);
    CHECK(r.T_kf.params() == T0.params());
  }
  SUBCASE("zero confidence everywhere → too_few_matches") {
    std::fill(c.q.begin(), c.q.end(), 0.f);
    CHECK(track::track(exec::seq, prm, ray_model(), robust::Huber<double>{}, input_of(c), Sim3d()).status ==
          Status::too_few_matches);
  }
  SUBCASE("NaN points are skipped, not propagated") {
    for (size_t k = 0; k < c.fr.X.size(); k += 5) c.fr.X[k] = std::numeric_limits<float>::quiet_NaN();
    const auto r = track::track(exec::seq, prm, ray_model(), robust::Huber<double>{}, input_of(c), Sim3d());
    CHECK(r.status == Status::ok);
    CHECK(r.T_kf.params().allFinite());
  }
  SUBCASE("every correspondence on one point → singular, not a crash") {
    const auto x0 = std::vector<float>(c.fr.X.begin(), c.fr.X.begin() + 3);
    for (size_t k = 0; k < c.fr.X.size(); k += 3) std::copy(x0.begin(), x0.end(), c.fr.X.begin() + k);
    for (size_t k = 0; k < c.kf.X.size(); k += 3) std::copy(x0.begin(), x0.end(), c.kf.X.begin() + k);
    const auto r = track::track(exec::seq, prm, ray_model(), robust::NoLoss<double>{}, input_of(c), Sim3d());
    CHECK(r.status == Status::singular);
  }
  SUBCASE("mismatched sizes, empty images, out-of-range idx → rayslam::Error; inputs untouched") {
    auto in = input_of(c);
    const std::vector<float> before = c.fr.X;
    in.X_frame = PointmapView<const float>(c.fr.X.data(), c.fr.width - 1, c.fr.height);
    CHECK_THROWS_AS(track::track(exec::seq, prm, ray_model(), robust::Huber<double>{}, in, Sim3d()), Error);
    in = input_of(c);
    in.X_kf = PointmapView<const float>(c.kf.X.data(), 0, 0);
    CHECK_THROWS_AS(track::track(exec::seq, prm, ray_model(), robust::Huber<double>{}, in, Sim3d()), Error);
    in = input_of(c);
    in.q = nullptr;
    CHECK_THROWS_AS(track::track(exec::seq, prm, ray_model(), robust::Huber<double>{}, in, Sim3d()), Error);
    c.valid[0] = 1;
    c.idx[0] = 1 << 30;
    CHECK_THROWS_AS(track::track(exec::seq, prm, ray_model(), robust::Huber<double>{}, input_of(c), Sim3d()), Error);
    CHECK(c.fr.X == before);
  }
}

TEST_CASE("keyframe criterion: min(match fraction, unique fraction) < 0.333") {
  track::TrackResult r;
  r.kf_match_frac = 0.9;
  r.unique_frac = 0.5;
  CHECK_FALSE(r.needs_new_keyframe());
  r.unique_frac = 0.3;
  CHECK(r.needs_new_keyframe());
  r.unique_frac = 0.9;
  r.kf_match_frac = 0.33;
  CHECK(r.needs_new_keyframe());
  CHECK_FALSE(r.needs_new_keyframe(0.2));
}

TEST_CASE("moment and packed (device) accumulation equal the direct normal equations") {
  std::mt19937_64 rng(rayslam_test::seed_for("moments"));
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Sim3d T = Sim3d::exp(0.2 * Sim3d::Tangent::Random());
  residual::NormalEquations7<double> direct, direct_block;
  residual::MomentNormalEquations7<double> mom;
  residual::PackedNormalEquations7<double> packed;
  packed.set_zero();
  const residual::RayDistance<double> model;
  const robust::Huber<double> loss;
  for (int k = 0; k < 2000; ++k) {
    const Eigen::Vector3d Xs(u(rng), u(rng), 2 + u(rng));
    const Eigen::Vector3d Xm = T.act(Xs) + 0.01 * Eigen::Vector3d(u(rng), u(rng), u(rng));
    residual::accumulate_pose(model, loss, robust::Weighting::per_row, T, Xs, Xm, 0.0, 0.0, 2.0, direct);
    residual::accumulate_pose_moments(model, loss, robust::Weighting::per_row, T, Xs, Xm, 0.0, 0.0, 2.0, mom);
    residual::accumulate_pose_packed(model, loss, robust::Weighting::per_block, T, Xs, Xm, 0.0, 0.0, 2.0, packed);
    residual::accumulate_pose(model, loss, robust::Weighting::per_block, T, Xs, Xm, 0.0, 0.0, 2.0, direct_block);
  }
  const auto p = packed.unpack();
  CHECK((p.H - direct_block.H).norm() < 1e-12 * direct_block.H.norm());
  CHECK((p.g - direct_block.g).norm() < 1e-12 * std::max(1.0, direct_block.g.norm()));
  CHECK(p.cost == doctest::Approx(direct_block.cost));
  CHECK(p.rows == direct_block.rows);
  const auto m = mom.finalize();
  CHECK((m.H - direct.H).norm() < 1e-10 * direct.H.norm());
  CHECK((m.g - direct.g).norm() < 1e-10 * std::max(1.0, direct.g.norm()));
  CHECK(m.cost == doctest::Approx(direct.cost));
  CHECK(m.rows == direct.rows);
}

namespace {

/// A user loss without cast<T>(): the CUDA backend accumulates it in double.
struct NoCastLoss : robust::Huber<double> {
  template <class T>
  void cast() const = delete;
};

/// H, g and cost of n random correspondences at a random T (inputs representable in float, as the device stores
/// them), accumulated into Acc (PackedNormalEquations7<double>, or <float> with a float loss: the CUDA backend's
/// mixed precision) in chunks of 32, then in double, as a device thread and its block do.
template <class Acc, class Model, class Loss>
residual::NormalEquations7<double> packed_in_chunks(const Model& model, const Loss& loss, std::uint64_t seed, int n) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Sim3d::Tangent xi;
  for (int c = 0; c < 7; ++c) xi[c] = 0.2 * u(rng);
  const Sim3d T = Sim3d::exp(xi);
  residual::PackedNormalEquations7<double> total;
  total.set_zero();
  Acc chunk;
  chunk.set_zero();
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector3d Xs = Eigen::Vector3f(u(rng), u(rng), 2 + u(rng)).cast<double>();
    const Eigen::Vector3d Xm = (T.act(Xs) + 0.02 * Eigen::Vector3d(u(rng), u(rng), u(rng))).cast<float>().cast<double>();
    // The measurement pixel: Xm through the pinhole the calibrated case uses, plus up to 2 px (others ignore it).
    const double um = float(200 * Xm.x() / Xm.z() + 100 + 2 * u(rng)), vm = float(210 * Xm.y() / Xm.z() + 80 + 2 * u(rng));
    const double q = float(1.5 + u(rng));
    residual::accumulate_pose_packed(model, loss, robust::Weighting::per_row, T, Xs, Xm, um, vm, q, chunk);
    if (k % 32 == 31 || k == n - 1) {
      double v[37];
      chunk.to_array(v);
      for (int c = 0; c < 37; ++c) total.v[c] += v[c];
      chunk.set_zero();
    }
  }
  return total.unpack();
}

template <class Model, class Loss>
void check_mixed(const Model& model, const Loss& loss, const char* what) {
  static_assert(has_cast<Loss, float>::value, "the library's losses cast");
  const auto d = packed_in_chunks<residual::PackedNormalEquations7<double>>(model, loss, 41, 3000);
  const auto f = packed_in_chunks<residual::PackedNormalEquations7<float>>(model, loss.template cast<float>(), 41, 3000);
  // g nearly cancels (the correspondences scatter around T), so its error is judged through the Gauss–Newton step
  // it causes: the pose update's difference in tangent units.
  const double dH = (d.H - f.H).norm() / d.H.norm();
  const Eigen::Matrix<double, 7, 1> sd = d.H.ldlt().solve(d.g), sf = f.H.ldlt().solve(f.g);
  const double dstep = (sd - sf).norm();
  if (rayslam_test::verbose())
    MESSAGE(what << ": mixed vs double, H " << dH << ", step " << dstep << " (step " << sd.norm() << ")");
  CHECK(d.rows == f.rows);
  CHECK(d.rows > 1000);
  CHECK(dH < 1e-5);
  CHECK(dstep < 1e-7);
  CHECK(std::abs(d.cost - f.cost) <= 1e-5 * d.cost);
}

}  // namespace

TEST_CASE("mixed-precision accumulation (model and ∂r/∂T in double, weights, rows and sums in float) equals double's") {
  static_assert(!has_cast<NoCastLoss, float>::value, "a loss without cast is detected");
  static_assert(has_cast<robust::Scaled<robust::Tukey<double>>, float>::value, "Scaled casts through its loss");
  check_mixed(residual::RayDistance<double>{}, robust::Huber<double>{}, "ray distance, Huber");
  check_mixed(residual::PointError<double>{}, robust::Cauchy<double>{}, "point error, Cauchy");
  residual::PixelLogDepth<double> calib;
  calib.cam = camera::Pinholed::make(200.0, 210.0, 100.0, 80.0, 200, 160);
  check_mixed(calib, robust::Scaled<robust::Tukey<double>>{robust::Tukey<double>{}, 4.0}, "pixel log-depth, Tukey");
  check_mixed(residual::RayDistance<double>{}, robust::StudentT<double>{}, "ray distance, Student-t");
  check_mixed(residual::RayDistance<double>{}, robust::GemanMcClure<double>{}, "ray distance, Geman-McClure");
  check_mixed(residual::PointError<double>{}, robust::NoLoss<double>{}, "point error, no loss");
  // The cast keeps the parameters.
  const auto t = robust::Scaled<robust::StudentT<double>>{robust::StudentT<double>{3.0, 2.0}, 4.0}.cast<float>();
  CHECK(t.loss.nu == 3.f);
  CHECK(t.loss.k == 2.f);
  CHECK(t.mu2 == 4.f);
}
