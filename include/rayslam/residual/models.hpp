#pragma once
/// \file models.hpp
/// Residual models: small device-callable structs, swapped at compile time by the tracker and the backend.
///
/// A correspondence pairs a *measurement* point X_m (in the measurement frame, at integer pixel (u_m, v_m)) with a
/// *source* point X_s (in the source frame, at pixel (u_s, v_s)) and a match confidence q. The model sees the
/// source point moved into the measurement frame, P = T·X_s, and returns
///   r = h(P) − h(X_m) (rows of dimension Dim), ∂r/∂P (Dim×3), and the per-row square-root information √q/σ.
/// The tracker / backend chain ∂r/∂P with ∂P/∂T (Sim3::act) and apply the robust loss per row or per block.
///
/// A model provides: Scalar, Dim; prepare_measurement(X, u, v), prepare_source(X, u, v) (calibrated models put the
/// points on the calibrated rays there, once per solve); and
///   bool evaluate(P, X_m, u_m, v_m, q, r*, J_r_P*, sqrt_info*) — false when the correspondence is unusable.
#include <type_traits>
#include <utility>

#include <Eigen/Core>

#include "rayslam/camera/central_ray.hpp"
#include "rayslam/camera/pinhole.hpp"
#include "rayslam/core/hd.hpp"
#include "rayslam/core/scalar.hpp"

namespace rayslam {
namespace residual {

/// Uncalibrated (ray mode): r = [ψ(P) − ψ(X_m); ‖P‖ − ‖X_m‖], ψ(X) = X/‖X‖; σ_ray on the 3 ray rows, σ_dist on the
/// distance row (MASt3R-SLAM: 0.003 and 10).
template <class S>
struct RayDistance {
  using Scalar = S;
  static constexpr int Dim = 4;
  using Vec3 = Eigen::Matrix<S, 3, 1>;
  using Residual = Eigen::Matrix<S, Dim, 1>;
  using Jacobian = Eigen::Matrix<S, Dim, 3>;
  S sigma_ray = S(0.003);
  S sigma_dist = S(10);
  camera::CentralRay<S> cam{};

  RAYSLAM_HD Vec3 prepare_measurement(const Vec3& X, S, S) const { return X; }
  RAYSLAM_HD Vec3 prepare_source(const Vec3& X, S, S) const { return X; }

  RAYSLAM_HD bool evaluate(const Vec3& P, const Vec3& Xm, S, S, S q, Residual* r, Jacobian* J,
                           Residual* sqrt_info) const {
    if (!cam.valid_point(P) || !cam.valid_point(Xm) || !(q > S(0))) return false;
    Eigen::Matrix<S, 3, 3> J_psi;
    Eigen::Matrix<S, 1, 3> J_d;
    r->template head<3>() = cam.project(P, &J_psi) - cam.project(Xm);
    (*r)[3] = cam.range(P, &J_d) - cam.range(Xm);
    J->template topRows<3>() = J_psi;
    J->row(3) = J_d;
    const S sq = sm::sqrt(q);
    *sqrt_info << sq / sigma_ray, sq / sigma_ray, sq / sigma_ray, sq / sigma_dist;
    return true;
  }
};

/// Calibrated (pinhole): the points are first put on the calibrated rays (keeping their predicted depth); then
/// r = [π(P) − (u_m, v_m); log P_z − log X_m,z] with the integer measurement pixel as target. Rows are unusable when
/// π(P) is outside [border, W−1−border], P_z ≤ depth_eps or X_m,z ≤ depth_eps (MASt3R-SLAM: σ 1 px / 10, border −10).
template <class S>
struct PixelLogDepth {
  using Scalar = S;
  static constexpr int Dim = 3;
  using Vec3 = Eigen::Matrix<S, 3, 1>;
  using Residual = Eigen::Matrix<S, Dim, 1>;
  using Jacobian = Eigen::Matrix<S, Dim, 3>;
  camera::Pinhole<S> cam{};
  S sigma_pixel = S(1);
  S sigma_depth = S(10);
  S pixel_border = S(-10);

  RAYSLAM_HD Vec3 prepare_measurement(const Vec3& X, S u, S v) const { return cam.constrain_to_ray(X, u, v); }
  RAYSLAM_HD Vec3 prepare_source(const Vec3& X, S u, S v) const { return cam.constrain_to_ray(X, u, v); }

  RAYSLAM_HD bool evaluate(const Vec3& P, const Vec3& Xm, S um, S vm, S q, Residual* r, Jacobian* J,
                           Residual* sqrt_info) const {
    if (!cam.valid_point(P) || !cam.valid_point(Xm) || !(q > S(0))) return false;
    Eigen::Matrix<S, 2, 3> J_uv;
    const auto uv = cam.project(P, &J_uv);
    if (!cam.in_image(uv, pixel_border)) return false;
    (*r)[0] = uv.x() - um;
    (*r)[1] = uv.y() - vm;
    (*r)[2] = sm::log(P.z()) - sm::log(Xm.z());
    J->template topRows<2>() = J_uv;
    J->row(2) << S(0), S(0), S(1) / P.z();
    const S sq = sm::sqrt(q);
    *sqrt_info << sq / sigma_pixel, sq / sigma_pixel, sq / sigma_depth;
    return true;
  }
};

/// The 3D point error r = P − X_m with σ_point (MASt3R-SLAM exposes it with 0.05 but never calls it).
template <class S>
struct PointError {
  using Scalar = S;
  static constexpr int Dim = 3;
  using Vec3 = Eigen::Matrix<S, 3, 1>;
  using Residual = Eigen::Matrix<S, Dim, 1>;
  using Jacobian = Eigen::Matrix<S, Dim, 3>;
  S sigma_point = S(0.05);

  RAYSLAM_HD Vec3 prepare_measurement(const Vec3& X, S, S) const { return X; }
  RAYSLAM_HD Vec3 prepare_source(const Vec3& X, S, S) const { return X; }

  RAYSLAM_HD bool evaluate(const Vec3& P, const Vec3& Xm, S, S, S q, Residual* r, Jacobian* J,
                           Residual* sqrt_info) const {
    if (!sm::all_finite(P) || !sm::all_finite(Xm) || !(q > S(0))) return false;
    *r = P - Xm;
    J->setIdentity();
    sqrt_info->setConstant(sm::sqrt(q) / sigma_point);
    return true;
  }
};

/// True when M is a dense residual model (the contract at the top of this file): Scalar, Dim, the two prepare_*
/// functions and evaluate(P, X_m, u_m, v_m, q, r*, J_r_P*, sqrt_info*). The tracker, the backend and the System
/// check it at their entry points.
template <class M, class = void>
struct is_dense_model : std::false_type {};
template <class M>
struct is_dense_model<
    M, std::void_t<typename M::Scalar, decltype(M::Dim),
                   decltype(std::declval<const M&>().prepare_measurement(
                       std::declval<const Eigen::Matrix<typename M::Scalar, 3, 1>&>(), typename M::Scalar(),
                       typename M::Scalar())),
                   decltype(std::declval<const M&>().prepare_source(
                       std::declval<const Eigen::Matrix<typename M::Scalar, 3, 1>&>(), typename M::Scalar(),
                       typename M::Scalar())),
                   decltype(bool(std::declval<const M&>().evaluate(
                       std::declval<const Eigen::Matrix<typename M::Scalar, 3, 1>&>(),
                       std::declval<const Eigen::Matrix<typename M::Scalar, 3, 1>&>(), typename M::Scalar(),
                       typename M::Scalar(), typename M::Scalar(),
                       std::declval<Eigen::Matrix<typename M::Scalar, M::Dim, 1>*>(),
                       std::declval<Eigen::Matrix<typename M::Scalar, M::Dim, 3>*>(),
                       std::declval<Eigen::Matrix<typename M::Scalar, M::Dim, 1>*>())))>> : std::true_type {};

static_assert(is_dense_model<RayDistance<double>>::value && is_dense_model<PixelLogDepth<float>>::value &&
                  is_dense_model<PointError<double>>::value,
              "the built-in residual models satisfy the dense-model contract");

}  // namespace residual
}  // namespace rayslam
