// The scalar functions under Sim(3)'s Exp and Log: the moments P_n(σ) = ∫₀¹ s^n e^{σs} ds against a long-double
// reference over σ ∈ [−40, 40] (the band −8 ≤ σ < −3 included, where an alternating series loses e^|σ|·ε), and the
// value-only coefficients of W against the full ones.
#include <doctest/doctest.h>

#include <cmath>
#include <random>

#include "rayslam/lie/details.hpp"
#include "support/property.hpp"

using namespace rayslam::lie;
using rayslam_test::check_property;
using rayslam_test::Trial;

namespace {

/// P_n(σ) in long double from a series of positive terms (σ ≥ 0: Σ σ^j/(j!(n+j+1)); σ < 0: e^σ·Σ n!(−σ)^j/(n+j+1)!).
long double moment_reference(int n, long double sigma) {
  long double sum = 0;
  if (sigma >= 0) {
    long double term = 1;
    for (int j = 0; j < 600; ++j) sum += term / (n + j + 1), term *= sigma / (j + 1);
    return sum;
  }
  long double u = 1.0L / (n + 1);
  for (int j = 0; j < 600; ++j) sum += u, u *= -sigma / (n + j + 2);
  return std::exp(sigma) * sum;
}

double sample_sigma(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  switch (std::uniform_int_distribution<int>(0, 3)(rng)) {
    case 0: return -8.0 + 5.0 * u(rng);                       // the band
    case 1: return (u(rng) - 0.5) * 1e-6;                     // σ → 0
    case 2: return (u(rng) < 0.5 ? -1 : 1) * (22 + 4 * u(rng));  // around the switch at |σ| = 24
    default: return -40.0 + 80.0 * u(rng);
  }
}

}  // namespace

TEST_CASE("moment integrals P_0 … P_18 to a few ε relative for σ in [−40, 40], double and float") {
  check_property("moments, double", 3000, [](auto& rng, int) {
    const double sigma = sample_sigma(rng);
    double P[19];
    details::moment_integrals<double, 19>(sigma, P);
    double worst = 0;
    for (int n = 0; n < 19; ++n) {
      const long double ref = moment_reference(n, sigma);
      worst = std::max(worst, double(std::abs(P[n] - ref) / ref));
    }
    return Trial{worst, 1e-14, "relative error of P_n (double)"};
  });
  check_property("moments, float", 3000, [](auto& rng, int) {
    const double sigma = sample_sigma(rng) * 0.25;  // |σ| ≤ 10: e^σ stays well inside float's range
    float P[19];
    details::moment_integrals<float, 19>(float(sigma), P);
    double worst = 0;
    for (int n = 0; n < 19; ++n) {
      const long double ref = moment_reference(n, float(sigma));
      worst = std::max(worst, double(std::abs(P[n] - ref) / ref));
    }
    return Trial{worst, 2e-6, "relative error of P_n (float)"};
  });
}

TEST_CASE("W's value-only coefficients give the full ones' W to a few ε") {
  check_property("w_coeffs<false>", 3000, [](auto& rng, int i) {
    const double sigma = sample_sigma(rng) * 0.3;
    std::uniform_real_distribution<double> u(0.0, 1.0);
    const double theta = i % 2 ? 0.5 * u(rng) : 0.5 + 2.6 * u(rng);  // both sides of the series switch
    const Eigen::Vector3d w = theta * Eigen::Vector3d(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5).normalized();
    const auto full = details::w_coeffs(sigma, theta * theta);
    const auto val = details::w_coeffs<false>(sigma, theta * theta);
    // W, not c alone: c's closed form (P_0 − C_0)/θ² cancels just above θ = 0.5 for σ ≪ 0, but c·θ² is then a
    // small part of W. Not bit for bit: the two compute different sets of moments, whose series stop at different
    // terms.
    const Eigen::Matrix3d Wf = details::poly3(full.a, full.b, full.c, w), Wv = details::poly3(val.a, val.b, val.c, w);
    return Trial{(Wv - Wf).norm() / Wf.norm(), 1e-15, "relative difference of W"};
  });
}
