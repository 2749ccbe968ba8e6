// The synthetic predictor's numerics: the inline sincos against libm, the ziggurat's N(0, 1) (moments, tails,
// Kolmogorov–Smirnov), the per-pixel streams, and the prediction being the same under every policy and thread count
// with the noise each knob promises.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "rayslam/synth/network.hpp"
#include "rayslam/synth/predictor.hpp"
#include "rayslam/synth/random.hpp"
#include "rayslam/synth/sincos.hpp"
#include "support/synth_pairs.hpp"

using namespace rayslam;
using namespace rayslam::synth;

TEST_CASE("sincos_fast equals libm's sin and cos to a few ulp for |x| < 1e4, scalar and batched") {
  const std::uint64_t seed = 20261224;
  std::mt19937_64 rng(seed);
  double worst = 0, worst_x = 0;
  for (int t = 0; t < 200000; ++t) {
    // Magnitudes from 1e-8 to 1e4, both signs, and the quadrant boundaries k·π/4 exactly.
    double x = std::pow(10.0, std::uniform_real_distribution<double>(-8, 4)(rng));
    if (t % 2) x = -x;
    if (t % 97 == 0) x = (t / 97 % 2000 - 1000) * (M_PI / 4);
    double s, c;
    sincos_fast(x, &s, &c);
    const double e = std::max(std::abs(s - std::sin(x)), std::abs(c - std::cos(x)));
    if (e > worst) worst = e, worst_x = x;
  }
  INFO("seed " << seed << ", worst at x = " << worst_x);
  CHECK(worst < 1e-15);
  // The batched form is the scalar one lane by lane.
  double x[12], s[12], c[12];
  for (int k = 0; k < 12; ++k) x[k] = 37.0 * (k - 6) + 0.1 * k;
  sincos_fast<12>(x, s, c);
  for (int k = 0; k < 12; ++k) {
    double s1, c1;
    sincos_fast(x[k], &s1, &c1);
    CHECK(s[k] == s1);
    CHECK(c[k] == c1);
  }
}

namespace {
double normal_cdf(double x) { return 0.5 * std::erfc(-x / std::sqrt(2.0)); }

/// Checks n deviates against N(0, 1): mean, variance, kurtosis, the tail masses at 1, 2, 3 and beyond the
/// ziggurat's base r, and the Kolmogorov–Smirnov distance (below its 0.1 % critical value).
void check_standard_normal(std::vector<double> x, const char* what) {
  const double n = double(x.size());
  double m1 = 0, m2 = 0, m4 = 0;
  for (double v : x) m1 += v, m2 += v * v, m4 += v * v * v * v;
  m1 /= n, m2 /= n, m4 /= n;
  INFO(what << ": mean " << m1 << ", variance " << m2 << ", fourth moment " << m4);
  CHECK(std::abs(m1) < 5 / std::sqrt(n));
  CHECK(std::abs(m2 - 1) < 5 * std::sqrt(2 / n));
  CHECK(std::abs(m4 - 3) < 5 * std::sqrt(96 / n));
  for (double a : {1.0, 2.0, 3.0, NormalZiggurat::r}) {
    const double p = 2 * (1 - normal_cdf(a));
    const double f = double(std::count_if(x.begin(), x.end(), [&](double v) { return std::abs(v) > a; })) / n;
    INFO("P(|x| > " << a << ") = " << f << ", expected " << p);
    CHECK(std::abs(f - p) < 5 * std::sqrt(p * (1 - p) / n));
  }
  std::sort(x.begin(), x.end());
  double d = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    const double F = normal_cdf(x[i]);
    d = std::max({d, std::abs(F - double(i) / n), std::abs(F - double(i + 1) / n)});
  }
  INFO("Kolmogorov-Smirnov distance " << d);
  CHECK(d < 1.95 / std::sqrt(n));
}
}  // namespace

TEST_CASE("the ziggurat draws N(0, 1): one at a time and in pairs from a draw's halves") {
  std::vector<double> single, paired;
  for (std::uint64_t k = 0; k < 20000; ++k) {
    PixelRng a(0x1234, k), b(0x5678, k);
    for (int c = 0; c < 12; ++c) single.push_back(a.normal());
    double e[13];
    b.normals(e, 13);  // an odd count: the last draw's second half goes unused
    paired.insert(paired.end(), e, e + 13);
  }
  check_standard_normal(single, "normal()");
  check_standard_normal(paired, "normals()");
  // Neighbouring pixels' streams are uncorrelated, and a stream depends on both its key and its index.
  double sxy = 0;
  for (std::uint64_t k = 0; k < 100000; ++k) sxy += PixelRng(9, k).normal() * PixelRng(9, k + 1).normal();
  CHECK(std::abs(sxy / 1e5) < 5 / std::sqrt(1e5));
  CHECK(PixelRng(1, 2).next() == PixelRng(1, 2).next());
  CHECK(PixelRng(1, 2).next() != PixelRng(2, 1).next());
  CHECK(PixelRng(1, 2).next() != PixelRng(1, 3).next());
}

TEST_CASE("predictions are the same under seq and par for every pool size, and through a pooled Network") {
  const auto P = rayslam_test::make_predictor(NoiseModel::heavy(), 96, 72);
  std::mt19937_64 rng(4);
  const auto s = rayslam_test::make_pair(P, rng, 3.0, 0.05, 11);
  for (int threads : {1, 2, 3}) {
    exec::ThreadPool pool(threads);
    const exec::Par par(pool);
    const Render ri = P.render(par, s.T_WCi), rj = P.render(par, s.T_WCj);
    CHECK(ri.world == s.ri.world);
    CHECK(rj.range == s.rj.range);
    const PairPrediction a = P.predict_pair(par, s.T_WCi, ri, s.T_WCj, rj, 11);
    for (const auto* pr : {&a.ii, &a.ji}) {
      const ImagePrediction& ref = pr == &a.ii ? s.pred.ii : s.pred.ji;
      CHECK(pr->X.size() == ref.X.size());
      CHECK(std::equal(pr->X.begin(), pr->X.end(), ref.X.begin(),
                       [](float x, float y) { return x == y || (std::isnan(x) && std::isnan(y)); }));
      CHECK(pr->C == ref.C);
      CHECK(pr->D == ref.D);
      CHECK(pr->Q == ref.Q);
    }
    CHECK(a.scale == s.pred.scale);
    const ImagePrediction m = P.predict_mono(par, ri, 5), m_seq = P.predict_mono(s.T_WCi, 5);
    CHECK(m.D == m_seq.D);
    CHECK(m.C == m_seq.C);
  }
  exec::ThreadPool pool(2);
  Network plain(P, {s.T_WCi, s.T_WCj}), pooled(P, {s.T_WCi, s.T_WCj}, 1.0, &pool);
  const PairPrediction a = plain.pair(1, 0), b = pooled.pair(1, 0);
  CHECK(a.ji.D == b.ji.D);
  CHECK(a.ii.C == b.ii.C);
  CHECK(plain.mono(1).Q == pooled.mono(1).Q);
}

TEST_CASE("each noise knob gives the noise its model states") {
  const auto clean = rayslam_test::make_predictor(NoiseModel::none(), 128, 96);
  const lie::SE3d T;
  const Render r = clean.render(T);
  const ImagePrediction p0 = clean.predict_mono(T, 3);
  double mean = 0;
  int hits = 0;
  for (std::size_t k = 0; k < r.range.size(); ++k)
    if (r.hit[k]) mean += r.range[k], ++hits;
  mean /= hits;
  // iid range noise: the relative range error over σ·(0.5 + range / R̄) is N(0, 1).
  {
    auto nm = NoiseModel::none();
    nm.depth_sigma_iid = 0.01;
    const Predictor P(clean.scene(), clean.camera(), nm);
    const ImagePrediction p = P.predict_mono(T, 3);
    std::vector<double> z;
    for (std::size_t k = 0; k < r.range.size(); ++k) {
      if (!r.hit[k]) continue;
      const double rho = Eigen::Vector3f(p.X[3 * k], p.X[3 * k + 1], p.X[3 * k + 2]).cast<double>().norm();
      z.push_back((rho / r.range[k] - 1) / (0.01 * (0.5 + r.range[k] / mean)));
    }
    double m1 = 0, m2 = 0;
    for (double v : z) m1 += v, m2 += v * v;
    m1 /= double(z.size()), m2 /= double(z.size());
    INFO("normalised range error: mean " << m1 << ", variance " << m2 << " over " << z.size() << " pixels");
    CHECK(std::abs(m1) < 0.05);
    CHECK(std::abs(m2 - 1) < 0.05);
  }
  // Descriptor noise σ: each component gets N(0, σ²/24) before renormalising, so the noisy descriptor's dot with
  // the clean one averages about 1/√(1 + σ²).
  {
    auto nm = NoiseModel::none();
    nm.descriptor_noise = 0.3;
    const Predictor P(clean.scene(), clean.camera(), nm);
    const ImagePrediction p = P.predict_mono(T, 3);
    double dot = 0;
    for (std::size_t k = 0; k < r.range.size(); ++k) {
      if (!r.hit[k]) continue;
      for (int c = 0; c < 24; ++c) dot += double(p.D[24 * k + c]) * p0.D[24 * k + c];
    }
    dot /= hits;
    CHECK(dot == doctest::Approx(1 / std::sqrt(1 + 0.09)).epsilon(0.01));
  }
}
