#pragma once
/// \file fundamental.hpp
/// The fundamental matrix of two uncalibrated views from pixel correspondences: x₂ᵀ·F·x₁ = 0 (x homogeneous pixels).
///  * fundamental_7pt: the minimal solver. The seven epipolar rows leave a pencil F = F₂ + a·(F₁ − F₂); det F = 0 is a
///    cubic in a with up to three real roots (Hartley & Zisserman, Multiple View Geometry, 2nd ed., §11.1.2).
///  * fundamental_8pt: the non-minimal fit on n ≥ 8 pixels, in Hartley's normalised coordinates (centroid at the
///    origin, mean distance √2; H&Z Alg. 11.1), rank 2 enforced by zeroing the smallest singular value.
///  * fundamental_sampson_error2: the first-order geometric error in squared pixels (H&Z eq. 11.9).
///  * FundamentalEstimator / estimate_fundamental: RANSAC over the 7-point samples with 8-point refits.
/// The same functions serve calibrated points on the plane z = 1, where F is the essential matrix up to its
/// singular values (two_view_init.hpp). Host-only.
#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>

#include "rayslam/core/error.hpp"
#include "rayslam/core/status.hpp"
#include "rayslam/geometry/polynomial.hpp"
#include "rayslam/geometry/ransac.hpp"

namespace rayslam {
namespace geometry {

namespace detail {

/// Hartley's normalisation of n 2D points: T·x has its centroid at the origin and mean distance √2 from it. False for
/// non-finite points or points that all coincide.
inline bool hartley_normalisation(const Eigen::Vector2d* x, int n, Eigen::Matrix3d* T) {
  Eigen::Vector2d c = Eigen::Vector2d::Zero();
  for (int k = 0; k < n; ++k) c += x[k];
  c /= double(n);
  double d = 0;
  for (int k = 0; k < n; ++k) d += (x[k] - c).norm();
  d /= double(n);
  if (!c.allFinite() || !std::isfinite(d) || !(d > 1e-12 * (1 + c.norm()))) return false;
  const double s = std::sqrt(2.0) / d;
  *T << s, 0, -s * c.x(), 0, s, -s * c.y(), 0, 0, 1;
  return true;
}

inline Eigen::Vector2d apply_affine(const Eigen::Matrix3d& T, const Eigen::Vector2d& x) {
  return T.topLeftCorner<2, 2>() * x + T.topRightCorner<2, 1>();
}

/// The epipolar row r with r·vec(F) = x₂ᵀ·F·x₁ (vec row-major).
inline Eigen::Matrix<double, 1, 9> fundamental_row(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  Eigen::Matrix<double, 1, 9> r;
  r << b.x() * a.x(), b.x() * a.y(), b.x(), b.y() * a.x(), b.y() * a.y(), b.y(), a.x(), a.y(), 1;
  return r;
}

inline Eigen::Matrix3d unvec3(const Eigen::Matrix<double, 9, 1>& v) {
  Eigen::Matrix3d M;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) M(i, j) = v[3 * i + j];
  return M;
}

}  // namespace detail

/// The 0–3 fundamental matrices (‖F‖ = 1) through seven correspondences x₁[k] ↔ x₂[k]; 0 for a degenerate sample
/// (coincident points, or a pencil that does not fix F).
inline int fundamental_7pt(const Eigen::Vector2d* x1, const Eigen::Vector2d* x2, Eigen::Matrix3d* F) {
  Eigen::Matrix3d T1, T2;
  if (!detail::hartley_normalisation(x1, 7, &T1) || !detail::hartley_normalisation(x2, 7, &T2)) return 0;
  Eigen::Matrix<double, 9, 9> AtA = Eigen::Matrix<double, 9, 9>::Zero();
  for (int k = 0; k < 7; ++k) {
    const Eigen::Matrix<double, 1, 9> r =
        detail::fundamental_row(detail::apply_affine(T1, x1[k]), detail::apply_affine(T2, x2[k]));
    AtA.noalias() += r.transpose() * r;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 9, 9>> es(AtA);
  if (es.info() != Eigen::Success) return 0;
  // A third null direction: the seven rows are dependent and the pencil does not fix F.
  if (!(es.eigenvalues()[2] > 1e-14 * es.eigenvalues()[8])) return 0;
  const Eigen::Matrix3d F1 = detail::unvec3(es.eigenvectors().col(0)), F2 = detail::unvec3(es.eigenvectors().col(1));
  const Eigen::Matrix3d D = F1 - F2;
  // p(a) = det(F₂ + a·D) = c₃a³ + c₂a² + c₁a + c₀, from its values at a = 0, ±1, 2.
  const double p0 = F2.determinant(), p1 = (F2 + D).determinant(), pm = (F2 - D).determinant(),
               p2 = (F2 + 2 * D).determinant();
  const double c0 = p0, c2 = (p1 + pm) / 2 - p0, odd = (p1 - pm) / 2;
  const double c3 = (p2 - c0 - 4 * c2 - 2 * odd) / 6, c1 = odd - c3;
  double roots[3];
  int nr;
  const double scale = std::max({std::abs(c0), std::abs(c1), std::abs(c2), std::abs(c3)});
  if (!(scale > 0)) return 0;
  if (std::abs(c3) > 1e-10 * scale) {
    nr = solve_cubic(c2 / c3, c1 / c3, c0 / c3, roots);
  } else {
    nr = solve_quadratic(c2, c1, c0, roots);
  }
  int n = 0;
  for (int k = 0; k < nr; ++k) {
    const Eigen::Matrix3d Fn = F2 + roots[k] * D;
    Eigen::Matrix3d Fk = T2.transpose() * Fn * T1;
    const double nrm = Fk.norm();
    if (!(nrm > 0) || !Fk.allFinite()) continue;
    F[n++] = Fk / nrm;
  }
  return n;
}

/// F (‖F‖ = 1, rank 2) from n ≥ 8 correspondences by the normalised eight-point algorithm.
inline Status fundamental_8pt(const Eigen::Vector2d* x1, const Eigen::Vector2d* x2, int n, Eigen::Matrix3d* F) {
  if (n < 8) return Status::too_few_matches;
  for (int k = 0; k < n; ++k)
    if (!x1[k].allFinite() || !x2[k].allFinite()) return Status::invalid_input;
  Eigen::Matrix3d T1, T2;
  if (!detail::hartley_normalisation(x1, n, &T1) || !detail::hartley_normalisation(x2, n, &T2))
    return Status::degenerate;
  Eigen::Matrix<double, 9, 9> AtA = Eigen::Matrix<double, 9, 9>::Zero();
  for (int k = 0; k < n; ++k) {
    const Eigen::Matrix<double, 1, 9> r =
        detail::fundamental_row(detail::apply_affine(T1, x1[k]), detail::apply_affine(T2, x2[k]));
    AtA.noalias() += r.transpose() * r;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 9, 9>> es(AtA);
  if (es.info() != Eigen::Success) return Status::degenerate;
  // A second null direction: the correspondences do not fix F (e.g. every point on one plane).
  if (!(es.eigenvalues()[1] > 1e-12 * es.eigenvalues()[8])) return Status::degenerate;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(detail::unvec3(es.eigenvectors().col(0)),
                                              Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d s(svd.singularValues()[0], svd.singularValues()[1], 0);
  const Eigen::Matrix3d Fk = T2.transpose() * svd.matrixU() * s.asDiagonal() * svd.matrixV().transpose() * T1;
  const double nrm = Fk.norm();
  if (!(nrm > 0) || !Fk.allFinite()) return Status::degenerate;
  *F = Fk / nrm;
  return Status::ok;
}

/// Squared Sampson error of x₂ᵀ·F·x₁ = 0, in the points' units squared (pixels²).
inline double fundamental_sampson_error2(const Eigen::Matrix3d& F, const Eigen::Vector2d& x1, const Eigen::Vector2d& x2) {
  const Eigen::Vector3d Fx1 = F * x1.homogeneous(), Ftx2 = F.transpose() * x2.homogeneous();
  const double e = x2.homogeneous().dot(Fx1);
  const double g = Fx1.head<2>().squaredNorm() + Ftx2.head<2>().squaredNorm();
  if (!(g > 0)) return e == 0 ? 0.0 : std::numeric_limits<double>::infinity();
  return e * e / g;
}

/// RANSAC estimator of F on pixel correspondences (7-point samples, eight-point refits, Sampson residual in pixels).
class FundamentalEstimator {
 public:
  using Model = Eigen::Matrix3d;
  static constexpr int sample_size = 7;
  static constexpr int max_models = 3;

  FundamentalEstimator(const std::vector<Eigen::Vector2d>& x1, const std::vector<Eigen::Vector2d>& x2) : x1_(x1), x2_(x2) {
    RAYSLAM_CHECK(x1.size() == x2.size(), "FundamentalEstimator: " << x1.size() << " points against " << x2.size());
  }
  int num_data() const { return int(x1_.size()); }
  int fit_minimal(const int* s, Model* F) const {
    Eigen::Vector2d a[7], b[7];
    for (int k = 0; k < 7; ++k) a[k] = x1_[std::size_t(s[k])], b[k] = x2_[std::size_t(s[k])];
    return fundamental_7pt(a, b, F);
  }
  bool fit_nonminimal(const int* idx, int n, Model* F) const {
    if (n < 8) return false;
    std::vector<Eigen::Vector2d> a(static_cast<std::size_t>(n)), b(static_cast<std::size_t>(n));
    for (int k = 0; k < n; ++k) a[std::size_t(k)] = x1_[std::size_t(idx[k])], b[std::size_t(k)] = x2_[std::size_t(idx[k])];
    return fundamental_8pt(a.data(), b.data(), n, F) == Status::ok;
  }
  double squared_residual(const Model& F, int i) const {
    const double r2 = fundamental_sampson_error2(F, x1_[std::size_t(i)], x2_[std::size_t(i)]);
    return std::isfinite(r2) ? r2 : std::numeric_limits<double>::infinity();
  }

 private:
  const std::vector<Eigen::Vector2d>& x1_;
  const std::vector<Eigen::Vector2d>& x2_;
};

/// F from pixel correspondences with outliers (params.threshold in pixels, on the Sampson error); non-finite pixels
/// are outliers. Status as ransac().
inline RansacResult<Eigen::Matrix3d> estimate_fundamental(const std::vector<Eigen::Vector2d>& x1,
                                                          const std::vector<Eigen::Vector2d>& x2,
                                                          const RansacParams& prm = {}) {
  return ransac(FundamentalEstimator(x1, x2), prm);
}

}  // namespace geometry
}  // namespace rayslam
