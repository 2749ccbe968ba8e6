#pragma once
/// \file sincos.hpp
/// sin and cos of one argument together, inline and branch-free, for the synthetic predictor's per-pixel fields (a
/// libm call each costs ≈ 20 ns and cannot be vectorised). Cody–Waite reduction by π/2 with a two-part constant
/// (fdlibm's pio2_1 has 33 significant bits, so k·pio2_1 is exact for |k| < 2^20), then the Taylor polynomials on
/// |r| ≤ π/4 through r^17 and r^16: the first omitted terms are ≤ 5e-20 and ≤ 2e-18, below half an ulp. Accurate to
/// a few ulp for |x| < 1e5 (the fields' phases stay below 1e4); outside that range use std::sin / std::cos.
#include <cmath>

namespace rayslam {
namespace synth {

/// sin and cos of x[0..n) into s and c; the loop bodies are branch-free, so the compiler vectorises them.
template <int n>
inline void sincos_fast(const double* x, double* s, double* c) {
  constexpr double two_over_pi = 0.63661977236758134308;
  constexpr double pio2_1 = 1.57079632673412561417e+00, pio2_1t = 6.07710050650619224932e-11;
  constexpr double round_shift = 0x1.8p52;  // adding and subtracting 1.5·2^52 rounds to the nearest integer
  double r[n], k[n];
  for (int i = 0; i < n; ++i) {
    k[i] = (x[i] * two_over_pi + round_shift) - round_shift;
    r[i] = (x[i] - k[i] * pio2_1) - k[i] * pio2_1t;
  }
  for (int i = 0; i < n; ++i) {
    // sin r = r (1 − r²/3! + r⁴/5! − …), cos r = 1 − r²/2! + r⁴/4! − …, Horner in r².
    const double r2 = r[i] * r[i];
    s[i] = r[i] * (1.0 + r2 * (-1.0 / 6 + r2 * (1.0 / 120 + r2 * (-1.0 / 5040 + r2 * (1.0 / 362880 +
           r2 * (-1.0 / 39916800 + r2 * (1.0 / 6227020800.0 + r2 * (-1.0 / 1307674368000.0 +
           r2 * (1.0 / 355687428096000.0)))))))));
    c[i] = 1.0 + r2 * (-0.5 + r2 * (1.0 / 24 + r2 * (-1.0 / 720 + r2 * (1.0 / 40320 +
           r2 * (-1.0 / 3628800 + r2 * (1.0 / 479001600.0 + r2 * (-1.0 / 87178291200.0 +
           r2 * (1.0 / 20922789888000.0))))))));
  }
  for (int i = 0; i < n; ++i) {
    // x = r + q·π/2: odd q swaps sin and cos, q ≡ 2, 3 (mod 4) negates sin, q ≡ 1, 2 negates cos.
    const long q = long(k[i]);
    const double sr = s[i], cr = c[i];
    const double a = (q & 1) ? cr : sr, b = (q & 1) ? sr : cr;
    s[i] = (q & 2) ? -a : a;
    c[i] = ((q + 1) & 2) ? -b : b;
  }
}

inline void sincos_fast(double x, double* s, double* c) { sincos_fast<1>(&x, s, c); }

}  // namespace synth
}  // namespace rayslam
