#pragma once
/// \file triangulation.hpp
/// Triangulation of a landmark from bearings, every function device-callable and in float or double. Cameras are
/// given by their poses T_WC (camera to world; the centre is T_WC's translation) and observations by unit bearings in
/// the camera frame (camera::*::unproject), so every camera model works.
///  * triangulate_midpoint: two views, the midpoint of the shortest segment between the rays;
///  * optimal_correction / triangulate_optimal: two views, Lindstrom's optimal correction ("Triangulation made
///    easy", CVPR 2010, niter2) of normalised image points to the nearest pair on the epipolar constraint
///    x2ᵀ·E·x1 = 0 (E = [t]×R for X2 = R·X1 + t), then the exact intersection of the corrected rays;
///  * triangulate_dlt: N views, the linear least-squares point of the bearing constraints Q_i·(R_CW,i·X + t_CW,i) = 0
///    (Q_i: the two directions orthogonal to bearing i), solved through the 3×3 normal equations;
///  * triangulate_rectified: a rectified stereo pair from the disparity, Z = fx·B/d.
/// Every one returns a Status with the point: ok; invalid_input (non-finite input); degenerate (zero baseline,
/// fewer than two views, an ill-conditioned system); low_parallax (the largest angle between two rays at the point
/// below min_parallax, or the disparity below min_disparity); behind_camera (a view sees the point behind it). A
/// point with a non-ok status is still returned where one was computed (NaN where none could be).
/// refine.hpp refines a point on the reprojection error.
#include <Eigen/Core>

#include "rayslam/camera/pinhole.hpp"
#include "rayslam/core/hd.hpp"
#include "rayslam/core/scalar.hpp"
#include "rayslam/core/status.hpp"
#include "rayslam/lie/se3.hpp"

namespace rayslam {
namespace geometry {

template <class S>
struct TriangulationParams {
  S min_parallax = S(0.5 * 3.141592653589793 / 180);  ///< rad: the largest angle between two rays at the point
  S max_condition = S(1e10);                          ///< DLT: largest ratio of the normal matrix's eigenvalues
  S min_disparity = S(1e-3);                          ///< rectified stereo, px
};

template <class S>
struct Triangulated {
  Eigen::Matrix<S, 3, 1> X = Eigen::Matrix<S, 3, 1>::Constant(sm::quiet_nan<S>());
  Status status = Status::invalid_input;
  S parallax = S(0);  ///< rad (rectified stereo: 0)
};

namespace detail {

/// The angle between two directions, robust for small and large angles.
template <class S>
RAYSLAM_HD inline S angle_between(const Eigen::Matrix<S, 3, 1>& a, const Eigen::Matrix<S, 3, 1>& b) {
  return sm::atan2(a.cross(b).norm(), a.dot(b));
}

/// Two unit directions orthogonal to the unit vector f and to each other (f, u, w right-handed).
template <class S>
RAYSLAM_HD inline void tangent_basis(const Eigen::Matrix<S, 3, 1>& f, Eigen::Matrix<S, 3, 1>* u,
                                     Eigen::Matrix<S, 3, 1>* w) {
  using V3 = Eigen::Matrix<S, 3, 1>;
  const V3 a = sm::abs(f.x()) < S(0.9) ? V3(V3::UnitX()) : V3(V3::UnitY());
  *u = (a - f * f.dot(a)).normalized();
  *w = f.cross(*u);
}

/// The eigenvalues of a symmetric 3×3 matrix, ascending (closed form, Smith 1961).
template <class S>
RAYSLAM_HD inline Eigen::Matrix<S, 3, 1> symmetric_eigenvalues(const Eigen::Matrix<S, 3, 3>& A) {
  const S p1 = A(0, 1) * A(0, 1) + A(0, 2) * A(0, 2) + A(1, 2) * A(1, 2);
  const S q = (A(0, 0) + A(1, 1) + A(2, 2)) / S(3);
  if (p1 <= S(0)) {  // diagonal
    S e0 = A(0, 0), e1 = A(1, 1), e2 = A(2, 2), t;
    if (e0 > e1) t = e0, e0 = e1, e1 = t;
    if (e1 > e2) t = e1, e1 = e2, e2 = t;
    if (e0 > e1) t = e0, e0 = e1, e1 = t;
    return Eigen::Matrix<S, 3, 1>(e0, e1, e2);
  }
  const S p2 = (A(0, 0) - q) * (A(0, 0) - q) + (A(1, 1) - q) * (A(1, 1) - q) + (A(2, 2) - q) * (A(2, 2) - q) +
               S(2) * p1;
  const S p = sm::sqrt(p2 / S(6));
  const Eigen::Matrix<S, 3, 3> B = (A - q * Eigen::Matrix<S, 3, 3>::Identity()) / p;
  S r = B.determinant() / S(2);
  r = r < S(-1) ? S(-1) : (r > S(1) ? S(1) : r);
  const S phi = sm::atan2(sm::sqrt(S(1) - r * r), r) / S(3);  // acos(r)/3
  const S e2 = q + S(2) * p * sm::cos(phi);
  const S e0 = q + S(2) * p * sm::cos(phi + S(2) * sm::pi<S>() / S(3));
  return Eigen::Matrix<S, 3, 1>(e0, S(3) * q - e0 - e2, e2);
}

/// Cheirality and parallax of a point seen by rays from centres c_i along directions d_i (world frame).
template <class S>
RAYSLAM_HD inline void judge(Triangulated<S>& t, const Eigen::Matrix<S, 3, 1>* c, const Eigen::Matrix<S, 3, 1>* d,
                             int n, const TriangulationParams<S>& prm) {
  if (!sm::all_finite(t.X)) {
    t.status = Status::degenerate;
    return;
  }
  t.parallax = S(0);
  for (int i = 0; i < n; ++i) {
    if (!((t.X - c[i]).dot(d[i]) > S(0))) {
      t.status = Status::behind_camera;
      return;
    }
    for (int j = i + 1; j < n; ++j) {
      const S a = angle_between<S>(t.X - c[i], t.X - c[j]);
      t.parallax = a > t.parallax ? a : t.parallax;
    }
  }
  t.status = t.parallax < prm.min_parallax ? Status::low_parallax : Status::ok;
}

}  // namespace detail

/// Two views: the midpoint of the shortest segment between the rays (T_WC1·b1, T_WC2·b2).
template <class S>
RAYSLAM_HD Triangulated<S> triangulate_midpoint(const lie::SE3<S>& T_WC1, const Eigen::Matrix<S, 3, 1>& b1,
                                                const lie::SE3<S>& T_WC2, const Eigen::Matrix<S, 3, 1>& b2,
                                                const TriangulationParams<S>& prm = {}) {
  using Vec3 = Eigen::Matrix<S, 3, 1>;
  Triangulated<S> t;
  const Vec3 c[2] = {T_WC1.translation(), T_WC2.translation()};
  if (!sm::all_finite(b1) || !sm::all_finite(b2) || !sm::all_finite(c[0]) || !sm::all_finite(c[1]) ||
      !(b1.squaredNorm() > S(0)) || !(b2.squaredNorm() > S(0)))
    return t;  // invalid_input
  const Vec3 d[2] = {T_WC1.so3().act(b1).normalized(), T_WC2.so3().act(b2).normalized()};
  const Vec3 w = c[1] - c[0];
  const S scale = c[0].norm() + c[1].norm() + S(1);
  if (!(w.norm() > S(16) * sm::epsilon<S>() * scale)) {
    t.status = Status::degenerate;  // zero baseline
    return t;
  }
  // The closest points c_k + l_k·d_k, with n = d1 × d2 (no 1 − cos² cancellation for nearly parallel rays):
  // l1 = ((w × d2)·n)/‖n‖², l2 = ((w × d1)·n)/‖n‖², w = c2 − c1.
  const Vec3 n = d[0].cross(d[1]);
  const S nn = n.squaredNorm();
  if (!(nn > sm::epsilon<S>() * sm::epsilon<S>())) {
    t.status = Status::low_parallax;  // parallel rays: no intersection to speak of
    t.parallax = detail::angle_between<S>(d[0], d[1]);
    return t;
  }
  const S l1 = w.cross(d[1]).dot(n) / nn, l2 = w.cross(d[0]).dot(n) / nn;
  t.X = S(0.5) * (c[0] + l1 * d[0] + c[1] + l2 * d[1]);
  detail::judge(t, c, d, 2, prm);
  return t;
}

/// Lindstrom's optimal correction (niter2) of normalised points x1, x2 (z = 1) to the nearest pair (in the sum of
/// squared image distances) with x2ᵀ·E·x1 = 0. Noise-free points come back unchanged.
template <class S>
RAYSLAM_HD void optimal_correction(const Eigen::Matrix<S, 3, 3>& E, const Eigen::Matrix<S, 2, 1>& x1,
                                   const Eigen::Matrix<S, 2, 1>& x2, Eigen::Matrix<S, 2, 1>* x1c,
                                   Eigen::Matrix<S, 2, 1>* x2c) {
  using Vec2 = Eigen::Matrix<S, 2, 1>;
  using Vec3 = Eigen::Matrix<S, 3, 1>;
  const Vec3 h1(x1.x(), x1.y(), S(1)), h2(x2.x(), x2.y(), S(1));
  const Eigen::Matrix<S, 2, 2> Et = E.template topLeftCorner<2, 2>();
  Vec2 n2 = (E * h1).template head<2>();              // ∂c/∂x2
  Vec2 n1 = (E.transpose() * h2).template head<2>();  // ∂c/∂x1
  const S a = n2.dot(Et * n1), b = S(0.5) * (n2.squaredNorm() + n1.squaredNorm()), c = h2.dot(E * h1);
  const S disc = b * b - a * c;
  const S d = sm::sqrt(disc > S(0) ? disc : S(0));
  S lambda = c / (b + d);
  Vec2 dx2 = lambda * n2, dx1 = lambda * n1;
  n2 = n2 - Et * dx1;
  n1 = n1 - Et.transpose() * dx2;
  const S nn = n2.squaredNorm() + n1.squaredNorm();
  lambda = nn > S(0) ? lambda * S(2) * d / nn : S(0);
  *x2c = x2 - lambda * n2;
  *x1c = x1 - lambda * n1;
}

/// Two views given by T_21 (X2 = R·X1 + t, camera 1 to camera 2) and normalised points x1, x2: the optimal
/// correction, then the intersection of the corrected rays, in camera 1's frame.
template <class S>
RAYSLAM_HD Triangulated<S> triangulate_optimal(const lie::SE3<S>& T_21, const Eigen::Matrix<S, 2, 1>& x1,
                                               const Eigen::Matrix<S, 2, 1>& x2,
                                               const TriangulationParams<S>& prm = {}) {
  Triangulated<S> t;
  if (!sm::all_finite(x1) || !sm::all_finite(x2)) return t;
  const Eigen::Matrix<S, 3, 1> tr = T_21.translation();
  Eigen::Matrix<S, 3, 3> tx;
  tx << S(0), -tr.z(), tr.y(), tr.z(), S(0), -tr.x(), -tr.y(), tr.x(), S(0);
  const Eigen::Matrix<S, 3, 3> E = tx * T_21.rotation_matrix();
  Eigen::Matrix<S, 2, 1> y1, y2;
  optimal_correction<S>(E, x1, x2, &y1, &y2);
  if (!sm::all_finite(y1) || !sm::all_finite(y2)) {
    t.status = Status::degenerate;
    return t;
  }
  const lie::SE3<S> I;
  return triangulate_midpoint<S>(I, Eigen::Matrix<S, 3, 1>(y1.x(), y1.y(), S(1)).normalized(), T_21.inverse(),
                                 Eigen::Matrix<S, 3, 1>(y2.x(), y2.y(), S(1)).normalized(), prm);
}

/// N views (T_WC[i], bearing b[i]): the linear least-squares point, then cheirality and parallax.
template <class S>
RAYSLAM_HD Triangulated<S> triangulate_dlt(const lie::SE3<S>* T_WC, const Eigen::Matrix<S, 3, 1>* b, int n,
                                           const TriangulationParams<S>& prm = {}) {
  using Vec3 = Eigen::Matrix<S, 3, 1>;
  using Mat3 = Eigen::Matrix<S, 3, 3>;
  Triangulated<S> t;
  if (n < 2) {
    t.status = Status::degenerate;
    return t;
  }
  // Q_i·(R_CW·X + t_CW) = 0 ⇔ P_i·(X − c_i) = 0 with P_i = I − d_i·d_iᵀ (d_i the world ray): the normal equations
  // Σ P_i·X = Σ P_i·c_i (QᵀQ = I − b·bᵀ rotates to P_i). Centred at the mean centre for conditioning.
  Vec3 mean = Vec3::Zero();
  for (int i = 0; i < n; ++i) {
    if (!sm::all_finite(b[i]) || !(b[i].squaredNorm() > S(0)) || !sm::all_finite(T_WC[i].translation()))
      return t;  // invalid_input
    mean += T_WC[i].translation();
  }
  mean /= S(n);
  Mat3 A = Mat3::Zero();
  Vec3 y = Vec3::Zero();
  S spread = S(0);
  for (int i = 0; i < n; ++i) {
    const Vec3 d = T_WC[i].so3().act(b[i]).normalized();
    const Vec3 c = T_WC[i].translation() - mean;
    const Mat3 P = Mat3::Identity() - d * d.transpose();
    A += P;
    y += P * c;
    spread = spread > c.norm() ? spread : c.norm();
  }
  if (!(spread > S(16) * sm::epsilon<S>() * (mean.norm() + S(1)))) {
    t.status = Status::degenerate;  // every centre at the same place
    return t;
  }
  const Vec3 ev = detail::symmetric_eigenvalues<S>(A);
  if (!(ev[0] > S(0)) || !(ev[2] <= prm.max_condition * ev[0])) {
    t.status = Status::degenerate;  // parallel rays or a single direction: the point is not determined
    return t;
  }
  // A is symmetric positive definite here: solve by its adjugate (well conditioned by the test above).
  Mat3 adj;
  adj(0, 0) = A(1, 1) * A(2, 2) - A(1, 2) * A(2, 1);
  adj(0, 1) = A(0, 2) * A(2, 1) - A(0, 1) * A(2, 2);
  adj(0, 2) = A(0, 1) * A(1, 2) - A(0, 2) * A(1, 1);
  adj(1, 0) = adj(0, 1);
  adj(1, 1) = A(0, 0) * A(2, 2) - A(0, 2) * A(2, 0);
  adj(1, 2) = A(0, 2) * A(1, 0) - A(0, 0) * A(1, 2);
  adj(2, 0) = adj(0, 2);
  adj(2, 1) = adj(1, 2);
  adj(2, 2) = A(0, 0) * A(1, 1) - A(0, 1) * A(1, 0);
  const S det = A(0, 0) * adj(0, 0) + A(0, 1) * adj(1, 0) + A(0, 2) * adj(2, 0);
  t.X = adj * y / det + mean;
  // Judge over every view (the centres and rays, un-centred).
  t.parallax = S(0);
  for (int i = 0; i < n; ++i) {
    const Vec3 c = T_WC[i].translation(), d = T_WC[i].so3().act(b[i]);
    if (!((t.X - c).dot(d) > S(0))) {
      t.status = Status::behind_camera;
      return t;
    }
    for (int j = i + 1; j < n; ++j) {
      const S a = detail::angle_between<S>(t.X - c, t.X - Vec3(T_WC[j].translation()));
      t.parallax = a > t.parallax ? a : t.parallax;
    }
  }
  t.status = t.parallax < prm.min_parallax ? Status::low_parallax : Status::ok;
  return t;
}

/// Rectified stereo: the point in the left camera's frame from its pixel uv, the disparity d = u_left − u_right and
/// the baseline B (the right camera at +B along the left one's x axis).
template <class S>
RAYSLAM_HD Triangulated<S> triangulate_rectified(const camera::Pinhole<S>& left, const S& baseline,
                                                 const Eigen::Matrix<S, 2, 1>& uv, const S& disparity,
                                                 const TriangulationParams<S>& prm = {}) {
  Triangulated<S> t;
  if (!sm::all_finite(uv) || !sm::isfinite(disparity) || !sm::isfinite(baseline) || !(baseline > S(0))) return t;
  if (disparity < S(0)) {
    t.status = Status::behind_camera;
    return t;
  }
  if (disparity == S(0)) {
    t.status = Status::low_parallax;  // at infinity
    return t;
  }
  const S z = left.fx * baseline / disparity;
  t.X = z * left.ray(uv.x(), uv.y());
  t.status = disparity < prm.min_disparity ? Status::low_parallax : Status::ok;
  return t;
}

}  // namespace geometry
}  // namespace rayslam
