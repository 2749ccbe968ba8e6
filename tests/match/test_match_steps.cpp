// The matching steps one at a time (match/steps.hpp) against match(), MatchParams::reference(), and the reference's
// refinement arithmetic.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "rayslam/match/match.hpp"
#include "rayslam/match/steps.hpp"
#include "support/property.hpp"
#include "support/synth_pairs.hpp"

using namespace rayslam;
using rayslam_test::check_property;
using rayslam_test::Trial;

namespace {

struct Steps {
  std::vector<float> p;
  std::vector<std::uint8_t> converged;
  std::vector<std::int64_t> refined;  ///< (u, v) per pixel
};

/// The steps as the reference's Python runs them: ray image, LM from the identity, integer conversion, refinement.
Steps run_steps(const rayslam_test::SynthPair& s, const match::MatchParams& prm, bool truncate) {
  exec::ThreadPool pool(2);
  const auto& X11 = s.pred.ii;
  const int W = X11.width, H = X11.height, N = W * H;
  std::vector<float> rays(std::size_t(N) * 9), q(std::size_t(N) * 3), p0(2 * std::size_t(N));
  match::ray_image_into(exec::seq, X11.points(), ImageView<float, 9>(rays.data(), W, H));
  for (int n = 0; n < N; ++n) {
    const Eigen::Vector3f r = match::unit_ray(s.pred.ji.points(), n % W, n / W);
    for (int c = 0; c < 3; ++c) q[3 * n + c] = r[c];
    p0[2 * n] = float(n % W);
    p0[2 * n + 1] = float(n / W);
  }
  Steps st;
  st.p.resize(2 * std::size_t(N));
  st.converged.resize(std::size_t(N));
  match::project_rays_into(exec::Par(pool), prm, ImageView<const float, 9>(rays.data(), W, H), q.data(), p0.data(), N,
                           st.p.data(), st.converged.data());
  std::vector<std::int64_t> pi(2 * std::size_t(N));
  for (std::size_t k = 0; k < pi.size(); ++k) pi[k] = truncate ? std::int64_t(st.p[k]) : std::int64_t(st.p[k] + 0.5f);
  st.refined.resize(pi.size());
  match::refine_matches_into(exec::Par(pool), prm, X11.desc(), s.pred.ji.D.data(), pi.data(), N, st.refined.data());
  return st;
}

}  // namespace

TEST_CASE("match steps: the LM from float starts and refinement from integer matches give match()'s numbers") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::standard());
  check_property("match steps equal match", 4, [&](auto& rng, int i) {
    const auto s = rayslam_test::make_pair(P, rng, 5.0, 0.08, 700 + i);
    match::MatchParams prm;
    prm.keep_projective_within = 0;  // match() then keeps the refined pixel, as the steps do
    const auto m = match::match(exec::seq, prm, s.pred.ii.points(), s.pred.ji.points(), s.pred.ii.desc(),
                                s.pred.ji.desc());
    match::MatchParams lm_only = prm;
    lm_only.dilation_max = 0;
    const auto m0 = match::match(exec::seq, lm_only, s.pred.ii.points(), s.pred.ji.points(), s.pred.ii.desc(),
                                 s.pred.ji.desc());
    const Steps st = run_steps(s, prm, false);
    const int W = s.pred.ii.width;
    int bad = 0;
    for (std::size_t n = 0; n < m.idx.size(); ++n) {
      bad += st.p[2 * n] != m0.p[2 * n] || st.p[2 * n + 1] != m0.p[2 * n + 1];  // the same LM, bit for bit
      bad += st.refined[2 * n] + W * st.refined[2 * n + 1] != m.idx[n];
      bad += m.valid[n] && !st.converged[n];  // valid implies converged
    }
    return Trial{double(bad), 0.0, "pixels where the steps differ from match()"};
  });
}

TEST_CASE("MatchParams::reference(): truncation, the occlusion test before refinement, the reference arithmetic") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::standard());
  std::mt19937_64 rng(31);
  const auto s = rayslam_test::make_pair(P, rng, 5.0, 0.08, 41);
  const auto prm = match::MatchParams::reference();
  const auto m = match::match(exec::seq, prm, s.pred.ii.points(), s.pred.ji.points(), s.pred.ii.desc(),
                              s.pred.ji.desc());
  const Steps st = run_steps(s, prm, true);
  const int W = s.pred.ii.width;
  int idx_bad = 0, valid_bad = 0, moved_after_test = 0;
  for (std::size_t n = 0; n < m.idx.size(); ++n) {
    idx_bad += st.refined[2 * n] + W * st.refined[2 * n + 1] != m.idx[n];
    // The reference's valid: converged and the occlusion test at the truncated LM pixel.
    const int m_lm = int(st.p[2 * n]) + W * int(st.p[2 * n + 1]);
    const bool pass = match::match_passes_occlusion_test(s.pred.ii.points(), s.pred.ji.points(), int(n), m_lm, prm);
    valid_bad += m.valid[n] != ((st.converged[n] && pass) ? 1 : 0);
    moved_after_test += m.valid[n] && m_lm != m.idx[n];
  }
  CHECK(idx_bad == 0);
  CHECK(valid_bad == 0);
  CHECK(moved_after_test > 0);  // refinement moved valid matches that were never re-tested: the reference's order
  // The default rounds to the nearest pixel: its LM matches agree with the truncated ones only where the
  // fractional part is below one half.
  match::MatchParams nearest = prm;
  nearest.rounding = match::MatchParams::Rounding::nearest;
  nearest.dilation_max = 0;
  match::MatchParams truncated = prm;
  truncated.dilation_max = 0;
  const auto a = match::match(exec::seq, nearest, s.pred.ii.points(), s.pred.ji.points(), s.pred.ii.desc(),
                              s.pred.ji.desc());
  const auto b = match::match(exec::seq, truncated, s.pred.ii.points(), s.pred.ji.points(), s.pred.ii.desc(),
                              s.pred.ji.desc());
  int differ = 0, explained = 0;
  for (std::size_t n = 0; n < a.idx.size(); ++n) {
    if (a.idx[n] == b.idx[n]) continue;
    ++differ;
    const float fu = a.p[2 * n] - std::floor(a.p[2 * n]), fv = a.p[2 * n + 1] - std::floor(a.p[2 * n + 1]);
    explained += fu >= 0.5f - 1e-6f || fv >= 0.5f - 1e-6f;
  }
  CHECK(differ > 0);
  CHECK(explained == differ);
}

TEST_CASE("reference arithmetic: fp16 sums rounded per term, the best score starting at the smallest normal") {
  // Property: the per-term fp16 sum stays within the bound of F roundings of the float sum, over 2000 draws.
  check_property("fp16 sequential dot error bound", 2000, [&](auto& rng, int) {
    std::normal_distribution<float> nd(0.f, 0.3f);
    Eigen::half a[24], b[24];
    double exact = 0, mag = 0;
    for (int c = 0; c < 24; ++c) {
      a[c] = Eigen::half(nd(rng));
      b[c] = Eigen::half(nd(rng));
      exact += double(float(a[c])) * double(float(b[c]));
      mag += std::abs(double(float(a[c])) * double(float(b[c])));
    }
    const double got = match::detail::sequential_dot<Eigen::half, 24>(a, b);
    // Each of the 48 roundings (products and partial sums) errs by at most 2⁻¹¹ of a partial magnitude ≤ Σ|ab|.
    return Trial{std::abs(got - exact), 48 * std::ldexp(1.0, -11) * mag + 1e-7, "fp16 sum error"};
  });
  // A candidate whose score is positive but below 2⁻¹⁴ moves the match by default, never in reference arithmetic.
  const int W = 9, H = 9;
  std::vector<Eigen::half> D11(std::size_t(W * H) * 24, Eigen::half(0.f));
  const float tiny = std::ldexp(1.f, -16);  // 2⁻¹⁶ = 1·2⁻¹⁶: one product, exactly representable in half
  D11[std::size_t(4 + W * 5) * 24] = Eigen::half(tiny);
  std::vector<Eigen::half> target(24, Eigen::half(0.f));
  target[0] = Eigen::half(1.f);
  match::MatchParams prm;
  prm.radius = 1;
  prm.dilation_max = 1;
  std::int64_t start[2] = {4, 4}, out[2];
  match::refine_matches_into(exec::seq, prm, ImageView<const Eigen::half, 24>(D11.data(), W, H), target.data(), start,
                             1, out);
  CHECK(out[0] == 4);
  CHECK(out[1] == 5);
  prm.reference_arithmetic = true;
  match::refine_matches_into(exec::seq, prm, ImageView<const Eigen::half, 24>(D11.data(), W, H), target.data(), start,
                             1, out);
  CHECK(out[0] == 4);
  CHECK(out[1] == 4);
}

TEST_CASE("match steps: bad input and far-off starts") {
  const int W = 8, H = 6;
  std::vector<float> D(std::size_t(W * H) * 24, 1.f), rays(std::size_t(W * H) * 9, 0.f);
  const match::MatchParams prm;
  // A start far outside the image (and beyond int32) comes back unchanged; no undefined arithmetic.
  std::int64_t far[4] = {std::int64_t(1) << 40, -(std::int64_t(1) << 40), 3, 2}, out[4];
  match::refine_matches_into(exec::seq, prm, ImageView<const float, 24>(D.data(), W, H), D.data(), far, 2, out);
  CHECK(out[0] == far[0]);
  CHECK(out[1] == far[1]);
  CHECK(out[2] >= 0);
  CHECK(out[2] < W);
  // Non-finite starts are clamped onto the image; a NaN ray never converges.
  float q[3] = {NAN, 0.f, 1.f}, p0[2] = {NAN, INFINITY}, p[2];
  std::uint8_t conv = 7;
  match::project_rays_into(exec::seq, prm, ImageView<const float, 9>(rays.data(), W, H), q, p0, 1, p, &conv);
  CHECK(conv == 0);
  CHECK(std::isfinite(p[0]));
  CHECK(std::isfinite(p[1]));
  match::MatchParams bad = prm;
  bad.lambda_init = -1.f;
  CHECK_THROWS_AS(match::project_rays_into(exec::seq, bad, ImageView<const float, 9>(rays.data(), W, H), q, p0, 1, p,
                                           &conv),
                  Error);
  bad = prm;
  bad.radius = -1;
  CHECK_THROWS_AS(match::refine_matches_into(exec::seq, bad, ImageView<const float, 24>(D.data(), W, H), D.data(), far,
                                             2, out),
                  Error);
  CHECK_THROWS_AS(match::refine_matches_into(exec::seq, prm, ImageView<const float, 24>(D.data(), W, H), D.data(),
                                             static_cast<const std::int64_t*>(nullptr), 2, out),
                  Error);
}
