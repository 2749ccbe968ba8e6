// Iterative projective matching + descriptor refinement on synthetic pairs.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <random>

#include "rayslam/match/match.hpp"
#include "support/property.hpp"
#include "support/synth_pairs.hpp"

using namespace rayslam;
using rayslam_test::check_property;
using rayslam_test::Trial;

namespace {

struct Accuracy {
  int covisible = 0, lm_within = 0, final_within = 0, valid = 0, valid_and_right = 0;
};

Accuracy accuracy(const synth::Predictor& P, const rayslam_test::SynthPair& s, const match::MatchResult& m) {
  Accuracy a;
  const int W = s.pred.ii.width;
  for (int n = 0; n < W * s.pred.ii.height; ++n) {
    Eigen::Vector2d pt;
    if (!P.true_match(s.T_WCi, s.ri, s.rj, n, &pt)) continue;
    // Co-visible away from the clamped border ring.
    if (pt.x() < 1 || pt.y() < 1 || pt.x() > W - 2 || pt.y() > s.pred.ii.height - 2) continue;
    ++a.covisible;
    const Eigen::Vector2d lm(m.p[2 * n], m.p[2 * n + 1]);
    if ((lm - pt).cwiseAbs().maxCoeff() <= 0.5) ++a.lm_within;
    const Eigen::Vector2d fin(m.idx[n] % W, m.idx[n] / W);
    const bool right = (fin - pt).cwiseAbs().maxCoeff() <= 0.5 + 1e-9;
    a.final_within += right;
    a.valid += m.valid[n];
    a.valid_and_right += m.valid[n] && right;
  }
  return a;
}

}  // namespace

TEST_CASE("matching recovers the true correspondences (noise none)") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::none());
  check_property("match noise-free", 20, [&](auto& rng, int i) {
    const auto s = rayslam_test::make_pair(P, rng, 5.0, 0.08, 100 + i);
    const auto m = match::match(exec::seq, match::MatchParams{}, s.pred.ii.points(), s.pred.ji.points(),
                                s.pred.ii.desc(), s.pred.ji.desc());
    const Accuracy a = accuracy(P, s, m);
    if (rayslam_test::verbose()) MESSAGE("co-visible " << a.covisible << ", LM within 0.5 px " << double(a.lm_within) / a.covisible
                          << ", final within 0.5 px " << double(a.final_within) / a.covisible);
    return Trial{1.0 - double(a.final_within) / a.covisible, 0.01, "final matches within 0.5 px"};
  });
}

TEST_CASE("matching with default noise: measured accuracy bound") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::standard());
  check_property("match default noise", 8, [&](auto& rng, int i) {
    const auto s = rayslam_test::make_pair(P, rng, 5.0, 0.08, 200 + i);
    const auto m = match::match(exec::seq, match::MatchParams{}, s.pred.ii.points(), s.pred.ji.points(),
                                s.pred.ii.desc(), s.pred.ji.desc());
    // Within 2 px of the truth, over the matches flagged valid.
    int valid = 0, close = 0;
    const int W = s.pred.ii.width;
    for (int n = 0; n < W * s.pred.ii.height; ++n) {
      Eigen::Vector2d pt;
      if (!m.valid[n] || !P.true_match(s.T_WCi, s.ri, s.rj, n, &pt)) continue;
      ++valid;
      close += (Eigen::Vector2d(m.idx[n] % W, m.idx[n] / W) - pt).cwiseAbs().maxCoeff() <= 2.0;
    }
    if (rayslam_test::verbose()) MESSAGE("default noise: valid " << valid << ", within 2 px " << double(close) / valid);
    return Trial{1.0 - double(close) / valid, 0.005, "valid matches within 2 px (measured: >= 99.98 %)"};
  });
}

TEST_CASE("descriptor refinement fixes offset initialisations") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::none());
  check_property("refinement from offset init", 6, [&](auto& rng, int i) {
    const auto s = rayslam_test::make_pair(P, rng, 3.0, 0.05, 300 + i);
    const int W = s.pred.ii.width, H = s.pred.ii.height, N = W * H;
    // Initialise every pixel 6–12 px away from the truth and allow no LM iterations: only refinement can fix it.
    std::uniform_int_distribution<int> off(6, 12), sign(0, 1);
    std::vector<std::int32_t> init(N);
    std::vector<int> truth(N, -1);
    for (int n = 0; n < N; ++n) {
      Eigen::Vector2d pt;
      int u = n % W, v = n / W;
      if (P.true_match(s.T_WCi, s.ri, s.rj, n, &pt)) {
        truth[n] = int(std::lround(pt.x())) + W * int(std::lround(pt.y()));
        u = int(std::lround(pt.x())) + (sign(rng) ? 1 : -1) * off(rng);
        v = int(std::lround(pt.y())) + (sign(rng) ? 1 : -1) * off(rng);
      }
      init[n] = std::min(std::max(u, 0), W - 1) + W * std::min(std::max(v, 0), H - 1);
    }
    match::MatchParams prm;
    prm.max_iter = 0;
    const auto m = match::match(exec::seq, prm, s.pred.ii.points(), s.pred.ji.points(), s.pred.ii.desc(),
                                s.pred.ji.desc(), &init);
    int total = 0, fixed = 0;
    for (int n = 0; n < N; ++n) {
      const int t = truth[n];
      if (t < 0) continue;
      const int tu = t % W, tv = t / W;
      if (tu < 20 || tv < 20 || tu >= W - 20 || tv >= H - 20) continue;  // full search window inside the image
      ++total;
      fixed += std::abs(m.idx[n] % W - tu) <= 1 && std::abs(m.idx[n] / W - tv) <= 1;
    }
    if (rayslam_test::verbose()) MESSAGE("refinement: " << double(fixed) / total << " of " << total << " offset matches back within 1 px");
    return Trial{1.0 - double(fixed) / total, 0.05, "offset matches fixed"};
  });
}

TEST_CASE("seq and par matching outputs are identical") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::standard());
  std::mt19937_64 rng(4);
  const auto s = rayslam_test::make_pair(P, rng, 5.0, 0.08, 7);
  exec::ThreadPool pool(3);
  const auto a = match::match(exec::seq, match::MatchParams{}, s.pred.ii.points(), s.pred.ji.points(),
                              s.pred.ii.desc(), s.pred.ji.desc());
  const auto b = match::match(exec::Par(pool), match::MatchParams{}, s.pred.ii.points(), s.pred.ji.points(),
                              s.pred.ii.desc(), s.pred.ji.desc());
  CHECK(a.idx == b.idx);
  CHECK(a.valid == b.valid);
  CHECK(a.p == b.p);
}

TEST_CASE("half-precision descriptors match like float ones") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::standard());
  std::mt19937_64 rng(8);
  const auto s = rayslam_test::make_pair(P, rng, 5.0, 0.08, 9);
  std::vector<Eigen::half> h11(s.pred.ii.D.begin(), s.pred.ii.D.end()), h21(s.pred.ji.D.begin(), s.pred.ji.D.end());
  const int W = s.pred.ii.width, H = s.pred.ii.height;
  const ImageView<const Eigen::half, 24> d11(h11.data(), W, H), d21(h21.data(), W, H);
  const auto a = match::match(exec::seq, match::MatchParams{}, s.pred.ii.points(), s.pred.ji.points(),
                              s.pred.ii.desc(), s.pred.ji.desc());
  const auto b = match::match(exec::seq, match::MatchParams{}, s.pred.ii.points(), s.pred.ji.points(), d11, d21);
  int same = 0;
  for (size_t n = 0; n < a.idx.size(); ++n) same += a.idx[n] == b.idx[n];
  CHECK(double(same) / a.idx.size() > 0.99);
}

TEST_CASE("matching bad input: NaN points, mismatched sizes, empty images, strided views") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::none(), 64, 48);
  std::mt19937_64 rng(2);
  auto s = rayslam_test::make_pair(P, rng, 3.0, 0.05, 11);
  const int W = s.pred.ii.width, H = s.pred.ii.height;
  SUBCASE("NaN points are never valid matches and never crash") {
    for (size_t k = 0; k < s.pred.ii.X.size(); k += 7) s.pred.ii.X[k] = std::numeric_limits<float>::quiet_NaN();
    for (size_t k = 0; k < s.pred.ji.X.size(); k += 11) s.pred.ji.X[k] = std::numeric_limits<float>::infinity();
    const auto m = match::match(exec::seq, match::MatchParams{}, s.pred.ii.points(), s.pred.ji.points(),
                                s.pred.ii.desc(), s.pred.ji.desc());
    for (int n = 0; n < W * H; ++n) {
      CHECK(m.idx[n] >= 0);
      CHECK(m.idx[n] < W * H);
      if (!point_at(s.pred.ji.points(), n).allFinite()) CHECK(m.valid[n] == 0);
    }
  }
  SUBCASE("all points NaN: zero valid matches") {
    std::fill(s.pred.ji.X.begin(), s.pred.ji.X.end(), std::numeric_limits<float>::quiet_NaN());
    const auto m = match::match(exec::seq, match::MatchParams{}, s.pred.ii.points(), s.pred.ji.points(),
                                s.pred.ii.desc(), s.pred.ji.desc());
    CHECK(m.num_valid == 0);
  }
  SUBCASE("mismatched or empty views throw rayslam::Error; inputs untouched") {
    const auto X = s.pred.ii.X;
    const PointmapView<const float> small(s.pred.ji.X.data(), W - 1, H);
    CHECK_THROWS_AS(match::match(exec::seq, match::MatchParams{}, s.pred.ii.points(), small, s.pred.ii.desc(),
                                 s.pred.ji.desc()),
                    Error);
    const PointmapView<const float> empty(s.pred.ji.X.data(), 0, 0);
    CHECK_THROWS_AS(match::match(exec::seq, match::MatchParams{}, empty, empty, s.pred.ii.desc(), s.pred.ji.desc()),
                    Error);
    const PointmapView<const float> bad_stride(s.pred.ji.X.data(), W, H, W);  // shorter than a row
    CHECK_THROWS_AS(match::match(exec::seq, match::MatchParams{}, s.pred.ii.points(), bad_stride, s.pred.ii.desc(),
                                 s.pred.ji.desc()),
                    Error);
    std::vector<std::int32_t> wrong_init(5);
    CHECK_THROWS_AS(match::match(exec::seq, match::MatchParams{}, s.pred.ii.points(), s.pred.ji.points(),
                                 s.pred.ii.desc(), s.pred.ji.desc(), &wrong_init),
                    Error);
    CHECK(X == s.pred.ii.X);
  }
  SUBCASE("a strided view (padded rows) matches like the packed one") {
    const int pad = 5;
    std::vector<float> padded(std::size_t(H) * (W * 3 + pad), -1.f);
    for (int v = 0; v < H; ++v)
      std::copy(s.pred.ji.X.begin() + std::ptrdiff_t(v) * W * 3, s.pred.ji.X.begin() + std::ptrdiff_t(v + 1) * W * 3,
                padded.begin() + std::ptrdiff_t(v) * (W * 3 + pad));
    const PointmapView<const float> strided(padded.data(), W, H, W * 3 + pad);
    const auto a = match::match(exec::seq, match::MatchParams{}, s.pred.ii.points(), s.pred.ji.points(),
                                s.pred.ii.desc(), s.pred.ji.desc());
    const auto b = match::match(exec::seq, match::MatchParams{}, s.pred.ii.points(), strided, s.pred.ii.desc(),
                                s.pred.ji.desc());
    CHECK(a.idx == b.idx);
  }
  SUBCASE("a 1x1 and a 3x2 image work") {
    const float one[3] = {0.f, 0.f, 1.f};
    const PointmapView<const float> v1(one, 1, 1);
    const ImageView<const float, 24> nod;
    const auto m = match::match(exec::seq, match::MatchParams{}, v1, v1, nod, nod);
    CHECK(m.idx[0] == 0);
    CHECK(m.valid[0] == 1);
    std::vector<float> six(18, 1.f);
    const PointmapView<const float> v6(six.data(), 3, 2);
    CHECK_NOTHROW(match::match(exec::seq, match::MatchParams{}, v6, v6, nod, nod));
  }
}
