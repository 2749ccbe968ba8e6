#pragma once
/// \file validity_limit.hpp
/// Where a distortion model stops being invertible: the first t in (0, t_max] at which the derivative of its radial
/// map, g(t), stops being positive (g(0) = 1 for every model here). Host code, run once when a camera is made.
#include <cmath>
#include <limits>

namespace rayslam {
namespace camera {
namespace detail {

/// The first root of g in (0, t_max], or +∞ when g stays positive there. A scan at t_max·(k/steps)² (fine near 0,
/// where the roots of strongly distorted models lie) finds the first sign change, then bisection to the last bit;
/// the models' derivatives are low-degree polynomials, so a root pair inside one scan interval is not a concern.
template <class G>
double first_nonpositive(const G& g, double t_max, int steps = 4096) {
  double lo = 0;
  for (int k = 1; k <= steps; ++k) {
    const double t = t_max * (double(k) / steps) * (double(k) / steps);
    const double v = g(t);
    if (!(v > 0)) {  // NaN counts as the end of validity too
      double hi = t;
      for (int it = 0; it < 200 && hi - lo > 4 * std::numeric_limits<double>::epsilon() * hi; ++it) {
        const double m = 0.5 * (lo + hi);
        (g(m) > 0 ? lo : hi) = m;
      }
      return lo;
    }
    lo = t;
  }
  return std::numeric_limits<double>::infinity();
}

}  // namespace detail
}  // namespace camera
}  // namespace rayslam
