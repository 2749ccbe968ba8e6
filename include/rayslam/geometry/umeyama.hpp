#pragma once
/// \file umeyama.hpp
/// The similarity (or rigid motion) that best maps points a_k onto b_k in least squares (Umeyama 1991):
/// s, R, t minimising Σ‖b_k − (s·R·a_k + t)‖², R = U·D·Vᵀ from the SVD of the cross-covariance, D fixing det R = +1.
/// Status: ok; invalid_input (non-finite points); degenerate (fewer than 3 pairs, all a (or, with scale, all b) at one
/// place, or colinear points, which leave the rotation about their line free — the result is then one of the
/// solutions).
#include <cmath>

#include <Eigen/Core>
#include <Eigen/SVD>

#include "rayslam/core/status.hpp"
#include "rayslam/lie/sim3.hpp"

namespace rayslam {
namespace geometry {

inline Status umeyama(const Eigen::Vector3d* a, const Eigen::Vector3d* b, int n, bool with_scale, lie::Sim3d* out) {
  if (n < 3) return Status::degenerate;
  Eigen::Vector3d ma = Eigen::Vector3d::Zero(), mb = Eigen::Vector3d::Zero();
  for (int k = 0; k < n; ++k) {
    if (!a[k].allFinite() || !b[k].allFinite()) return Status::invalid_input;
    ma += a[k];
    mb += b[k];
  }
  ma /= n;
  mb /= n;
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  double var_a = 0, var_b = 0;
  for (int k = 0; k < n; ++k) {
    S += (b[k] - mb) * (a[k] - ma).transpose();
    var_a += (a[k] - ma).squaredNorm();
    var_b += (b[k] - mb).squaredNorm();
  }
  S /= n;
  var_a /= n;
  var_b /= n;
  // Positions that agree to rounding (spread below 1e-10 of their magnitude) define no rotation or scale.
  const auto spread = [](double var, const Eigen::Vector3d& mean) { return var > 1e-20 * (1.0 + mean.squaredNorm()); };
  if (!spread(var_a, ma) || (with_scale && !spread(var_b, mb))) return Status::degenerate;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(S, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) D(2, 2) = -1;
  const Eigen::Matrix3d R = svd.matrixU() * D * svd.matrixV().transpose();
  const double s = with_scale ? (svd.singularValues().asDiagonal() * D).trace() / var_a : 1.0;
  *out = lie::Sim3d(lie::SO3d::from_matrix(R), mb - s * R * ma, s);
  // Colinear points: the second singular value vanishes against the first.
  const Eigen::Vector3d sv = svd.singularValues();
  return sv[1] > 1e-10 * sv[0] ? Status::ok : Status::degenerate;
}

}  // namespace geometry
}  // namespace rayslam
