#pragma once
/// \file observation_blocks.hpp
/// One bundle-adjustment observation's share of the normal equations (ba/bundle_problem.hpp), device-callable so
/// that the seq, par and CUDA linearisations run the same arithmetic per observation:
///   r = π_θ(P) − u,  P = R_CB·(R·X + t) + t_CB,  ρ = loss(w·‖r‖²),  cost term ½ρ,
///   J_c = J_π·R_CB·[I | −P_b^] (| (∂π/∂params)·A),  J_X = J_π·R_CB·R,  IRLS weight w·ρ',
///   H_cc = J_cᵀ·w'·J_c,  H_XX = J_Xᵀ·w'·J_X,  H_cX = J_cᵀ·w'·J_X,  g_c = J_cᵀ·w'·r,  g_X = J_Xᵀ·w'·r.
#include <limits>

#include <Eigen/Core>

#include "rayslam/core/hd.hpp"
#include "rayslam/core/scalar.hpp"
#include "rayslam/lie/details.hpp"

namespace rayslam {
namespace ba {

/// The blocks one observation adds to the Schur system (camera block of Dc = 6 + K).
template <int Dc>
struct ObservationBlocks {
  Eigen::Matrix<double, Dc, Dc> Hcc;
  Eigen::Matrix3d Hpp;
  Eigen::Matrix<double, Dc, 3> Hcp;
  Eigen::Matrix<double, Dc, 1> gc;
  Eigen::Vector3d gp;
};

/// Which blocks linearize_observation writes: the camera's (H_cc, g_c), the point's (H_XX, g_X, H_cX), or both. Each
/// block's arithmetic is the same whichever others are asked for.
enum ObservationParts : unsigned { camera_parts = 1u, point_parts = 2u, all_parts = 3u };

/// What one observation reads: its pose's rotation and translation (T_CW, or the rig body's T_BW), its sensor's
/// extrinsics (R_CB = nullptr: none), its camera model, its point, pixel and weight.
template <class Cam>
struct ObservationInput {
  const Eigen::Matrix3d* R = nullptr;
  const Eigen::Vector3d* t = nullptr;
  const Eigen::Matrix3d* R_CB = nullptr;
  const Eigen::Vector3d* t_CB = nullptr;
  const Cam* cam = nullptr;
  const Eigen::Vector3d* X = nullptr;
  Eigen::Vector2d uv;
  double weight = 1;
};

/// The cost term ½ρ of one observation, and with `out` its blocks (those in `parts`). +∞ when the point leaves the camera's valid
/// region (with check_validity) or the residual is not finite: the driver then rejects the step, rather than a
/// term being dropped silently.
template <class Cam, class Loss, int K, class IntrinsicsA>
RAYSLAM_HD double linearize_observation(const ObservationInput<Cam>& in, const Loss& loss, const IntrinsicsA& A,
                                        bool check_validity, ObservationBlocks<6 + K>* out,
                                        unsigned parts = all_parts) {
  constexpr int Dc = 6 + K;
  const Eigen::Matrix3d& R = *in.R;
  const Eigen::Vector3d Pb = R * *in.X + *in.t;  // the point in the pose's frame
  const Eigen::Vector3d P = in.R_CB ? Eigen::Vector3d(*in.R_CB * Pb + *in.t_CB) : Pb;
  const Cam& cam = *in.cam;
  if (check_validity && !cam.valid_point(P)) return std::numeric_limits<double>::infinity();
  typename Cam::ProjectJacobian Jpi;
  typename Cam::ParamJacobian Jtheta;
  const Eigen::Vector2d r = cam.project(P, out ? &Jpi : nullptr, out && K > 0 ? &Jtheta : nullptr) - in.uv;
  if (!sm::all_finite(r)) return std::numeric_limits<double>::infinity();
  const auto l = loss(in.weight * r.squaredNorm());
  if (!out) return 0.5 * l.rho;
  const Eigen::Matrix<double, 2, 3> J = in.R_CB ? Eigen::Matrix<double, 2, 3>(Jpi * *in.R_CB)
                                                : Eigen::Matrix<double, 2, 3>(Jpi);  // ∂π/∂P_b
  Eigen::Matrix<double, 2, Dc> Jc;
  Jc.template leftCols<3>() = J;
  Jc.template middleCols<3>(3) = J * -lie::details::hat3(Pb);
  if constexpr (K > 0) Jc.template rightCols<K>() = Jtheta * A;
  const Eigen::Matrix<double, 2, 3> Jx = J * R;
  const double w = in.weight * l.d1;
  const Eigen::Matrix<double, Dc, 2> wJcT = w * Jc.transpose();
  const Eigen::Matrix<double, 3, 2> wJxT = w * Jx.transpose();
  if (parts & camera_parts) {
    out->Hcc = wJcT.lazyProduct(Jc);  // (lazy: small fixed products without GEMM)
    out->gc = wJcT * r;
  }
  if (parts & point_parts) {
    out->Hpp = wJxT.lazyProduct(Jx);
    out->Hcp = wJcT.lazyProduct(Jx);
    out->gp = wJxT * r;
  }
  return 0.5 * l.rho;
}

}  // namespace ba
}  // namespace rayslam
