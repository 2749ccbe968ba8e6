#pragma once
/// \file cholesky.hpp
/// The Cholesky factorisation A = L·Lᵀ of a small dense symmetric positive-definite matrix, with the triangular
/// solves and the inverse built on it, written out so that it runs in device code and compiles in translation units
/// built by nvcc: Eigen's LLT, its dynamic-size triangular solves and its LU-based inverse above 4×4 do neither
/// (toolchain.md). Fixed or dynamic size; only the lower triangle of A is read.
#include <cmath>

#include <Eigen/Core>

#include "rayslam/core/hd.hpp"

namespace rayslam {

/// Overwrites A with L (lower triangular, strict upper part zeroed). Returns false, leaving A partly overwritten,
/// when a pivot is not positive and finite (A not positive definite to working precision).
template <class Derived>
RAYSLAM_HD inline bool cholesky_in_place(Eigen::MatrixBase<Derived>& A) {
  using S = typename Derived::Scalar;
  const int n = int(A.rows());
  for (int j = 0; j < n; ++j) {
    S d = A(j, j);
    for (int k = 0; k < j; ++k) d -= A(j, k) * A(j, k);
    if (!(d > S(0)) || !std::isfinite(d)) return false;
    const S l = std::sqrt(d);
    A(j, j) = l;
    for (int i = j + 1; i < n; ++i) {
      S s = A(i, j);
      for (int k = 0; k < j; ++k) s -= A(i, k) * A(j, k);
      A(i, j) = s / l;
    }
    for (int i = 0; i < j; ++i) A(i, j) = S(0);
  }
  return true;
}

/// B ← L⁻¹·B (forward substitution), L lower triangular with a non-zero diagonal.
template <class DL, class DB>
RAYSLAM_HD inline void solve_lower_in_place(const Eigen::MatrixBase<DL>& L, Eigen::MatrixBase<DB>& B) {
  const int n = int(L.rows());
  for (int c = 0; c < int(B.cols()); ++c)
    for (int i = 0; i < n; ++i) {
      typename DB::Scalar s = B(i, c);
      for (int k = 0; k < i; ++k) s -= L(i, k) * B(k, c);
      B(i, c) = s / L(i, i);
    }
}

/// B ← L⁻ᵀ·B (back substitution with Lᵀ).
template <class DL, class DB>
RAYSLAM_HD inline void solve_lower_transposed_in_place(const Eigen::MatrixBase<DL>& L, Eigen::MatrixBase<DB>& B) {
  const int n = int(L.rows());
  for (int c = 0; c < int(B.cols()); ++c)
    for (int i = n - 1; i >= 0; --i) {
      typename DB::Scalar s = B(i, c);
      for (int k = i + 1; k < n; ++k) s -= L(k, i) * B(k, c);
      B(i, c) = s / L(i, i);
    }
}

/// A = L·D·Lᵀ without pivoting, in place: L unit lower triangular below the diagonal (strict upper part zeroed), D
/// on the diagonal. Returns false, leaving A partly overwritten, when a pivot is zero or not finite; negative pivots
/// are kept (the caller judges definiteness from D, e.g. min D against max D).
template <class Derived>
RAYSLAM_HD inline bool ldlt_in_place(Eigen::MatrixBase<Derived>& A) {
  using S = typename Derived::Scalar;
  const int n = int(A.rows());
  for (int j = 0; j < n; ++j) {
    S d = A(j, j);
    for (int k = 0; k < j; ++k) d -= A(j, k) * A(j, k) * A(k, k);
    if (!(d != S(0)) || !std::isfinite(d)) return false;
    A(j, j) = d;
    for (int i = j + 1; i < n; ++i) {
      S s = A(i, j);
      for (int k = 0; k < j; ++k) s -= A(i, k) * A(j, k) * A(k, k);
      A(i, j) = s / d;
    }
    for (int i = 0; i < j; ++i) A(i, j) = S(0);
  }
  return true;
}

/// b ← A⁻¹·b with A = L·D·Lᵀ as ldlt_in_place leaves it.
template <class DL, class DB>
RAYSLAM_HD inline void ldlt_solve_in_place(const Eigen::MatrixBase<DL>& LD, Eigen::MatrixBase<DB>& b) {
  const int n = int(LD.rows());
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < i; ++k) b[i] -= LD(i, k) * b[k];
  for (int i = 0; i < n; ++i) b[i] /= LD(i, i);
  for (int i = n - 1; i >= 0; --i)
    for (int k = i + 1; k < n; ++k) b[i] -= LD(k, i) * b[k];
}

/// A⁻¹ of a symmetric positive-definite A (through L⁻ᵀ·L⁻¹). Returns false, leaving `inverse` unspecified, when A
/// is not positive definite.
template <class DA, class DI>
RAYSLAM_HD inline bool spd_inverse(const Eigen::MatrixBase<DA>& A, Eigen::MatrixBase<DI>& inverse) {
  typename DA::PlainObject L = A;
  if (!cholesky_in_place(L)) return false;
  inverse.setIdentity(A.rows(), A.cols());
  solve_lower_in_place(L, inverse);
  solve_lower_transposed_in_place(L, inverse);
  return true;
}

}  // namespace rayslam
