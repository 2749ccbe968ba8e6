#pragma once
/// \file step_math.hpp
/// The arithmetic of one preintegration step (preintegration.hpp): Exp(φ) with the right Jacobian J_r(φ) from one
/// sin/cos pair, and the 3×3 products the step is made of, written out so that they inline on the host and the
/// device.
#include <Eigen/Core>

#include "rayslam/core/hd.hpp"
#include "rayslam/core/scalar.hpp"
#include "rayslam/lie/so3.hpp"

namespace rayslam {
namespace inertial {

namespace detail {
/// J_r(φ) = α I − b φ^ + c φφᵀ (below), and J_r J_rᵀ = s I + t φφᵀ: with φ^φ = 0 and φ^² = φφᵀ − θ² I the products of
/// φ^ with φφᵀ vanish, leaving s = α² + b²θ², t = 2αc + c²θ² − b² (≈ 1 − θ²/12 and 1/12 for small θ).
template <class S>
struct RightJacobianCoeffs {
  S alpha, b, c, theta2;
  RAYSLAM_HD S gram_identity() const { return alpha * alpha + b * b * theta2; }          // s
  RAYSLAM_HD S gram_outer() const { return S(2) * alpha * c + c * c * theta2 - b * b; }  // t
};

/// Exp(φ) and J_r(φ) from one sin/cos pair: J_r = I − b φ^ + c φ^², b = (1−cos θ)/θ² = 2(sin(θ/2)/θ)²,
/// c = (θ − sin θ)/θ³ (its Taylor series below θ = 0.5, where the closed form would cancel). coeffs (optional)
/// receives α = 1 − c θ², b, c and θ². Forced inline: called out of line, its results pass through memory that the
/// step then reads with wider loads than were stored (≈ 10 % of BM_preintegrate with g++ 12).
template <class S>
RAYSLAM_HD EIGEN_ALWAYS_INLINE lie::SO3<S> exp_and_right_jacobian(const Eigen::Matrix<S, 3, 1>& phi,
                                                                  Eigen::Matrix<S, 3, 3>* Jr,
                                                                  RightJacobianCoeffs<S>* coeffs = nullptr) {
  const S t2 = phi.squaredNorm();
  S hs, ch;  // sin(θ/2)/θ, cos(θ/2)
  if (t2 < S(1e-2)) {  // θ < 0.1 (a step of a few ms): the series below to 5 terms, < 1e-19 relative
    const S x = S(0.25) * t2;
    const S x2 = x * x;  // Estrin's scheme: a shorter dependency chain than Horner's
    hs = (S(0.5) + x * S(-0.5 / 6.0)) + x2 * ((S(0.5 / 120.0) + x * S(-0.5 / 5040.0)) + x2 * S(0.5 / 362880.0));
    ch = (S(1) + x * S(-0.5)) + x2 * ((S(1.0 / 24.0) + x * S(-1.0 / 720.0)) + x2 * S(1.0 / 40320.0));
  } else if (t2 < S(0.25)) {  // their series in x = (θ/2)² ≤ 1/16, 8 terms each: < 1e-19 relative
    const S x = S(0.25) * t2;
    const S ks[8] = {S(0.5),        S(-0.5 / 6.0),           S(0.5 / 120.0),          S(-0.5 / 5040.0),
                     S(0.5 / 362880.0), S(-0.5 / 39916800.0), S(0.5 / 6227020800.0), S(-0.5 / 1307674368000.0)};
    const S kc[8] = {S(1),         S(-1.0 / 2.0),          S(1.0 / 24.0),           S(-1.0 / 720.0),
                     S(1.0 / 40320.0), S(-1.0 / 3628800.0), S(1.0 / 479001600.0),   S(-1.0 / 87178291200.0)};
    hs = ks[7], ch = kc[7];
    for (int i = 6; i >= 0; --i) hs = ks[i] + x * hs, ch = kc[i] + x * ch;
  } else {
    const S t = sm::sqrt(t2);
    hs = sm::sin(t / S(2)) / t;
    ch = sm::cos(t / S(2));
  }
  const S b = S(2) * hs * hs;
  S c;
  if (t2 < S(1e-2)) {  // 5 terms of the series below: < 1e-19 relative
    const S t4 = t2 * t2;
    c = (S(1.0 / 6.0) + t2 * S(-1.0 / 120.0)) +
        t4 * ((S(1.0 / 5040.0) + t2 * S(-1.0 / 362880.0)) + t4 * S(1.0 / 39916800.0));
  } else if (t2 < S(0.25)) {  // Σ (−1)^k θ^{2k}/(2k+3)!, 8 terms: < 1e-19 relative at θ = 0.5
    const S k[8] = {S(1.0 / 6.0),           S(-1.0 / 120.0),          S(1.0 / 5040.0),
                    S(-1.0 / 362880.0),     S(1.0 / 39916800.0),      S(-1.0 / 6227020800.0),
                    S(1.0 / 1307674368000.0), S(-1.0 / 355687428096000.0)};
    c = k[7];
    for (int i = 6; i >= 0; --i) c = k[i] + t2 * c;
  } else {
    c = (S(1) - S(2) * hs * ch) / t2;  // sin θ/θ = 2 hs ch
  }
  // φ^² = φφᵀ − θ² I, so J_r = (1 − c θ²) I − b φ^ + c φφᵀ.
  const S alpha = S(1) - c * t2;
  if (coeffs) *coeffs = RightJacobianCoeffs<S>{alpha, b, c, t2};
  *Jr = c * (phi * phi.transpose());
  Jr->diagonal().array() += alpha;
  (*Jr)(0, 1) += b * phi.z(), (*Jr)(1, 0) -= b * phi.z();
  (*Jr)(0, 2) -= b * phi.y(), (*Jr)(2, 0) += b * phi.y();
  (*Jr)(1, 2) += b * phi.x(), (*Jr)(2, 1) -= b * phi.x();
  return lie::SO3<S>::from_params_unchecked(hs * phi.x(), hs * phi.y(), hs * phi.z(), ch);
}
/// A·B for 3×3 matrices, written out so that it inlines (Eigen's product kernel is an out-of-line call at -O3 here,
/// and the step is a dozen of them).
template <class S>
RAYSLAM_HD inline Eigen::Matrix<S, 3, 3> mul3(const Eigen::Matrix<S, 3, 3>& A, const Eigen::Matrix<S, 3, 3>& B) {
  Eigen::Matrix<S, 3, 3> C;
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 3; ++i) C(i, j) = A(i, 0) * B(0, j) + A(i, 1) * B(1, j) + A(i, 2) * B(2, j);
  return C;
}
/// v^ A: v × each column of A.
template <class S>
RAYSLAM_HD inline Eigen::Matrix<S, 3, 3> cross_columns(const Eigen::Matrix<S, 3, 1>& v, const Eigen::Matrix<S, 3, 3>& A) {
  Eigen::Matrix<S, 3, 3> C;
  for (int j = 0; j < 3; ++j) {
    C(0, j) = v.y() * A(2, j) - v.z() * A(1, j);
    C(1, j) = v.z() * A(0, j) - v.x() * A(2, j);
    C(2, j) = v.x() * A(1, j) - v.y() * A(0, j);
  }
  return C;
}
/// k a bᵀ.
template <class S>
RAYSLAM_HD inline Eigen::Matrix<S, 3, 3> outer_scaled(S k, const Eigen::Matrix<S, 3, 1>& a,
                                                      const Eigen::Matrix<S, 3, 1>& b) {
  Eigen::Matrix<S, 3, 3> C;
  for (int j = 0; j < 3; ++j) {
    const S kb = k * b(j);
    for (int i = 0; i < 3; ++i) C(i, j) = kb * a(i);
  }
  return C;
}
/// A·Bᵀ for 3×3 matrices.
template <class S>
RAYSLAM_HD inline Eigen::Matrix<S, 3, 3> mul3t(const Eigen::Matrix<S, 3, 3>& A, const Eigen::Matrix<S, 3, 3>& B) {
  Eigen::Matrix<S, 3, 3> C;
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 3; ++i) C(i, j) = A(i, 0) * B(j, 0) + A(i, 1) * B(j, 1) + A(i, 2) * B(j, 2);
  return C;
}
}  // namespace detail

}  // namespace inertial
}  // namespace rayslam
