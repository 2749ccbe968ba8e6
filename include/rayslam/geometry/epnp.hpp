#pragma once
/// \file epnp.hpp
/// The non-minimal absolute pose, EPnP (Lepetit, Moreno-Noguer & Fua, IJCV 2009) on unit bearings, so any central
/// camera works: the world points are written in barycentric coordinates α_ij of control points c_j (the centroid and
/// the principal axes scaled by their spread — four of them, or three for a planar set), and each bearing f_i asks
/// its camera-frame point Σ_j α_ij·c_j^C to lie on its ray: two rows u_iᵀ·(Σ_j α_ij·c_j^C) = 0 with u_i ⟂ f_i. The
/// camera-frame control points lie in the span of the smallest right singular vectors of those rows; for N = 1, 2, 3
/// of them the combination's weights β come from the control points' distances (linearised, Eq. 13–15 of the paper)
/// and are polished by Gauss–Newton on those distances, each candidate giving a pose through Umeyama's rigid fit of
/// the world points onto their camera-frame positions. The candidate with the smallest bearing error wins.
/// Host-only (dense eigen-decompositions); n ≥ 4 points (≥ 6 advised when not planar).
/// Status: ok; too_few_matches (n < 4); invalid_input (non-finite input); degenerate (coincident or colinear points,
/// no candidate in front of the camera).
#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>

#include "rayslam/core/status.hpp"
#include "rayslam/geometry/triangulation.hpp"
#include "rayslam/geometry/umeyama.hpp"
#include "rayslam/lie/se3.hpp"

namespace rayslam {
namespace geometry {

namespace detail {

/// The squared tangent-plane error of bearing f against camera-frame point P: ‖P/(f·P) − f‖² (≈ tan² of their
/// angle); +∞ when P is not in front along f.
inline double bearing_error2(const Eigen::Vector3d& f, const Eigen::Vector3d& P) {
  const double z = f.dot(P);
  if (!(z > 0)) return std::numeric_limits<double>::infinity();
  return (P / z - f).squaredNorm();
}

}  // namespace detail

/// T_CW (world to camera) from n ≥ 4 unit bearings f (camera frame) and world points X.
inline Status epnp(const Eigen::Vector3d* f, const Eigen::Vector3d* X, int n, lie::SE3d* T_CW) {
  using Eigen::MatrixXd;
  using Eigen::Vector3d;
  using Eigen::VectorXd;
  if (n < 4) return Status::too_few_matches;
  Vector3d c0 = Vector3d::Zero();
  for (int i = 0; i < n; ++i) {
    if (!f[i].allFinite() || !X[i].allFinite() || !(f[i].norm() > 0)) return Status::invalid_input;
    c0 += X[i];
  }
  c0 /= n;
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (int i = 0; i < n; ++i) C += (X[i] - c0) * (X[i] - c0).transpose();
  C /= n;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> pca(C);
  const Vector3d l = pca.eigenvalues();  // ascending
  if (!(l[2] > 1e-24 * (1 + c0.squaredNorm())) || !(l[1] > 1e-12 * l[2])) return Status::degenerate;
  const bool planar = !(l[0] > 1e-12 * l[2]);
  const int m = planar ? 3 : 4;  // control points
  Vector3d cw[4];
  cw[0] = c0;
  for (int j = 1; j < m; ++j) cw[j] = c0 + std::sqrt(l[3 - j]) * pca.eigenvectors().col(3 - j);
  // Barycentric coordinates: α_i0 = 1 − Σ_j α_ij, α_ij = (X_i − c0)·v_j/√l_j.
  MatrixXd alpha(n, m);
  for (int i = 0; i < n; ++i) {
    double s = 0;
    for (int j = 1; j < m; ++j) {
      alpha(i, j) = (X[i] - c0).dot(pca.eigenvectors().col(3 - j)) / std::sqrt(l[3 - j]);
      s += alpha(i, j);
    }
    alpha(i, 0) = 1 - s;
  }
  std::vector<Vector3d> fu(static_cast<std::size_t>(n));
  MatrixXd MtM = MatrixXd::Zero(3 * m, 3 * m);
  {
    Eigen::VectorXd row(3 * m);
    for (int i = 0; i < n; ++i) {
      fu[std::size_t(i)] = f[i].normalized();
      Vector3d u, w;
      detail::tangent_basis(fu[std::size_t(i)], &u, &w);
      for (const Vector3d* q : {&u, &w}) {
        for (int j = 0; j < m; ++j) row.segment<3>(3 * j) = alpha(i, j) * *q;
        MtM.noalias() += row * row.transpose();
      }
    }
  }
  const Eigen::SelfAdjointEigenSolver<MatrixXd> es(MtM);
  const MatrixXd& V = es.eigenvectors();  // ascending eigenvalues: the null space first
  // Control-point pairs and their world distances.
  int pairs[6][2], np = 0;
  for (int a = 0; a < m; ++a)
    for (int b = a + 1; b < m; ++b) pairs[np][0] = a, pairs[np][1] = b, ++np;
  VectorXd rho(np);
  for (int k = 0; k < np; ++k) rho[k] = (cw[pairs[k][0]] - cw[pairs[k][1]]).squaredNorm();
  const int nmax = planar ? 3 : 4;
  // d[k][p]: the difference of pair p's control points in null vector k.
  auto diff = [&](int k, int p) -> Vector3d {
    return V.col(k).segment<3>(3 * pairs[p][0]) - V.col(k).segment<3>(3 * pairs[p][1]);
  };
  std::vector<Vector3d> dd(static_cast<std::size_t>(nmax * np));
  for (int k = 0; k < nmax; ++k)
    for (int p = 0; p < np; ++p) dd[std::size_t(k * np + p)] = diff(k, p);
  auto dk = [&](int k, int p) -> const Vector3d& { return dd[std::size_t(k * np + p)]; };
  // Gauss–Newton on the distances: r_p(β) = ‖Σ_k β_k·d_kp‖² − ρ_p.
  auto refine_beta = [&](VectorXd& beta) {
    const int nb = int(beta.size());
    for (int it = 0; it < 10; ++it) {
      MatrixXd J(np, nb);
      VectorXd r(np);
      for (int p = 0; p < np; ++p) {
        Vector3d s = Vector3d::Zero();
        for (int k = 0; k < nb; ++k) s += beta[k] * dk(k, p);
        r[p] = s.squaredNorm() - rho[p];
        for (int k = 0; k < nb; ++k) J(p, k) = 2 * s.dot(dk(k, p));
      }
      const VectorXd step = J.colPivHouseholderQr().solve(r);
      if (!step.allFinite()) break;
      beta -= step;
      if (step.squaredNorm() <= 1e-28 * beta.squaredNorm()) break;
    }
  };
  double best_err = std::numeric_limits<double>::infinity();
  lie::SE3d best;
  std::vector<Vector3d> Pc(static_cast<std::size_t>(n));
  auto evaluate = [&](const VectorXd& beta) {
    Vector3d cc[4];
    for (int j = 0; j < m; ++j) {
      cc[j].setZero();
      for (int k = 0; k < int(beta.size()); ++k) cc[j] += beta[k] * V.col(k).segment<3>(3 * j);
    }
    double front = 0;
    for (int i = 0; i < n; ++i) {
      Pc[std::size_t(i)].setZero();
      for (int j = 0; j < m; ++j) Pc[std::size_t(i)] += alpha(i, j) * cc[j];
      front += fu[std::size_t(i)].dot(Pc[std::size_t(i)]);
    }
    if (front < 0)
      for (auto& p : Pc) p = -p;  // the sign the distances leave open: in front of the camera
    lie::Sim3d S;
    if (umeyama(X, Pc.data(), n, false, &S) != Status::ok) return;
    const lie::SE3d T(S.so3(), S.translation());
    double err = 0;
    for (int i = 0; i < n; ++i) err += detail::bearing_error2(fu[std::size_t(i)], T.act(X[i]));
    if (err < best_err) best_err = err, best = T;
  };
  // N = 1: β² = Σ ρ_p·‖d_p‖² / Σ ‖d_p‖⁴.
  {
    double num = 0, den = 0;
    for (int p = 0; p < np; ++p) num += rho[p] * dk(0, p).squaredNorm(), den += dk(0, p).squaredNorm() * dk(0, p).squaredNorm();
    if (den > 0) {
      VectorXd beta = VectorXd::Zero(nmax);
      beta[0] = std::sqrt(num / den);
      refine_beta(beta);
      evaluate(beta);
    }
  }
  // N = 2, 3: the products β_k·β_l as unknowns of a linear system, then the β from them.
  for (int N = 2; N <= (planar ? 2 : 3); ++N) {
    const int nu = N * (N + 1) / 2;
    MatrixXd L(np, nu);
    for (int p = 0; p < np; ++p) {
      int c = 0;
      for (int k = 0; k < N; ++k)
        for (int q = k; q < N; ++q) L(p, c++) = (k == q ? 1.0 : 2.0) * dk(k, p).dot(dk(q, p));
    }
    const VectorXd b = L.colPivHouseholderQr().solve(rho);
    if (!b.allFinite()) continue;
    // β_0 = √|β₀₀| > 0 and β_q = sign(β₀q)·√|β_qq| (the overall sign is settled by cheirality).
    const auto idx = [N](int k, int q) { return k * N - k * (k - 1) / 2 + (q - k); };
    VectorXd beta = VectorXd::Zero(nmax);
    beta[0] = std::sqrt(std::abs(b[idx(0, 0)]));
    for (int q = 1; q < N; ++q) beta[q] = (b[idx(0, q)] < 0 ? -1.0 : 1.0) * std::sqrt(std::abs(b[idx(q, q)]));
    refine_beta(beta);
    evaluate(beta);
  }
  if (!std::isfinite(best_err)) return Status::degenerate;
  *T_CW = best;
  return Status::ok;
}

}  // namespace geometry
}  // namespace rayslam
