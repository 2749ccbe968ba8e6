#pragma once
/// \file essential.hpp
/// The essential matrix of two calibrated views from unit bearings (any central camera): f₂ᵀ·E·f₁ = 0 for
/// X₂ = R·X₁ + t, E = [t]×·R.
///  * essential_5pt: the minimal solver (Nistér, PAMI 2004; in Stewénius, Engels & Nistér's Gröbner-basis form,
///    ISPRS 2006). E = x·X + y·Y + z·Z + W over the null space of the five epipolar rows; the ten cubic constraints
///    det E = 0 and 2·E·Eᵀ·E − tr(E·Eᵀ)·E = 0 are reduced by Gauss–Jordan elimination over their ten cubic
///    monomials, which leaves the monomials of degree ≤ 2 as the quotient ring's basis b; multiplication by x is then
///    a 10×10 action matrix whose real eigenvectors are b at the solutions (x = b_x/b_1, …). Up to 10 solutions.
///  * essential_linear: the non-minimal fit on n ≥ 8 bearings (the eight-point algorithm on bearings, then the
///    nearest essential matrix: equal singular values, the third zero).
///  * decompose_essential: the four (R, t) of E (t unit), of which cheirality picks the one that puts the most
///    correspondences in front of both cameras.
///  * sampson_error2: the first-order geometric error of a correspondence on the tangent planes of its bearings
///    (tangent units ≈ radians; for a pinhole, pixels / focal length).
/// Host-only (dense eigen-decompositions).
#include <array>
#include <cmath>
#include <complex>
#include <limits>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/QR>
#include <Eigen/SVD>

#include "rayslam/core/status.hpp"
#include "rayslam/lie/details.hpp"

namespace rayslam {
namespace geometry {

namespace detail {

/// A polynomial of degree ≤ 3 in (x, y, z) on the 20 monomials, cubic ones first (the order the elimination needs):
/// x³ x²y x²z xy² xyz xz² y³ y²z yz² z³ | x² xy xz y² yz z² | x y z | 1.
struct Cubic3 {
  double c[20] = {};
  static constexpr int exps[20][3] = {{3, 0, 0}, {2, 1, 0}, {2, 0, 1}, {1, 2, 0}, {1, 1, 1}, {1, 0, 2}, {0, 3, 0},
                                      {0, 2, 1}, {0, 1, 2}, {0, 0, 3}, {2, 0, 0}, {1, 1, 0}, {1, 0, 1}, {0, 2, 0},
                                      {0, 1, 1}, {0, 0, 2}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {0, 0, 0}};
  static int index(int a, int b, int c) {
    for (int i = 0; i < 20; ++i)
      if (exps[i][0] == a && exps[i][1] == b && exps[i][2] == c) return i;
    return -1;
  }
  /// The monomial of the product of monomials i and j (−1: degree above 3), tabulated once.
  static const int* product_table() {
    static const auto table = [] {
      std::array<int, 400> t{};
      for (int i = 0; i < 20; ++i)
        for (int j = 0; j < 20; ++j)
          t[std::size_t(20 * i + j)] = index(exps[i][0] + exps[j][0], exps[i][1] + exps[j][1], exps[i][2] + exps[j][2]);
      return t;
    }();
    return table.data();
  }
  static Cubic3 linear(double x, double y, double z, double w) {
    Cubic3 p;
    p.c[16] = x, p.c[17] = y, p.c[18] = z, p.c[19] = w;
    return p;
  }
  Cubic3 operator*(const Cubic3& o) const {  // the product's degree must stay ≤ 3
    const int* table = product_table();
    int nz_a[20], nz_b[20], na = 0, nb = 0;
    for (int i = 0; i < 20; ++i) {
      if (c[i] != 0) nz_a[na++] = i;
      if (o.c[i] != 0) nz_b[nb++] = i;
    }
    Cubic3 r;
    for (int a = 0; a < na; ++a)
      for (int b = 0; b < nb; ++b) {
        const int k = table[20 * nz_a[a] + nz_b[b]];
        if (k >= 0) r.c[k] += c[nz_a[a]] * o.c[nz_b[b]];
      }
    return r;
  }
  Cubic3 operator+(const Cubic3& o) const {
    Cubic3 r;
    for (int i = 0; i < 20; ++i) r.c[i] = c[i] + o.c[i];
    return r;
  }
  Cubic3 operator-(const Cubic3& o) const {
    Cubic3 r;
    for (int i = 0; i < 20; ++i) r.c[i] = c[i] - o.c[i];
    return r;
  }
  Cubic3 operator*(double s) const {
    Cubic3 r;
    for (int i = 0; i < 20; ++i) r.c[i] = c[i] * s;
    return r;
  }
};

/// The epipolar row of a correspondence: row·vec(E) = f₂ᵀ·E·f₁ (vec row-major).
inline Eigen::Matrix<double, 1, 9> epipolar_row(const Eigen::Vector3d& f1, const Eigen::Vector3d& f2) {
  Eigen::Matrix<double, 1, 9> r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r[3 * i + j] = f2[i] * f1[j];
  return r;
}

}  // namespace detail

/// Up to 10 essential matrices (unit Frobenius norm) from 5 correspondences; 0 for a degenerate sample.
inline int essential_5pt(const Eigen::Vector3d* f1, const Eigen::Vector3d* f2, Eigen::Matrix3d* E) {
  using detail::Cubic3;
  Eigen::Matrix<double, 9, 5> Qt;
  for (int k = 0; k < 5; ++k) {
    if (!f1[k].allFinite() || !f2[k].allFinite()) return 0;
    const double n1 = f1[k].norm(), n2 = f2[k].norm();
    if (!(n1 > 0) || !(n2 > 0)) return 0;
    Qt.col(k) = detail::epipolar_row(f1[k] / n1, f2[k] / n2).transpose();
  }
  // The null space of the 5×9 rows: the last four columns of the Q factor of their transpose.
  const Eigen::HouseholderQR<Eigen::Matrix<double, 9, 5>> qr(Qt);
  const Eigen::Matrix<double, 9, 9> Qf = qr.householderQ() * Eigen::Matrix<double, 9, 9>::Identity();
  // Rank: the R factor's smallest diagonal against its largest.
  const auto Rd = qr.matrixQR().diagonal().cwiseAbs();
  if (!(Rd.minCoeff() > 1e-12 * Rd.maxCoeff())) return 0;
  const Eigen::Matrix<double, 9, 4> N = Qf.rightCols<4>();
  Cubic3 e[3][3];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) e[i][j] = Cubic3::linear(N(3 * i + j, 0), N(3 * i + j, 1), N(3 * i + j, 2), N(3 * i + j, 3));
  Eigen::Matrix<double, 10, 20> A;
  const Cubic3 det = e[0][0] * (e[1][1] * e[2][2] - e[1][2] * e[2][1]) - e[0][1] * (e[1][0] * e[2][2] - e[1][2] * e[2][0]) +
                     e[0][2] * (e[1][0] * e[2][1] - e[1][1] * e[2][0]);
  for (int m = 0; m < 20; ++m) A(0, m) = det.c[m];
  Cubic3 P[3][3];  // E·Eᵀ
  for (int i = 0; i < 3; ++i)
    for (int j = i; j < 3; ++j) {
      P[i][j] = e[i][0] * e[j][0] + e[i][1] * e[j][1] + e[i][2] * e[j][2];
      P[j][i] = P[i][j];
    }
  const Cubic3 tr = P[0][0] + P[1][1] + P[2][2];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      const Cubic3 q = (P[i][0] * e[0][j] + P[i][1] * e[1][j] + P[i][2] * e[2][j]) * 2.0 - tr * e[i][j];
      for (int m = 0; m < 20; ++m) A(1 + 3 * i + j, m) = q.c[m];
    }
  // Gauss–Jordan over the cubic monomials: A = [C | D] → each cubic monomial ≡ −(C⁻¹·D)·b.
  const Eigen::FullPivLU<Eigen::Matrix<double, 10, 10>> lu(A.leftCols<10>());
  if (lu.rank() < 10) return 0;
  const Eigen::Matrix<double, 10, 10> B = lu.solve(A.rightCols<10>());
  // Multiplication by x on b = (x², xy, xz, y², yz, z², x, y, z, 1): M·b = x·b at every solution.
  Eigen::Matrix<double, 10, 10> M = Eigen::Matrix<double, 10, 10>::Zero();
  for (int k = 0; k < 6; ++k) M.row(k) = -B.row(k);  // x·(x², xy, xz, y², yz, z²) = x³, x²y, x²z, xy², xyz, xz²
  M(6, 0) = M(7, 1) = M(8, 2) = M(9, 6) = 1;          // x·(x, y, z, 1) = x², xy, xz, x
  if (!M.allFinite()) return 0;
  const Eigen::EigenSolver<Eigen::Matrix<double, 10, 10>> es(M);
  if (es.info() != Eigen::Success) return 0;
  int n = 0;
  for (int k = 0; k < 10; ++k) {
    const std::complex<double> lam = es.eigenvalues()[k];
    if (std::abs(lam.imag()) > 1e-8 * (1 + std::abs(lam.real()))) continue;
    const Eigen::Matrix<std::complex<double>, 10, 1> v = es.eigenvectors().col(k);
    if (std::abs(v[9]) < 1e-300) continue;
    const double x = (v[6] / v[9]).real(), y = (v[7] / v[9]).real(), z = (v[8] / v[9]).real();
    Eigen::Matrix<double, 9, 1> ev = x * N.col(0) + y * N.col(1) + z * N.col(2) + N.col(3);
    const double nrm = ev.norm();
    if (!(nrm > 0) || !ev.allFinite()) continue;
    ev /= nrm;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) E[n](i, j) = ev[3 * i + j];
    ++n;
  }
  return n;
}

/// The nearest essential matrix to M (Frobenius): singular values (1, 1, 0)/√2.
inline Eigen::Matrix3d nearest_essential(const Eigen::Matrix3d& M) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  return svd.matrixU() * Eigen::Vector3d(1, 1, 0).asDiagonal() * svd.matrixV().transpose() / std::sqrt(2.0);
}

/// E from n ≥ 8 correspondences by linear least squares on the epipolar rows, projected to the essential manifold.
inline Status essential_linear(const Eigen::Vector3d* f1, const Eigen::Vector3d* f2, int n, Eigen::Matrix3d* E) {
  if (n < 8) return Status::too_few_matches;
  Eigen::Matrix<double, 9, 9> AtA = Eigen::Matrix<double, 9, 9>::Zero();
  for (int k = 0; k < n; ++k) {
    if (!f1[k].allFinite() || !f2[k].allFinite()) return Status::invalid_input;
    const Eigen::Matrix<double, 1, 9> r = detail::epipolar_row(f1[k].normalized(), f2[k].normalized());
    AtA.noalias() += r.transpose() * r;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 9, 9>> es(AtA);
  if (es.info() != Eigen::Success) return Status::degenerate;
  // A second null direction: the correspondences do not fix E (e.g. every point on one plane with pure rotation).
  if (!(es.eigenvalues()[1] > 1e-20 * es.eigenvalues()[8])) return Status::degenerate;
  Eigen::Matrix3d M;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) M(i, j) = es.eigenvectors()(3 * i + j, 0);
  *E = nearest_essential(M);
  return E->allFinite() ? Status::ok : Status::degenerate;
}

/// Squared Sampson error of f₂ᵀ·E·f₁ on the tangent planes of the unit bearings.
inline double sampson_error2(const Eigen::Matrix3d& E, const Eigen::Vector3d& f1, const Eigen::Vector3d& f2) {
  const Eigen::Vector3d Ef1 = E * f1, Etf2 = E.transpose() * f2;
  const double e = f2.dot(Ef1);
  // The gradient of e on each sphere: its component orthogonal to the bearing.
  const double g = (Ef1 - f2 * f2.dot(Ef1)).squaredNorm() + (Etf2 - f1 * f1.dot(Etf2)).squaredNorm();
  if (!(g > 0)) return e == 0 ? 0.0 : std::numeric_limits<double>::infinity();
  return e * e / g;
}

/// Depths (λ₁, λ₂) of a correspondence under X₂ = R·X₁ + t (λ₂·f₂ = λ₁·R·f₁ + t) by least squares; false when the
/// rays are parallel.
inline bool two_view_depths(const Eigen::Matrix3d& R, const Eigen::Vector3d& t, const Eigen::Vector3d& f1,
                            const Eigen::Vector3d& f2, double* l1, double* l2) {
  const Eigen::Vector3d a = R * f1;
  // [a, −f₂]·(λ₁, λ₂)ᵀ = −t, normal equations 2×2.
  const double aa = a.dot(a), ab = -a.dot(f2), bb = f2.dot(f2);
  const double ra = -a.dot(t), rb = f2.dot(t);
  const double det = aa * bb - ab * ab;
  if (!(det > 1e-14 * aa * bb)) return false;
  *l1 = (ra * bb - ab * rb) / det;
  *l2 = (aa * rb - ab * ra) / det;
  return true;
}

/// True when the correspondence lies in front of both cameras under X₂ = R·X₁ + t.
inline bool in_front_of_both(const Eigen::Matrix3d& R, const Eigen::Vector3d& t, const Eigen::Vector3d& f1,
                             const Eigen::Vector3d& f2) {
  double l1, l2;
  return two_view_depths(R, t, f1, f2, &l1, &l2) && l1 > 0 && l2 > 0;
}

/// E = [t]×·R of a motion, scaled to ‖E‖ = 1 (for ‖t‖ > 0).
inline Eigen::Matrix3d essential_from_motion(const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
  const Eigen::Matrix3d E = lie::details::hat3(t) * R;
  return E / E.norm();
}

/// The (R, t) of E (‖t‖ = 1) that puts the most of the flagged correspondences in front of both cameras; returns
/// that count (0: none in front, or E not essential).
inline int decompose_essential(const Eigen::Matrix3d& E, const Eigen::Vector3d* f1, const Eigen::Vector3d* f2,
                               const unsigned char* use, int n, Eigen::Matrix3d* R_out, Eigen::Vector3d* t_out) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(E, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d U = svd.matrixU(), V = svd.matrixV();
  if (U.determinant() < 0) U = -U;
  if (V.determinant() < 0) V = -V;
  Eigen::Matrix3d W;
  W << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  const Eigen::Matrix3d Rs[2] = {U * W * V.transpose(), U * W.transpose() * V.transpose()};
  const Eigen::Vector3d t = U.col(2);
  int best = 0;
  for (int r = 0; r < 2; ++r)
    for (int s = -1; s <= 1; s += 2) {
      const Eigen::Vector3d ts = double(s) * t;
      int front = 0;
      for (int k = 0; k < n; ++k) front += (!use || use[k]) && in_front_of_both(Rs[r], ts, f1[k], f2[k]);
      if (front > best) best = front, *R_out = Rs[r], *t_out = ts;
    }
  return best;
}

}  // namespace geometry
}  // namespace rayslam
