#pragma once
/// \file validity_limit.hpp
/// Where a distortion model stops being invertible: the first s in (0, s_max] at which the derivative of its radial
/// map, a polynomial g(s) with g(0) = 1 for every model here, stops being positive. Host code, run when a camera's
/// parameters are set (every Levenberg–Marquardt step of a bundle adjustment that refines intrinsics).
///
/// The roots are isolated exactly instead of by sampling: between consecutive sign changes of g′ the polynomial is
/// monotone, and g′'s sign changes are found the same way from g″ (recursion on the degree). Each monotone piece
/// whose end is not positive holds the first root, found by bisection to the last bit: about 60 evaluations per
/// degree, and no root pair can hide between two samples. Degree ≤ 2 (the radial–tangential model without k₃, as
/// in BAL's cameras) takes the quadratic formula.
#include <cmath>
#include <initializer_list>
#include <limits>

namespace rayslam {
namespace camera {
namespace detail {

/// Σ c[i]·s^i for i ≤ n (Horner).
inline double poly_eval(const double* c, int n, double s) {
  double v = c[n];
  for (int i = n - 1; i >= 0; --i) v = v * s + c[i];
  return v;
}

/// The points in (lo, hi] where p = Σ c[i] s^i (degree n ≤ 8) changes sign (p > 0 against p ≤ 0), ascending, at
/// most `most` of them, into out; returns their count. Each is the last point on the side p had before the change,
/// to the last bit (bisection). Between p′'s sign changes p is monotone, so each piece holds at most one.
inline int sign_changes(const double* c, int n, double lo, double hi, double* out, int most = 8) {
  while (n > 0 && c[n] == 0) --n;
  if (n <= 0 || !(hi > lo)) return 0;
  double d[8], crit[8];
  for (int i = 1; i <= n; ++i) d[i - 1] = double(i) * c[i];
  const int m = sign_changes(d, n - 1, lo, hi, crit);
  int count = 0;
  double a = lo;
  bool pos_a = poly_eval(c, n, lo) > 0;
  for (int k = 0; k <= m && count < most; ++k) {
    const double b = k < m ? crit[k] : hi;
    const bool pos_b = poly_eval(c, n, b) > 0;  // NaN counts as not positive
    if (pos_a != pos_b) {
      double p = a, q = b;  // p on a's side, q on b's
      for (int it = 0; it < 200 && q - p > 4 * std::numeric_limits<double>::epsilon() * std::abs(q); ++it) {
        const double mid = 0.5 * (p + q);
        ((poly_eval(c, n, mid) > 0) == pos_a ? p : q) = mid;
      }
      out[count++] = p;
    }
    a = b, pos_a = pos_b;
  }
  return count;
}

/// The smallest root in (0, s_max] of c[0] + c[1] s + c[2] s² (c[0] > 0) by the stable quadratic formula, moved to
/// the last double where p > 0 (a few ulps); +∞ when there is none; NaN when rounding leaves p's sign unsettled
/// for more than 16 ulps below the root (two roots within ~1e-5 of each other: the caller then bisects).
inline double first_nonpositive_quadratic(const double* c, double s_max) {
  const double A = c[2], B = c[1], C = c[0];
  double r = std::numeric_limits<double>::infinity();
  if (A == 0) {
    if (B < 0) r = -C / B;
  } else {
    const double disc = B * B - 4 * A * C;
    if (disc >= 0) {
      const double q = -0.5 * (B + std::copysign(std::sqrt(disc), B));
      for (const double x : {q / A, q != 0 ? C / q : std::numeric_limits<double>::infinity()})
        if (x > 0 && x < r) r = x;
    }
  }
  if (!(r <= s_max)) return std::numeric_limits<double>::infinity();
  for (int k = 0; k < 16 && !(poly_eval(c, 2, r) > 0); ++k) r = std::nextafter(r, 0.0);
  if (!(poly_eval(c, 2, r) > 0)) return std::numeric_limits<double>::quiet_NaN();
  for (int k = 0; k < 16; ++k) {
    const double up = std::nextafter(r, s_max);
    if (!(poly_eval(c, 2, up) > 0) || up == r) break;
    r = up;
  }
  return r;
}

/// The first s in (0, s_max] with p(s) = Σ c[i] s^i ≤ 0 (degree n ≤ 8), as the last positive point of the
/// bisection (of the quadratic formula for degree ≤ 2), or +∞ when p stays positive there; 0 when a coefficient is
/// not finite or p(0) = c[0] is not positive (no point is valid).
inline double first_nonpositive(const double* c, int n, double s_max) {
  for (int i = 0; i <= n; ++i)
    if (!std::isfinite(c[i])) return 0;
  if (!(c[0] > 0)) return 0;
  while (n > 0 && c[n] == 0) --n;
  if (n <= 2) {
    const double q[3] = {c[0], n >= 1 ? c[1] : 0.0, n >= 2 ? c[2] : 0.0};
    const double r = first_nonpositive_quadratic(q, s_max);
    if (r == r) return r;
  }
  double first;  // p(0) > 0, so its first sign change is the end of validity
  return sign_changes(c, n, 0.0, s_max, &first, 1) == 1 ? first : std::numeric_limits<double>::infinity();
}

}  // namespace detail
}  // namespace camera
}  // namespace rayslam
