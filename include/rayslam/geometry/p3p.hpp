#pragma once
/// \file p3p.hpp
/// The minimal absolute pose: the camera pose from three world points X_i and their unit bearings f_i (any central
/// camera: camera::*::unproject), device-callable in float and double.
///
/// The depths λ_i (λ_i·f_i = R·X_i + t) keep the triangle's sides: Λᵀ·M_ij·Λ = ‖X_i − X_j‖² = a_ij, with
/// M_ij the quadratic form λ_i² + λ_j² − 2·(f_i·f_j)·λ_i·λ_j. Two homogeneous conics follow, D₁ = a₀₂·M₀₁ − a₀₁·M₀₂
/// and D₂ = a₁₂·M₀₂ − a₀₂·M₁₂ (ΛᵀD₁Λ = ΛᵀD₂Λ = 0), and the solutions are their common points. As in Lambda Twist
/// (Persson & Nordberg, ECCV 2018), a degenerate member D₀ = D₁ + γ·D₂ of their pencil — a real root of the cubic
/// det(D₁ + γ·D₂) = 0 — is a pair of planes through the origin (D₀'s eigenvalues σ₊ > 0 > σ₋:
/// √σ₊·(e₊·Λ) = ±√−σ₋·(e₋·Λ)) that holds every common point. Each plane meets the other conic in two directions; the
/// scale comes from the sides, λ_i > 0 is kept, a few Gauss–Newton steps on the three side equations polish the
/// depths, and (R, t) maps the world triangle onto the camera-frame one λ_i·f_i.
/// p3p returns 0–4 poses T_CW = (R, t) (world to camera); 0 for a degenerate sample (colinear or coincident points,
/// parallel or non-finite bearings).
#include <type_traits>

#include <Eigen/Core>

#include "rayslam/core/hd.hpp"
#include "rayslam/core/scalar.hpp"
#include "rayslam/geometry/polynomial.hpp"
#include "rayslam/geometry/triangulation.hpp"

namespace rayslam {
namespace geometry {

namespace detail {

template <class S>
RAYSLAM_HD inline Eigen::Matrix<S, 3, 3> adjugate3(const Eigen::Matrix<S, 3, 3>& A) {
  Eigen::Matrix<S, 3, 3> C;
  C.col(0) = A.col(1).cross(A.col(2));
  C.col(1) = A.col(2).cross(A.col(0));
  C.col(2) = A.col(0).cross(A.col(1));
  return C.transpose();  // adj(A) = cofactor matrixᵀ; the cofactor columns are the cross products of A's columns
}

/// The unit null direction of A − σ·I for a symmetric A: the largest cross product of two of its rows.
template <class S>
RAYSLAM_HD inline Eigen::Matrix<S, 3, 1> eigenvector3(const Eigen::Matrix<S, 3, 3>& A, S sigma) {
  Eigen::Matrix<S, 3, 3> B = A;
  B(0, 0) -= sigma, B(1, 1) -= sigma, B(2, 2) -= sigma;
  const Eigen::Matrix<S, 3, 1> r0 = B.row(0).transpose(), r1 = B.row(1).transpose(), r2 = B.row(2).transpose();
  Eigen::Matrix<S, 3, 1> c = r0.cross(r1), c1 = r0.cross(r2), c2 = r1.cross(r2);
  if (c1.squaredNorm() > c.squaredNorm()) c = c1;
  if (c2.squaredNorm() > c.squaredNorm()) c = c2;
  const S n = c.norm();
  return n > S(0) ? Eigen::Matrix<S, 3, 1>(c / n) : Eigen::Matrix<S, 3, 1>::Zero();
}

/// An orthonormal frame of a triangle: e₀ along p₁ − p₀, e₂ along its normal.
template <class S>
RAYSLAM_HD inline bool triangle_frame(const Eigen::Matrix<S, 3, 1>* p, Eigen::Matrix<S, 3, 3>* F) {
  const Eigen::Matrix<S, 3, 1> a = p[1] - p[0], b = p[2] - p[0];
  const Eigen::Matrix<S, 3, 1> n = a.cross(b);
  const S na = a.norm(), nn = n.norm();
  // Colinear to rounding: the normal is lost below a few hundred ulps of ‖a‖·‖b‖.
  if (!(na > S(0)) || !(nn > S(256) * sm::epsilon<S>() * na * b.norm())) return false;
  F->col(0) = a / na;
  F->col(2) = n / nn;
  F->col(1) = F->col(2).cross(F->col(0));
  return true;
}

}  // namespace detail

namespace detail {
template <class S>
RAYSLAM_HD inline int p3p_impl(const Eigen::Matrix<S, 3, 1>* f_in, const Eigen::Matrix<S, 3, 1>* X,
                               Eigen::Matrix<S, 3, 3>* R, Eigen::Matrix<S, 3, 1>* t) {
  using V3 = Eigen::Matrix<S, 3, 1>;
  using M3 = Eigen::Matrix<S, 3, 3>;
  V3 f[3];
  for (int i = 0; i < 3; ++i) {
    if (!sm::all_finite(f_in[i]) || !sm::all_finite(X[i])) return 0;
    const S n = f_in[i].norm();
    if (!(n > S(0))) return 0;
    f[i] = f_in[i] / n;
  }
  M3 Fw;
  if (!detail::triangle_frame(X, &Fw)) return 0;  // colinear or coincident world points
  const S b01 = f[0].dot(f[1]), b02 = f[0].dot(f[2]), b12 = f[1].dot(f[2]);
  const S a01 = (X[0] - X[1]).squaredNorm(), a02 = (X[0] - X[2]).squaredNorm(), a12 = (X[1] - X[2]).squaredNorm();
  M3 M01, M02, M12;
  M01 << S(1), -b01, S(0), -b01, S(1), S(0), S(0), S(0), S(0);
  M02 << S(1), S(0), -b02, S(0), S(0), S(0), -b02, S(0), S(1);
  M12 << S(0), S(0), S(0), S(0), S(1), -b12, S(0), -b12, S(1);
  const M3 D1 = a02 * M01 - a01 * M02, D2 = a12 * M02 - a02 * M12;
  // det(A + γ·B) = det A + γ·tr(adj(A)·B) + γ²·tr(A·adj(B)) + γ³·det B; solve it in the pencil's better-scaled
  // direction (leading coefficient the larger determinant), so that the cubic is monic without overflow.
  const M3 adj1 = detail::adjugate3(D1), adj2 = detail::adjugate3(D2);
  const S det1 = D1.determinant(), det2 = D2.determinant();
  const bool fwd = sm::abs(det2) >= sm::abs(det1);
  const M3& A = fwd ? D1 : D2;
  const M3& B = fwd ? D2 : D1;
  const S c3 = fwd ? det2 : det1, c0 = fwd ? det1 : det2;
  const S c1 = (fwd ? adj1 * D2 : adj2 * D1).trace(), c2 = (fwd ? D1 * adj2 : D2 * adj1).trace();
  S roots[3];
  int nr = 0;
  if (c3 != S(0)) {
    nr = solve_cubic(c2 / c3, c1 / c3, c0 / c3, roots);
  } else {  // both conics singular: D₁ (or D₂) is itself degenerate
    roots[0] = S(0);
    nr = 1;
  }
  // The pencil member that is a real pair of planes: opposite-signed outer eigenvalues (the middle one vanishes).
  M3 D0;
  S sp = S(0), sn = S(0);
  bool found = false;
  for (int k = nr - 1; k >= 0 && !found; --k) {
    D0 = A + roots[k] * B;
    const V3 ev = detail::symmetric_eigenvalues(D0);
    const S scale = sm::abs(ev[0]) > sm::abs(ev[2]) ? sm::abs(ev[0]) : sm::abs(ev[2]);
    if (!(scale > S(0))) continue;
    // The vanishing eigenvalue is the middle one when the outer two have opposite signs.
    if (ev[0] < S(0) && ev[2] > S(0) && sm::abs(ev[1]) <= S(1e-3) * scale) {
      sn = ev[0], sp = ev[2];
      found = true;
    }
  }
  if (!found) return 0;
  const V3 ep = detail::eigenvector3(D0, sp), en = detail::eigenvector3(D0, sn);
  if (ep.squaredNorm() == S(0) || en.squaredNorm() == S(0)) return 0;
  const M3& Dc = B;  // the other conic: independent of D₀, through the same points
  const M3 Msum = M01 + M02 + M12;
  const S asum = a01 + a02 + a12;
  V3 lambdas[4];
  int nl = 0;
  for (int sgn = -1; sgn <= 1; sgn += 2) {
    const V3 normal = sm::sqrt(sp) * ep + S(sgn) * sm::sqrt(-sn) * en;  // the plane normal·Λ = 0
    // An orthonormal basis (u, w) of the plane.
    V3 u, w;
    detail::tangent_basis<S>(normal.normalized(), &u, &w);
    // (α·u + β·w)ᵀ·Dc·(α·u + β·w) = A·α² + 2B·αβ + C·β² = 0: two directions.
    const S qa = u.dot(Dc * u), qb = u.dot(Dc * w), qc = w.dot(Dc * w);
    // A double root (two poses merging) may come out slightly negative: rounding, not a complex pair.
    S disc = qb * qb - qa * qc;
    if (disc < S(0) && -disc <= sm::sqrt(sm::epsilon<S>()) * (qb * qb + sm::abs(qa * qc))) disc = S(0);
    if (disc < S(0)) continue;
    const S sq = sm::sqrt(disc);
    const S q = -(qb + (qb >= S(0) ? sq : -sq));
    const S dirs[2][2] = {{q, qa}, {qc, q}};  // (α, β) of the two roots α/β = q/A and α/β = C/q
    for (int r = 0; r < 2; ++r) {
      V3 L = dirs[r][0] * u + dirs[r][1] * w;
      const S m = L.dot(Msum * L);
      if (!(m > S(0))) continue;
      L *= sm::sqrt(asum / m);
      if (L.x() < S(0) && L.y() < S(0) && L.z() < S(0)) L = -L;
      if (!(L.x() > S(0) && L.y() > S(0) && L.z() > S(0))) continue;  // a point behind the camera
      // Gauss–Newton on the three sides: r = (ΛᵀM₀₁Λ − a₀₁, ΛᵀM₀₂Λ − a₀₂, ΛᵀM₁₂Λ − a₁₂).
      for (int it = 0; it < 5; ++it) {
        const V3 res(L.dot(M01 * L) - a01, L.dot(M02 * L) - a02, L.dot(M12 * L) - a12);
        M3 J;
        J.row(0) = S(2) * (M01 * L).transpose();
        J.row(1) = S(2) * (M02 * L).transpose();
        J.row(2) = S(2) * (M12 * L).transpose();
        const S dj = J.determinant();
        if (!(sm::abs(dj) > S(0))) break;
        const V3 step = detail::adjugate3(J) * res / dj;
        const V3 Ln = L - step;
        const V3 rn(Ln.dot(M01 * Ln) - a01, Ln.dot(M02 * Ln) - a02, Ln.dot(M12 * Ln) - a12);
        if (!(rn.squaredNorm() < res.squaredNorm())) break;
        L = Ln;
      }
      bool dup = false;
      for (int k = 0; k < nl; ++k) dup = dup || (lambdas[k] - L).squaredNorm() <= S(1e-18) * L.squaredNorm();
      if (!dup && nl < 4) lambdas[nl++] = L;
    }
  }
  int n = 0;
  for (int k = 0; k < nl; ++k) {
    const V3 P[3] = {lambdas[k].x() * f[0], lambdas[k].y() * f[1], lambdas[k].z() * f[2]};
    M3 Fc;
    if (!detail::triangle_frame(P, &Fc)) continue;
    R[n] = Fc * Fw.transpose();
    t[n] = (P[0] + P[1] + P[2]) / S(3) - R[n] * ((X[0] + X[1] + X[2]) / S(3));
    if (sm::all_finite(R[n]) && sm::all_finite(t[n])) ++n;
  }
  return n;
}
}  // namespace detail

/// Up to four poses T_CW = (R[k], t[k]). Float input is solved in double: near a double line of the pencil (two
/// poses about to merge) the degenerate member's smaller eigenvalue falls to float's rounding of the larger.
template <class S>
RAYSLAM_HD inline int p3p(const Eigen::Matrix<S, 3, 1>* f, const Eigen::Matrix<S, 3, 1>* X, Eigen::Matrix<S, 3, 3>* R,
                          Eigen::Matrix<S, 3, 1>* t) {
  if constexpr (std::is_same<S, double>::value) {
    return detail::p3p_impl(f, X, R, t);
  } else {
    const Eigen::Vector3d fd[3] = {f[0].template cast<double>(), f[1].template cast<double>(),
                                   f[2].template cast<double>()};
    const Eigen::Vector3d Xd[3] = {X[0].template cast<double>(), X[1].template cast<double>(),
                                   X[2].template cast<double>()};
    Eigen::Matrix3d Rd[4];
    Eigen::Vector3d td[4];
    const int n = detail::p3p_impl(fd, Xd, Rd, td);
    for (int k = 0; k < n; ++k) R[k] = Rd[k].template cast<S>(), t[k] = td[k].template cast<S>();
    return n;
  }
}

}  // namespace geometry
}  // namespace rayslam
