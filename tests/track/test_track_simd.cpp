// The tracker's AVX2 lanes (track/ray_lanes_avx2.hpp) against the portable moment accumulation: the same normal
// equations to rounding for random correspondences (valid, near the range gate, zero, infinite and NaN points), every
// weighting, the lane-native losses and the per-lane fallback; and the same tracking result with the lanes on and off.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "rayslam/residual/models.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/track/tracker.hpp"
#include "support/property.hpp"

using namespace rayslam;
using lie::Sim3d;
using rayslam_test::check_property;
using rayslam_test::Trial;

#if RAYSLAM_X86_SIMD
namespace {

struct Corr {
  Eigen::Vector3d xs, xm;
  double q;
};

template <class Rng>
Eigen::Vector3d random_point(Rng& rng, bool allow_bad) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), d(0.3, 8.0), c(0.0, 1.0);
  Eigen::Vector3d x(u(rng), u(rng), 1.0);
  x = x.normalized() * d(rng);
  if (!allow_bad) return x;
  const double p = c(rng);
  if (p < 0.03) return Eigen::Vector3d::Zero();
  if (p < 0.05) return Eigen::Vector3d(std::numeric_limits<double>::quiet_NaN(), 1.0, 2.0);
  if (p < 0.07) return Eigen::Vector3d(HUGE_VAL, 1.0, 2.0);
  if (p < 0.09) return x.normalized() * 1.0000001e-6;  // at the range gate
  return x;
}

/// Relative difference of the normal equations: max |ΔH|, |Δg| over the largest entry, and |Δcost| over the cost.
double ne_difference(const residual::NormalEquations7<double>& a, const residual::NormalEquations7<double>& b) {
  const double sH = std::max(1e-300, std::max(a.H.cwiseAbs().maxCoeff(), a.g.cwiseAbs().maxCoeff()));
  double e = std::max((a.H - b.H).cwiseAbs().maxCoeff(), (a.g - b.g).cwiseAbs().maxCoeff()) / sH;
  e = std::max(e, std::abs(a.cost - b.cost) / std::max(1e-300, std::abs(a.cost)));
  if (a.rows != b.rows || !std::isfinite(e)) return 1.0;
  return e;
}

template <class Loss>
void check_lanes_equal_portable(const std::string& name, const Loss& loss) {
  if (!cpu::has_avx2_fma()) return;
  check_property("ray lanes = portable moments, " + name, 1000, [&](auto& rng, int i) {
    std::uniform_real_distribution<double> u(-1.0, 1.0), uq(0.5, 30.0);
    std::uniform_int_distribution<int> un(1, 37);
    const Sim3d T(lie::SO3d::exp(Eigen::Vector3d(u(rng), u(rng), u(rng))),
                  Eigen::Vector3d(u(rng), u(rng), u(rng)) * 0.3, std::exp(0.3 * u(rng)));
    residual::RayDistance<double> model;
    if (i % 3 == 1) model.sigma_ray = 0.01, model.sigma_dist = 0.5;
    const robust::Weighting mode = i % 2 ? robust::Weighting::per_block : robust::Weighting::per_row;
    const int n = un(rng);
    std::vector<Corr> c(static_cast<std::size_t>(n));
    track::detail::RayLaneData lanes;
    std::vector<std::size_t> kept;
    for (int k = 0; k < n; ++k) {
      // Measurements near the transformed source (inliers and outliers of the loss); sometimes bad ones.
      c[k].xs = random_point(rng, true);
      c[k].xm = (T.act(c[k].xs) + Eigen::Vector3d(u(rng), u(rng), u(rng)) * (k % 4 ? 0.002 : 0.3));
      if (k % 11 == 5) c[k].xm = random_point(rng, true);
      c[k].q = k % 13 == 7 ? 0.0 : uq(rng);
      if (lanes.push(model, c[k].xs, c[k].xm, c[k].q)) kept.push_back(std::size_t(k));
    }
    lanes.pad();
    // The portable sums over all correspondences; the lanes over the kept ones (never-usable ones dropped), split
    // into two blocks at a random point as a policy would.
    residual::MomentNormalEquations7<double> ref;
    for (const auto& x : c) residual::accumulate_pose_moments(model, loss, mode, T, x.xs, x.xm, 0.0, 0.0, x.q, ref);
    const std::ptrdiff_t m = lanes.size;
    const std::ptrdiff_t split = m ? std::uniform_int_distribution<std::ptrdiff_t>(0, m)(rng) : 0;
    auto lane = track::detail::ray_moments_avx2(model, loss, mode, T, lanes, 0, split);
    lane.add(track::detail::ray_moments_avx2(model, loss, mode, T, lanes, split, m));
    const double e = ne_difference(ref.finalize(), lane.finalize());
    // ψ(P) − ψ(X_m) cancels: P's rounding (the lanes rotate by (sR)·X, the portable path by the quaternion) grows
    // by ‖ψ‖/‖r‖ ≈ 1e3 in the residual rows, hence 1e-10 rather than a few ε.
    return Trial{e, 1e-10, "n " + std::to_string(n) + ", kept " + std::to_string(kept.size()) + ", rows " +
                               std::to_string(ref.rows) + " / " + std::to_string(lane.rows)};
  });
}

}  // namespace

TEST_CASE("ray lanes: the portable normal equations to rounding, every weighting and loss") {
  if (!cpu::has_avx2_fma()) {
    MESSAGE("this CPU has no AVX2/FMA: the lanes are not run");
    return;
  }
  check_lanes_equal_portable("huber", robust::Huber<double>{});
  check_lanes_equal_portable("scaled huber", robust::Scaled<robust::Huber<double>>{robust::Huber<double>{}, 6.25});
  check_lanes_equal_portable("cauchy (per-lane loss)", robust::Cauchy<double>{});
  check_lanes_equal_portable("no loss", robust::NoLoss<double>{});
  check_lanes_equal_portable("scaled tukey", robust::Scaled<robust::Tukey<double>>{robust::Tukey<double>{}, 4.0});
}

TEST_CASE("ray lanes: an empty range and all-rejected lanes give zero sums") {
  if (!cpu::has_avx2_fma()) return;
  residual::RayDistance<double> model;
  track::detail::RayLaneData lanes;
  lanes.pad();
  const auto z = track::detail::ray_moments_avx2(model, robust::Huber<double>{}, robust::Weighting::per_row, Sim3d(),
                                                 lanes, 0, 0);
  CHECK(z.rows == 0);
  CHECK(z.cost == 0.0);
  CHECK(z.finalize().H.isZero(0.0));
  // Source points that a pose moves onto the origin fail the range gate in every lane (a push after pad() replaces
  // the padding).
  for (int k = 0; k < 6; ++k) CHECK(lanes.push(model, Eigen::Vector3d(1, 2, 3), Eigen::Vector3d(0, 0, 1), 2.0));
  lanes.pad();
  const Sim3d T(lie::SO3d(), Eigen::Vector3d(-1, -2, -3), 1.0);
  const auto r = track::detail::ray_moments_avx2(model, robust::Huber<double>{}, robust::Weighting::per_row, T, lanes,
                                                 0, lanes.size);
  CHECK(r.rows == 0);
  CHECK(r.finalize().H.isZero(0.0));
  CHECK(r.finalize().g.isZero(0.0));
}

TEST_CASE("tracking with the lanes on and off: the same pose, iterations and status") {
  if (!cpu::has_avx2_fma()) return;
  check_property("track simd = portable", 40, [&](auto& rng, int i) {
    // A random scene: keyframe points, a frame related by a random Sim(3), dense matches with noise and outliers.
    const int W = 64, H = 48, N = W * H;
    std::uniform_real_distribution<double> u(-1.0, 1.0), u01(0.0, 1.0);
    const Sim3d T_true(lie::SO3d::exp(Eigen::Vector3d(u(rng), u(rng), u(rng)) * 0.1),
                       Eigen::Vector3d(u(rng), u(rng), u(rng)) * 0.1, std::exp(0.1 * u(rng)));
    std::vector<float> Xk(3 * N), Xf(3 * N), Ck(N, 2.f), Cf(N, 2.f), q(N);
    std::vector<std::int32_t> idx(N);
    std::vector<std::uint8_t> valid(N);
    for (int n = 0; n < N; ++n) {
      const double x = (n % W - W / 2) / double(W), y = (n / W - H / 2) / double(W), z = 1.5 + 0.5 * u01(rng);
      const Eigen::Vector3d Pk(x * z, y * z, z);
      const Eigen::Vector3d Pf = T_true.inverse().act(Pk) + Eigen::Vector3d(u(rng), u(rng), u(rng)) * 1e-3;
      for (int c = 0; c < 3; ++c) {
        Xk[3 * n + c] = float(Pk[c]);
        Xf[3 * n + c] = float(Pf[c]);
      }
      idx[n] = u01(rng) < 0.1 ? int(u01(rng) * (N - 1)) : n;  // the frame's pixel n holds keyframe pixel n's point
      valid[n] = u01(rng) < 0.95;
      q[n] = float(1.6 + 3.0 * u01(rng));
    }
    // The frame's points are stored at the matched frame pixel.
    std::vector<float> Xf_at(3 * N);
    for (int n = 0; n < N; ++n)
      for (int c = 0; c < 3; ++c) Xf_at[3 * idx[n] + c] = Xf[3 * n + c];
    track::TrackInput in;
    in.X_frame = PointmapView<const float>(Xf_at.data(), W, H);
    in.X_kf = PointmapView<const float>(Xk.data(), W, H);
    in.C_frame = ImageView<const float, 1>(Cf.data(), W, H);
    in.C_kf = ImageView<const float, 1>(Ck.data(), W, H);
    in.idx = idx.data();
    in.valid = valid.data();
    in.q = q.data();
    track::TrackParams prm;
    prm.weighting = i % 2 ? robust::Weighting::per_block : robust::Weighting::per_row;
    prm.anneal_robust_scale = i % 4 >= 2;
    track::TrackParams off = prm;
    off.simd = false;
    const residual::RayDistance<double> model;
    const auto a = track::track(exec::seq, prm, model, robust::Huber<double>{}, in, Sim3d());
    const auto b = track::track(exec::seq, off, model, robust::Huber<double>{}, in, Sim3d());
    exec::ThreadPool pool(3);
    const auto c = track::track(exec::Par(pool), prm, model, robust::Huber<double>{}, in, Sim3d());
    double e = (a.T_kf.params() - b.T_kf.params()).norm() + (a.T_kf.params() - c.T_kf.params()).norm();
    e += std::abs(a.cost - b.cost) / std::max(1e-300, b.cost);
    if (a.status != b.status || a.iterations != b.iterations || a.status != c.status || a.iterations != c.iterations ||
        a.status != Status::ok)
      e = 1.0;
    return Trial{e, 1e-9, std::string("status ") + to_string(a.status) + " / " + to_string(b.status) + ", iterations " +
                              std::to_string(a.iterations) + " / " + std::to_string(b.iterations)};
  });
}
#endif
