#pragma once
/// \file homography.hpp
/// The homography x₂ ∝ H·x₁ of points on a plane (or of any scene under pure rotation) seen in two views, on pixels
/// or on unit bearings (f₂ ∝ H·f₁: any central camera, the calibrated homography), and its decomposition into motion
/// and plane.
///  * homography_4pt: the minimal solver by projective bases: A maps the canonical basis and (1, 1, 1) onto the four
///    x₁, B onto the four x₂, H = B·A⁻¹ (Hartley & Zisserman, Multiple View Geometry, 2nd ed., §2.3). Samples with
///    three colinear points, or whose orientation no scene in front of both cameras gives (H·x₁ must be a positive
///    multiple of x₂: Chum et al.'s oriented constraint), give no model.
///  * homography_dlt: the non-minimal fit on n ≥ 4 points, the DLT in Hartley's normalised coordinates (H&Z Alg. 4.2);
///    on bearings the rows say H·f₁ ⟂ the tangent plane of f₂.
///  * homography_transfer_errors2: the squared transfer errors both ways (pixels, or bearings on their tangent planes).
///  * decompose_homography: for calibrated points, H ∝ R + t·nᵀ with X₂ = R·X₁ + t·d, n the plane's unit normal and
///    nᵀ·X₁ = d its distance in camera 1 (t here is the translation over d); the eight (R, t, n) of Faugeras &
///    Lustman's SVD construction (IJPRAI 1988), of which cheirality keeps at most two (two_view_init.hpp).
/// Host-only.
#include <cmath>
#include <limits>
#include <type_traits>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>

#include "rayslam/core/error.hpp"
#include "rayslam/core/status.hpp"
#include "rayslam/geometry/fundamental.hpp"
#include "rayslam/geometry/ransac.hpp"

namespace rayslam {
namespace geometry {

/// A homography and its inverse (the backward transfer error needs it per point).
struct HomographyModel {
  Eigen::Matrix3d H = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d H_inv = Eigen::Matrix3d::Identity();
};

namespace detail {

/// The matrix with columns λᵢ·pᵢ (i = 1..3, (p₁ p₂ p₃)·λ = p₄) for homogeneous points pᵢ, mapping eᵢ → λᵢ·pᵢ and
/// (1,1,1) → p₄; false when three of the four are colinear (coplanar rays).
inline bool projective_basis(const Eigen::Vector3d* p, Eigen::Matrix3d* A, Eigen::Vector3d* lambda) {
  Eigen::Matrix3d P;
  P << p[0], p[1], p[2];
  const double det = P.determinant();
  if (!std::isfinite(det) || !(std::abs(det) > 1e-10 * p[0].norm() * p[1].norm() * p[2].norm())) return false;
  const Eigen::Vector3d l = P.inverse() * p[3];
  if (!l.allFinite() || !(l.cwiseAbs().minCoeff() > 1e-10 * l.norm())) return false;
  *A = P * l.asDiagonal();
  *lambda = l;
  return true;
}

/// H from four homogeneous correspondences by projective bases: H·aᵢ = (lbᵢ/laᵢ)·bᵢ (i ≤ 3) and H·a₄ = b₄, so every
/// multiple must be positive for a scene in front of both cameras.
inline bool homography_4pt_homogeneous(const Eigen::Vector3d* a, const Eigen::Vector3d* b, Eigen::Matrix3d* H) {
  Eigen::Matrix3d A, B;
  Eigen::Vector3d la, lb;
  if (!projective_basis(a, &A, &la) || !projective_basis(b, &B, &lb)) return false;
  for (int i = 0; i < 3; ++i)
    if (!(lb[i] / la[i] > 0)) return false;
  *H = B * A.inverse();
  return H->allFinite();
}

/// The DLT on homogeneous correspondences: H·aₖ ∥ bₖ ⇔ H·aₖ ⟂ the two directions orthogonal to bₖ (rows wᵀ ⊗ aᵀ).
inline Status homography_dlt_homogeneous(const Eigen::Vector3d* a, const Eigen::Vector3d* b, int n, Eigen::Matrix3d* H) {
  Eigen::Matrix<double, 9, 9> AtA = Eigen::Matrix<double, 9, 9>::Zero();
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector3d bu = b[k].normalized();
    const Eigen::Vector3d t1 = bu.unitOrthogonal(), t2 = bu.cross(t1);
    Eigen::Matrix<double, 2, 9> r;
    r << t1.x() * a[k].transpose(), t1.y() * a[k].transpose(), t1.z() * a[k].transpose(),
        t2.x() * a[k].transpose(), t2.y() * a[k].transpose(), t2.z() * a[k].transpose();
    AtA.noalias() += r.transpose() * r;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 9, 9>> es(AtA);
  if (es.info() != Eigen::Success) return Status::degenerate;
  // A second null direction: colinear points (or fewer than four distinct ones) do not fix H.
  if (!(es.eigenvalues()[1] > 1e-12 * es.eigenvalues()[8])) return Status::degenerate;
  Eigen::Matrix3d M = unvec3(es.eigenvectors().col(0));
  // Orient by the majority of the points (one near the horizon must not flip it).
  int positive = 0;
  for (int k = 0; k < n; ++k) positive += (M * a[k]).dot(b[k]) > 0;
  if (2 * positive < n) M = -M;
  *H = M;
  return M.allFinite() && std::abs(M.determinant()) > 0 ? Status::ok : Status::degenerate;
}

inline Eigen::Matrix3d unit_frobenius(const Eigen::Matrix3d& M) { return M / M.norm(); }

}  // namespace detail

/// The homography (‖H‖ = 1) through four pixel correspondences; false for a degenerate or non-orientable sample.
inline bool homography_4pt(const Eigen::Vector2d* x1, const Eigen::Vector2d* x2, Eigen::Matrix3d* H) {
  // In Hartley's normalised coordinates: pixel-sized coordinates would make the bases' conditioning ~ 1e6.
  Eigen::Matrix3d T1, T2;
  if (!detail::hartley_normalisation(x1, 4, &T1) || !detail::hartley_normalisation(x2, 4, &T2)) return false;
  Eigen::Vector3d a[4], b[4];
  for (int k = 0; k < 4; ++k) a[k] = (T1 * x1[k].homogeneous()), b[k] = (T2 * x2[k].homogeneous());
  Eigen::Matrix3d M;
  if (!detail::homography_4pt_homogeneous(a, b, &M)) return false;
  M = T2.inverse() * M * T1;
  if (!(M.norm() > 0) || !M.allFinite()) return false;
  *H = detail::unit_frobenius(M);
  return true;
}

/// The homography (‖H‖ = 1) through four bearing correspondences (f₂ ∝ H·f₁ with a positive factor: any central
/// camera, rays beyond 90° included); false for a degenerate or non-orientable sample.
inline bool homography_4pt(const Eigen::Vector3d* f1, const Eigen::Vector3d* f2, Eigen::Matrix3d* H) {
  Eigen::Matrix3d M;
  if (!detail::homography_4pt_homogeneous(f1, f2, &M) || !(M.norm() > 0)) return false;
  *H = detail::unit_frobenius(M);
  return true;
}

/// H (‖H‖ = 1) from n ≥ 4 pixel correspondences by the normalised DLT.
inline Status homography_dlt(const Eigen::Vector2d* x1, const Eigen::Vector2d* x2, int n, Eigen::Matrix3d* H) {
  if (n < 4) return Status::too_few_matches;
  for (int k = 0; k < n; ++k)
    if (!x1[k].allFinite() || !x2[k].allFinite()) return Status::invalid_input;
  Eigen::Matrix3d T1, T2;
  if (!detail::hartley_normalisation(x1, n, &T1) || !detail::hartley_normalisation(x2, n, &T2))
    return Status::degenerate;
  std::vector<Eigen::Vector3d> a(static_cast<std::size_t>(n)), b(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) a[std::size_t(k)] = T1 * x1[k].homogeneous(), b[std::size_t(k)] = T2 * x2[k].homogeneous();
  Eigen::Matrix3d M;
  const Status s = detail::homography_dlt_homogeneous(a.data(), b.data(), n, &M);
  if (s != Status::ok) return s;
  M = T2.inverse() * M * T1;
  if (!(M.norm() > 0) || !M.allFinite()) return Status::degenerate;
  *H = detail::unit_frobenius(M);
  return Status::ok;
}

/// H (‖H‖ = 1) from n ≥ 4 bearing correspondences by the DLT on the rays (unit bearings need no normalisation).
inline Status homography_dlt(const Eigen::Vector3d* f1, const Eigen::Vector3d* f2, int n, Eigen::Matrix3d* H) {
  if (n < 4) return Status::too_few_matches;
  for (int k = 0; k < n; ++k)
    if (!f1[k].allFinite() || !f2[k].allFinite() || !(f1[k].norm() > 0) || !(f2[k].norm() > 0))
      return Status::invalid_input;
  Eigen::Matrix3d M;
  const Status s = detail::homography_dlt_homogeneous(f1, f2, n, &M);
  if (s == Status::ok) *H = detail::unit_frobenius(M);
  return s;
}

/// Squared transfer errors forward, ‖x₂ − π(H·x₁)‖², and backward, ‖x₁ − π(H⁻¹·x₂)‖², in pixels²; +∞ where a point
/// maps to or behind the line at infinity (no scene in front of both cameras gives that).
inline void homography_transfer_errors2(const HomographyModel& m, const Eigen::Vector2d& x1, const Eigen::Vector2d& x2,
                                        double* forward, double* backward) {
  const double inf = std::numeric_limits<double>::infinity();
  const Eigen::Vector3d a = m.H * x1.homogeneous(), b = m.H_inv * x2.homogeneous();
  *forward = a.z() > 0 ? (x2 - a.head<2>() / a.z()).squaredNorm() : inf;
  *backward = b.z() > 0 ? (x1 - b.head<2>() / b.z()).squaredNorm() : inf;
  if (!std::isfinite(*forward)) *forward = inf;
  if (!std::isfinite(*backward)) *backward = inf;
}

/// The same on unit bearings, in tangent units²: H·f₁ seen from f₂'s tangent plane (tan² of the angle between them),
/// and H⁻¹·f₂ from f₁'s; +∞ where the mapped ray points away.
inline void homography_transfer_errors2(const HomographyModel& m, const Eigen::Vector3d& f1, const Eigen::Vector3d& f2,
                                        double* forward, double* backward) {
  const double inf = std::numeric_limits<double>::infinity();
  const auto tangent2 = [&](const Eigen::Vector3d& y, const Eigen::Vector3d& f) {
    const double c = y.dot(f);
    if (!(c > 0)) return inf;
    const double e = (y / c - f).squaredNorm();
    return std::isfinite(e) ? e : inf;
  };
  *forward = tangent2(m.H * f1, f2);
  *backward = tangent2(m.H_inv * f2, f1);
}

/// The model of H oriented so that H·a is a positive multiple of b for the given correspondence (a, b: pixels or
/// bearings), with its inverse.
template <class Point>
bool make_homography_model(const Eigen::Matrix3d& H, const Point& a, const Point& b, HomographyModel* m) {
  const auto hom = [](const auto& p) -> Eigen::Vector3d {
    if constexpr (std::decay_t<decltype(p)>::RowsAtCompileTime == 2) return p.homogeneous();
    else return p;
  };
  const double w = (H * hom(a)).dot(hom(b));
  if (!std::isfinite(w) || w == 0) return false;
  const Eigen::Matrix3d Ho = w > 0 ? H : Eigen::Matrix3d(-H);
  const Eigen::FullPivLU<Eigen::Matrix3d> lu(Ho);
  if (!lu.isInvertible()) return false;
  m->H = Ho;
  m->H_inv = lu.inverse();
  return m->H_inv.allFinite();
}

/// RANSAC estimator of H on pixels (Point = Eigen::Vector2d) or unit bearings (Eigen::Vector3d): 4-point samples,
/// DLT refits; the residual is the larger of the two squared transfer errors, so an inlier transfers within the
/// threshold both ways.
template <class Point = Eigen::Vector2d>
class HomographyEstimator {
  static_assert(std::is_same_v<Point, Eigen::Vector2d> || std::is_same_v<Point, Eigen::Vector3d>,
                "HomographyEstimator: points are pixels (Eigen::Vector2d) or bearings (Eigen::Vector3d)");

 public:
  using Model = HomographyModel;
  static constexpr int sample_size = 4;
  static constexpr int max_models = 1;

  HomographyEstimator(const std::vector<Point>& x1, const std::vector<Point>& x2) : x1_(x1), x2_(x2) {
    RAYSLAM_CHECK(x1.size() == x2.size(), "HomographyEstimator: " << x1.size() << " points against " << x2.size());
  }
  int num_data() const { return int(x1_.size()); }
  int fit_minimal(const int* s, Model* m) const {
    Point a[4], b[4];
    for (int k = 0; k < 4; ++k) a[k] = x1_[std::size_t(s[k])], b[k] = x2_[std::size_t(s[k])];
    Eigen::Matrix3d H;
    return homography_4pt(a, b, &H) && make_homography_model(H, a[0], b[0], m) ? 1 : 0;
  }
  bool fit_nonminimal(const int* idx, int n, Model* m) const {
    std::vector<Point> a(static_cast<std::size_t>(n)), b(static_cast<std::size_t>(n));
    for (int k = 0; k < n; ++k) a[std::size_t(k)] = x1_[std::size_t(idx[k])], b[std::size_t(k)] = x2_[std::size_t(idx[k])];
    Eigen::Matrix3d H;
    if (homography_dlt(a.data(), b.data(), n, &H) != Status::ok) return false;
    // The DLT oriented H by the majority; the model keeps that orientation (its first point agrees, or is an outlier
    // of the fit that make_homography_model must not follow).
    const Eigen::FullPivLU<Eigen::Matrix3d> lu(H);
    if (!lu.isInvertible()) return false;
    m->H = H;
    m->H_inv = lu.inverse();
    return m->H_inv.allFinite();
  }
  double squared_residual(const Model& m, int i) const {
    double f, b;
    homography_transfer_errors2(m, x1_[std::size_t(i)], x2_[std::size_t(i)], &f, &b);
    return std::max(f, b);
  }

 private:
  const std::vector<Point>& x1_;
  const std::vector<Point>& x2_;
};

/// H from correspondences with outliers — pixels (params.threshold in px) or unit bearings (tangent units, ≈ rad),
/// on each transfer error; non-finite points are outliers. Status as ransac().
template <class Point>
RansacResult<HomographyModel> estimate_homography(const std::vector<Point>& x1, const std::vector<Point>& x2,
                                                  const RansacParams& prm = {}) {
  return ransac(HomographyEstimator<Point>(x1, x2), prm);
}

/// One motion-and-plane of a calibrated homography: H ∝ R + t·nᵀ (t = translation / plane distance, ‖n‖ = 1).
struct HomographyMotion {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  Eigen::Vector3d n = Eigen::Vector3d::UnitZ();
};

/// The eight (R, t, n) of a calibrated homography (four rotations, each with ±(t, n)); one (R, t = 0) when H is a
/// rotation up to scale (no translation: n is then undetermined); 0 for a singular or non-finite H.
inline int decompose_homography(const Eigen::Matrix3d& H, HomographyMotion* out) {
  if (!H.allFinite()) return 0;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d sv = svd.singularValues();
  if (!(sv[2] > 1e-12 * sv[0])) return 0;
  const Eigen::Matrix3d U = svd.matrixU(), V = svd.matrixV();
  const double s = U.determinant() * V.determinant();
  const Eigen::Matrix3d Hn = H / sv[1];
  const double d1 = sv[0] / sv[1], d3 = sv[2] / sv[1];
  if (d1 - d3 < 1e-9) {  // a rotation up to scale
    out[0].R = s * U * V.transpose();
    if (out[0].R.determinant() < 0) out[0].R = -out[0].R;
    out[0].t.setZero();
    out[0].n = Eigen::Vector3d::UnitZ();
    return 1;
  }
  // Λ = diag(d₁, 1, d₃) = d'·R' + t'·n'ᵀ with d' = ±1, the normal n' = (x₁, 0, x₃) in V's frame and R' a rotation
  // about the second axis (Faugeras & Lustman, eqs. 12-20); then R = U·R'·Vᵀ up to the sign det U·det V.
  const double a1 = std::sqrt(std::max(0.0, (d1 * d1 - 1) / (d1 * d1 - d3 * d3)));
  const double a3 = std::sqrt(std::max(0.0, (1 - d3 * d3) / (d1 * d1 - d3 * d3)));
  const double root = std::sqrt(std::max(0.0, (d1 * d1 - 1) * (1 - d3 * d3)));
  int k = 0;
  for (int positive = 1; positive >= 0; --positive)
    for (int e1 = -1; e1 <= 1; e1 += 2)
      for (int e3 = -1; e3 <= 1; e3 += 2) {
        const double x1 = e1 * a1, x3 = e3 * a3;
        Eigen::Matrix3d Rp;
        if (positive) {
          const double st = e1 * e3 * root / (d1 + d3), ct = (1 + d1 * d3) / (d1 + d3);
          Rp << ct, 0, -st, 0, 1, 0, st, 0, ct;
        } else {
          const double st = e1 * e3 * root / (d1 - d3), ct = (d1 * d3 - 1) / (d1 - d3);
          Rp << ct, 0, st, 0, -1, 0, st, 0, -ct;
        }
        HomographyMotion m;
        m.R = U * Rp * V.transpose();
        if (m.R.determinant() < 0) m.R = -m.R;
        m.n = V * Eigen::Vector3d(x1, 0, x3);
        // H is known up to sign: t from the sign σ with σ·Hn = R + t·nᵀ (then (σ·Hn − R)·n = t, n unit).
        double best = std::numeric_limits<double>::infinity();
        for (int sigma = -1; sigma <= 1; sigma += 2) {
          const Eigen::Vector3d t = (sigma * Hn - m.R) * m.n;
          const double r = (sigma * Hn - m.R - t * m.n.transpose()).norm();
          if (r < best) best = r, m.t = t;
        }
        out[k++] = m;
      }
  return k;
}

}  // namespace geometry
}  // namespace rayslam
