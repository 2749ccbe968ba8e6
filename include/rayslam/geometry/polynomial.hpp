#pragma once
/// \file polynomial.hpp
/// Real roots of low-degree polynomials for the minimal solvers, device-callable in float and double.
///  * solve_quadratic: a·x² + b·x + c = 0 in the cancellation-free form (x₁ = q/a, x₂ = c/q, q = −(b + sign(b)·√Δ)/2);
///  * solve_cubic: x³ + a·x² + b·x + c = 0 by the trigonometric form (three real roots) or Cardano's (one), each root
///    then polished by Newton's method on the cubic itself, which restores the digits the closed forms lose near
///    multiple roots.
/// Both return the number of real roots and write them ascending.
#include "rayslam/core/hd.hpp"
#include "rayslam/core/scalar.hpp"

namespace rayslam {
namespace geometry {

template <class S>
RAYSLAM_HD inline int solve_quadratic(S a, S b, S c, S* x) {
  if (a == S(0)) {
    if (b == S(0)) return 0;
    x[0] = -c / b;
    return 1;
  }
  const S disc = b * b - S(4) * a * c;
  if (disc < S(0)) return 0;
  const S sq = sm::sqrt(disc);
  const S q = S(-0.5) * (b + (b >= S(0) ? sq : -sq));
  if (q == S(0)) {  // b = 0 and c = 0: a double root at zero
    x[0] = x[1] = S(0);
    return 2;
  }
  S r0 = q / a, r1 = c / q;
  if (r0 > r1) {
    const S t = r0;
    r0 = r1, r1 = t;
  }
  x[0] = r0, x[1] = r1;
  return 2;
}

template <class S>
RAYSLAM_HD inline int solve_cubic(S a, S b, S c, S* x) {
  // Depressed cubic y³ + p·y + q = 0 with x = y − a/3.
  const S a3 = a / S(3);
  const S p = b - a * a3;
  const S q = S(2) * a3 * a3 * a3 - a3 * b + c;
  const S h = S(0.25) * q * q + p * p * p / S(27);  // discriminant; > 0: one real root
  int n = 0;
  if (h > S(0)) {
    const S sq = sm::sqrt(h);
    const S u = sm::cbrt(S(-0.5) * q + (q > S(0) ? -sq : sq));  // the larger-magnitude cube root: no cancellation
    x[0] = (u != S(0) ? u - p / (S(3) * u) : S(0)) - a3;
    n = 1;
  } else if (p == S(0)) {  // then q = 0 too: a triple root
    x[0] = -a3;
    n = 1;
  } else {
    const S m = S(2) * sm::sqrt(-p / S(3));
    S cos3 = S(3) * q / (p * m);  // cos(3φ), within [−1, 1] up to rounding
    cos3 = cos3 < S(-1) ? S(-1) : (cos3 > S(1) ? S(1) : cos3);
    const S phi = sm::atan2(sm::sqrt(S(1) - cos3 * cos3), cos3) / S(3);
    const S two_pi_3 = S(2) * sm::pi<S>() / S(3);
    x[0] = m * sm::cos(phi) - a3;
    x[1] = m * sm::cos(phi - two_pi_3) - a3;
    x[2] = m * sm::cos(phi + two_pi_3) - a3;
    n = 3;
  }
  for (int i = 0; i < n; ++i)
    for (int it = 0; it < 2; ++it) {
      const S r = x[i];
      const S f = ((r + a) * r + b) * r + c;
      const S df = (S(3) * r + S(2) * a) * r + b;
      if (df == S(0)) break;
      const S next = r - f / df;
      if (!(sm::abs(((next + a) * next + b) * next + c) < sm::abs(f))) break;  // keep only improvements
      x[i] = next;
    }
  for (int i = 1; i < n; ++i)  // ascending
    for (int j = i; j > 0 && x[j - 1] > x[j]; --j) {
      const S t = x[j];
      x[j] = x[j - 1], x[j - 1] = t;
    }
  return n;
}

}  // namespace geometry
}  // namespace rayslam
