// Fusion of new keyframe predictions into the canonical pointmap: one test per mode, plus bad input.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "rayslam/track/fusion.hpp"

using namespace rayslam;
using track::CanonicalMap;
using track::FusionMode;

namespace {
struct Pred {
  std::vector<float> X, C;
  PointmapView<const float> xv() const { return {X.data(), int(C.size()), 1}; }
  ImageView<const float, 1> cv() const { return {C.data(), int(C.size()), 1}; }
};
Pred pred(std::vector<float> X, std::vector<float> C) { return {std::move(X), std::move(C)}; }

CanonicalMap fused(FusionMode mode, const std::vector<Pred>& ps) {
  CanonicalMap m;
  for (const auto& p : ps) track::fuse(exec::seq, mode, m, p.xv(), p.cv());
  return m;
}
}  // namespace

TEST_CASE("weighted_pointmap: confidence-weighted mean, C accumulates, C/N averages") {
  const auto m = fused(FusionMode::weighted_pointmap,
                       {pred({0, 0, 1, 1, 1, 1}, {1, 2}), pred({0, 0, 3, 3, 3, 3}, {3, 2})});
  CHECK(m.X[2] == doctest::Approx((1 * 1 + 3 * 3) / 4.0));
  CHECK(m.X[3] == doctest::Approx(2.0));
  CHECK(m.C[0] == 4.f);
  CHECK(m.count == 2);
  CHECK(m.updates == 2);
  CHECK(m.average_conf(1) == doctest::Approx(2.0));
}

TEST_CASE("weighted_spherical: averages (r, phi, theta), with phi on the circle") {
  // Two points on either side of the ±π cut of φ (x < 0, y ≈ ±0): a linear φ mean would point along +x.
  const float e = 0.01f;
  const auto m = fused(FusionMode::weighted_spherical, {pred({-1, e, 0.5f}, {1}), pred({-1, -e, 0.5f}, {1})});
  CHECK(m.X[0] < -0.9f);  // stays on the −x side
  CHECK(std::abs(m.X[1]) < 1e-4f);
  CHECK(m.X[2] == doctest::Approx(0.5f).epsilon(1e-3));
  // Equal points fuse to themselves.
  const auto same = fused(FusionMode::weighted_spherical, {pred({0.3f, -0.2f, 2}, {2}), pred({0.3f, -0.2f, 2}, {5})});
  CHECK(same.X[0] == doctest::Approx(0.3f).epsilon(1e-5));
  CHECK(same.X[1] == doctest::Approx(-0.2f).epsilon(1e-5));
  CHECK(same.X[2] == doctest::Approx(2.0f).epsilon(1e-5));
  CHECK(same.C[0] == 7.f);
}

TEST_CASE("recent: the newest prediction replaces the map") {
  const auto m = fused(FusionMode::recent, {pred({0, 0, 1}, {5}), pred({0, 0, 2}, {1})});
  CHECK(m.X[2] == 2.f);
  CHECK(m.C[0] == 1.f);
  CHECK(m.count == 1);
}

TEST_CASE("first: only the first prediction is kept") {
  const auto m = fused(FusionMode::first, {pred({0, 0, 1}, {1}), pred({0, 0, 2}, {9}), pred({0, 0, 3}, {9})});
  CHECK(m.X[2] == 1.f);
  CHECK(m.updates == 3);
}

TEST_CASE("best_score: the whole map is replaced when the median confidence improves") {
  const auto m = fused(FusionMode::best_score, {pred({0, 0, 1, 0, 0, 1, 0, 0, 1}, {2, 2, 2}),
                                                pred({0, 0, 5, 0, 0, 5, 0, 0, 5}, {1, 1, 9}),    // median 1: rejected
                                                pred({0, 0, 7, 0, 0, 7, 0, 0, 7}, {3, 3, 1})});  // median 3: taken
  CHECK(m.X[2] == 7.f);
  CHECK(m.X[8] == 7.f);
  CHECK(m.score == 3.f);
  CanonicalMap mean_map;
  track::fuse(exec::seq, FusionMode::best_score, mean_map, pred({0, 0, 1, 0, 0, 1}, {2, 2}).xv(),
              pred({0, 0, 1, 0, 0, 1}, {2, 2}).cv(), track::FusionScore::mean);
  const auto p2 = pred({0, 0, 4, 0, 0, 4}, {1, 5});  // mean 3 > 2
  track::fuse(exec::seq, FusionMode::best_score, mean_map, p2.xv(), p2.cv(), track::FusionScore::mean);
  CHECK(mean_map.X[2] == 4.f);
}

TEST_CASE("indep_conf: per pixel, the more confident prediction wins") {
  const auto m = fused(FusionMode::indep_conf, {pred({0, 0, 1, 0, 0, 1}, {2, 2}), pred({0, 0, 5, 0, 0, 5}, {1, 3})});
  CHECK(m.X[2] == 1.f);
  CHECK(m.X[5] == 5.f);
  CHECK(m.C[1] == 3.f);
}

TEST_CASE("fusion ignores NaN points and non-positive confidence, rejects size changes") {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (auto mode : {FusionMode::weighted_pointmap, FusionMode::weighted_spherical, FusionMode::recent,
                    FusionMode::indep_conf}) {
    const auto m = fused(mode, {pred({0, 0, 1, 0, 0, 1, 0, 0, 1}, {2, 2, 2}),
                                pred({nan, 0, 3, 0, 0, 3, 0, 0, 3}, {5, 0, -1})});
    CHECK(m.X[2] == doctest::Approx(1.f));  // NaN point: unchanged
    CHECK(m.X[5] == doctest::Approx(1.f));  // zero confidence: unchanged
    CHECK(m.X[8] == doctest::Approx(1.f));  // negative confidence: unchanged
    CHECK(std::isfinite(m.X[0]));
  }
  CanonicalMap m;
  const auto a = pred({0, 0, 1, 0, 0, 1}, {1, 1});
  track::fuse(exec::seq, FusionMode::weighted_pointmap, m, a.xv(), a.cv());
  const auto b = pred({0, 0, 1}, {1});
  CHECK_THROWS_AS(track::fuse(exec::seq, FusionMode::weighted_pointmap, m, b.xv(), b.cv()), Error);
  const PointmapView<const float> empty(nullptr, 0, 0);
  CHECK_THROWS_AS(track::fuse(exec::seq, FusionMode::weighted_pointmap, m, empty, b.cv()), Error);
}
