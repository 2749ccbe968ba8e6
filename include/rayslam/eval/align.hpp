#pragma once
/// \file align.hpp
/// Trajectory alignment (Umeyama 1991) and the absolute trajectory error.
/// align() finds s, R, t minimising Σ‖g_k − (s·R·e_k + t)‖² for paired positions (estimate e, ground truth g); with
/// `with_scale = false` it is the SE(3) (Horn) alignment.
#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Core>
#include <Eigen/SVD>

#include "rayslam/core/error.hpp"
#include "rayslam/lie/sim3.hpp"

namespace rayslam {
namespace eval {

inline lie::Sim3d align(const std::vector<Eigen::Vector3d>& est, const std::vector<Eigen::Vector3d>& gt,
                        bool with_scale = true) {
  RAYSLAM_CHECK(est.size() == gt.size(), "align: " << est.size() << " estimates but " << gt.size() << " references");
  RAYSLAM_CHECK(est.size() >= 3, "align: need at least 3 pairs, got " << est.size());
  const double n = double(est.size());
  Eigen::Vector3d me = Eigen::Vector3d::Zero(), mg = Eigen::Vector3d::Zero();
  for (size_t k = 0; k < est.size(); ++k) {
    RAYSLAM_CHECK(est[k].allFinite() && gt[k].allFinite(), "align: non-finite position at pair " << k);
    me += est[k];
    mg += gt[k];
  }
  me /= n;
  mg /= n;
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  double var_e = 0, var_g = 0;
  for (size_t k = 0; k < est.size(); ++k) {
    S += (gt[k] - mg) * (est[k] - me).transpose();
    var_e += (est[k] - me).squaredNorm();
    var_g += (gt[k] - mg).squaredNorm();
  }
  S /= n;
  var_e /= n;
  var_g /= n;
  // Positions that all agree to rounding (spread below 1e-10 of their magnitude) define no rotation or scale.
  auto spread = [](double var, const Eigen::Vector3d& mean) { return var > 1e-20 * (1.0 + mean.squaredNorm()); };
  RAYSLAM_CHECK(spread(var_e, me), "align: the estimated positions are all equal");
  RAYSLAM_CHECK(!with_scale || spread(var_g, mg),
                "align: the reference positions are all equal (a stationary ground truth): the Sim(3) scale is "
                "undefined (align in SE(3) or not at all)");
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(S, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) D(2, 2) = -1;
  const Eigen::Matrix3d R = svd.matrixU() * D * svd.matrixV().transpose();
  const double s = with_scale ? (svd.singularValues().asDiagonal() * D).trace() / var_e : 1.0;
  return lie::Sim3d(lie::SO3d::from_matrix(R), mg - s * R * me, s);
}

struct Ate {
  double rmse = 0, mean = 0, median = 0, max = 0, scale = 1;
  int pairs = 0;
};

/// ATE of `est` against `gt` (paired by index) after align(); `with_scale` selects Sim(3) vs SE(3).
inline Ate ate(const std::vector<Eigen::Vector3d>& est, const std::vector<Eigen::Vector3d>& gt, bool with_scale = true) {
  const lie::Sim3d A = align(est, gt, with_scale);
  std::vector<double> e(est.size());
  Ate r;
  double s2 = 0;
  for (size_t k = 0; k < est.size(); ++k) {
    e[k] = (A.act(est[k]) - gt[k]).norm();
    s2 += e[k] * e[k];
    r.mean += e[k];
    r.max = std::max(r.max, e[k]);
  }
  r.pairs = int(est.size());
  r.rmse = std::sqrt(s2 / double(est.size()));
  r.mean /= double(est.size());
  std::nth_element(e.begin(), e.begin() + std::ptrdiff_t(e.size() / 2), e.end());
  r.median = e[e.size() / 2];
  r.scale = A.scale();
  return r;
}

}  // namespace eval
}  // namespace rayslam
