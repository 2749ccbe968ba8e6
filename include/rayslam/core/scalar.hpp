#pragma once
/// \file scalar.hpp
/// Scalar math used by every device-callable function. Works for float and double (host and device) and for any
/// type whose overloads are found by argument-dependent lookup (ceres::Jet).
#include <cmath>
#include <limits>

#include <Eigen/Core>

#include "rayslam/core/hd.hpp"

namespace rayslam {
namespace sm {  // "scalar math"

template <class S> RAYSLAM_HD inline S sqrt(const S& x) { using std::sqrt; return sqrt(x); }
template <class S> RAYSLAM_HD inline S cbrt(const S& x) { using std::cbrt; return cbrt(x); }
template <class S> RAYSLAM_HD inline S sin(const S& x) { using std::sin; return sin(x); }
template <class S> RAYSLAM_HD inline S cos(const S& x) { using std::cos; return cos(x); }
template <class S> RAYSLAM_HD inline S exp(const S& x) { using std::exp; return exp(x); }
template <class S> RAYSLAM_HD inline S expm1(const S& x) { using std::expm1; return expm1(x); }
template <class S> RAYSLAM_HD inline S log(const S& x) { using std::log; return log(x); }
template <class S> RAYSLAM_HD inline S atan2(const S& y, const S& x) { using std::atan2; return atan2(y, x); }
template <class S> RAYSLAM_HD inline S abs(const S& x) { using std::abs; return abs(x); }
template <class S> RAYSLAM_HD inline bool isfinite(const S& x) { using std::isfinite; return isfinite(x); }
/// a·b + c rounded once.
template <class S> RAYSLAM_HD inline S fma(const S& a, const S& b, const S& c) { using std::fma; return fma(a, b, c); }

/// Every coefficient finite. Eigen's allFinite() is host-only code under nvcc; this one is device-callable.
template <class Derived>
RAYSLAM_HD inline bool all_finite(const Eigen::DenseBase<Derived>& m) {
  for (Eigen::Index c = 0; c < m.cols(); ++c)
    for (Eigen::Index r = 0; r < m.rows(); ++r)
      if (!isfinite(m(r, c))) return false;
  return true;
}

/// Machine epsilon of the scalar (for Jets: of the underlying real, compared through the Jet's value).
template <class S> RAYSLAM_HD inline S epsilon() { return Eigen::NumTraits<S>::epsilon(); }

template <class S> RAYSLAM_HD inline S pi() { return S(3.141592653589793238462643383279502884); }

template <class S> RAYSLAM_HD inline S quiet_nan() { return S(std::numeric_limits<double>::quiet_NaN()); }

}  // namespace sm
}  // namespace rayslam
