// Iterative projective matching + descriptor refinement on synthetic pairs.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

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

namespace {

/// refine_pixel over image 1 as an interleaved view (strided: 16-byte aligned rows for float, the aligned path of
/// chunk_descriptor; unaligned odd rows for half, its byte-copy path) and as chunk planes built by chunk_descriptor: the same refined pixel for random targets and starts,
/// including starts at the border. Returns the number of disagreements.
template <class T>
int chunked_refinement_disagreements(std::mt19937_64& rng, int W, int H, int trials) {
  const int stride = W * 24 + 4;  // 4 elements of padding per row: odd rows of half are not 16-byte aligned
  std::vector<T> d11(std::size_t(stride) * H), target(24);
  std::normal_distribution<float> g(0.f, 1.f);
  for (auto& x : d11) x = T(g(rng));
  const ImageView<const T, 24> view(d11.data(), W, H, stride);
  std::vector<match::Chunk16> planes(std::size_t(W) * H * match::ChunkedDescriptors<T, 24>::kChunks);
  if (match::descriptors_aligned16(view))  // float: 16-byte rows, the 16-byte load path
    for (int n = 0; n < W * H; ++n) match::chunk_descriptor<T, 24, true>(view, n, planes.data());
  else
    for (int n = 0; n < W * H; ++n) match::chunk_descriptor<T, 24>(view, n, planes.data());
  match::ChunkedDescriptors<T, 24> chunked;
  chunked.data = planes.data();
  chunked.width = W;
  chunked.height = H;
  std::uniform_int_distribution<int> pu(-2, W + 1), pv(-2, H + 1);
  int bad = 0;
  for (int t = 0; t < trials; ++t) {
    // A target near some pixel's descriptor, so refinement moves.
    const int n = std::uniform_int_distribution<int>(0, W * H - 1)(rng);
    for (int c = 0; c < 24; ++c) target[std::size_t(c)] = T(float(view.at(n)[c]) + 0.3f * g(rng));
    const int u0 = std::min(std::max(pu(rng), 0), W - 1), v0 = std::min(std::max(pv(rng), 0), H - 1);
    int ua = u0, va = v0, ub = u0, vb = v0;
    match::MatchParams prm;
    prm.simd = false;  // the layouts compared through the same (portable) arithmetic
    match::refine_pixel<T, 24>(view, target.data(), ua, va, prm);
    match::refine_pixel<T, 24>(chunked, target.data(), ub, vb, prm);
    bad += (ua != ub || va != vb);
  }
  return bad;
}

}  // namespace

TEST_CASE("chunked descriptor planes refine exactly like the interleaved image (float and half)") {
  check_property("chunked refinement", 8, [&](auto& rng, int) {
    const int bad = chunked_refinement_disagreements<float>(rng, 37, 23, 200) +
                    chunked_refinement_disagreements<Eigen::half>(rng, 37, 23, 200);
    return Trial{double(bad), 0.0, "refined pixels that differ between the layouts"};
  });
}

TEST_CASE("the CUDA matcher's layouts (ray planes, chunked descriptors) give exactly the interleaved results") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::standard());
  std::mt19937_64 rng(12);
  const auto s = rayslam_test::make_pair(P, rng, 5.0, 0.08, 13);
  const auto X11 = s.pred.ii.points(), X21 = s.pred.ji.points();
  const auto D11 = s.pred.ii.desc(), D21 = s.pred.ji.desc();
  const int W = X11.width, H = X11.height, N = W * H;
  match::MatchParams prm;
  prm.simd = false;  // the layouts compared through the same (portable) arithmetic
  const auto ref = match::match(exec::seq, prm, X11, X21, D11, D21);
  std::vector<float> planes(std::size_t(N) * 9);
  const match::RayPlanes<float> rp(planes.data(), W, H);
  for (int n = 0; n < N; ++n) match::ray_image_rays(X11, n % W, n / W, rp);
  for (int n = 0; n < N; ++n) match::ray_image_gradients(rp, n % W, n / W);
  std::vector<match::Chunk16> chunks(std::size_t(N) * match::ChunkedDescriptors<float, 24>::kChunks);
  for (int n = 0; n < N; ++n) match::chunk_descriptor<float, 24>(D11, n, chunks.data());
  match::ChunkedDescriptors<float, 24> cd;
  cd.data = chunks.data();
  cd.width = W;
  cd.height = H;
  std::vector<std::int32_t> idx(static_cast<std::size_t>(N));
  std::vector<std::uint8_t> valid(static_cast<std::size_t>(N));
  std::vector<float> p(2 * std::size_t(N));
  for (int n = 0; n < N; ++n)
    match::match_pixel<float, float, 24>(n, match::RayPlanes<const float>(rp), X11, X21, cd, D21, nullptr, prm,
                                         idx.data(), valid.data(), p.data());
  CHECK(idx == ref.idx);
  CHECK(valid == ref.valid);
  CHECK(p == ref.p);
  CHECK(ref.valid_fraction() > 0.5);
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

TEST_CASE("matching: the range-relative occlusion test keeps a large scene's far matches, and they stay accurate") {
  // A hall 4× the test room, seen from 4× as far: the network's range error outgrows the absolute 0.1 tolerance.
  using synth::Scene;
  std::vector<Eigen::Vector3d> cams = {Eigen::Vector3d(-1.2, -1.2, -1.2), Eigen::Vector3d(1.2, 1.2, 1.2)};
  const synth::Predictor P(Scene::around(cams, 3, 6.0), synth::ImagingModel::pinhole(128, 96, 0.8 * 128),
                           synth::NoiseModel::standard(), 3);
  std::mt19937_64 rng(11);
  double frac_abs = 0, frac_rel = 0;
  int valid = 0, close = 0;
  for (int i = 0; i < 6; ++i) {
    const auto s = rayslam_test::make_pair(P, rng, 3.0, 0.3, 300 + i);
    match::MatchParams prm;
    const auto a = match::match(exec::seq, prm, s.pred.ii.points(), s.pred.ji.points(), s.pred.ii.desc(),
                                s.pred.ji.desc());
    prm.dist_thresh_rel = 0.05f;
    const auto r = match::match(exec::seq, prm, s.pred.ii.points(), s.pred.ji.points(), s.pred.ii.desc(),
                                s.pred.ji.desc());
    frac_abs += a.valid_fraction() / 6;
    frac_rel += r.valid_fraction() / 6;
    const int W = s.pred.ii.width;
    for (int n = 0; n < W * s.pred.ii.height; ++n) {
      Eigen::Vector2d pt;
      if (!r.valid[n] || !P.true_match(s.T_WCi, s.ri, s.rj, n, &pt)) continue;
      ++valid;
      close += (Eigen::Vector2d(r.idx[n] % W, r.idx[n] / W) - pt).cwiseAbs().maxCoeff() <= 2.0;
    }
  }
  INFO("valid fraction: absolute 0.1 " << frac_abs << ", relative 0.05 " << frac_rel << "; within 2 px "
                                       << double(close) / valid);
  CHECK(frac_rel > frac_abs + 0.2);
  CHECK(double(close) / valid > 0.99);
  // Bad values of the new parameter are refused.
  const auto s = rayslam_test::make_pair(P, rng, 3.0, 0.3, 400);
  for (float bad : {-0.1f, std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity()}) {
    match::MatchParams prm;
    prm.dist_thresh_rel = bad;
    CHECK_THROWS_AS(match::match(exec::seq, prm, s.pred.ii.points(), s.pred.ji.points(), s.pred.ii.desc(),
                                 s.pred.ji.desc()),
                    Error);
  }
}
