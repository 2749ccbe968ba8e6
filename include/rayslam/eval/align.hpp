#pragma once
/// \file align.hpp
/// Trajectory alignment (Umeyama 1991) and the absolute trajectory error.
/// align() finds s, R, t minimising Σ‖g_k − (s·R·e_k + t)‖² for paired positions (estimate e, ground truth g); with
/// `with_scale = false` it is the SE(3) (Horn) alignment; geometry/umeyama.hpp computes it. angle_deg() is the angle
/// between two directions (gravity, "up"), the error measure of the aligned frames' axes.
#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Core>
#include <Eigen/SVD>

#include "rayslam/core/error.hpp"
#include "rayslam/geometry/umeyama.hpp"
#include "rayslam/lie/sim3.hpp"

namespace rayslam {
namespace eval {

/// The angle between a and b in degrees, as atan2(|a × b|, a·b): accurate near 0° and 180°, where acos of the
/// normalised dot product loses half its digits; 0 when either is zero.
inline double angle_deg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b)) * 180.0 / M_PI;
}

inline lie::Sim3d align(const std::vector<Eigen::Vector3d>& est, const std::vector<Eigen::Vector3d>& gt,
                        bool with_scale = true) {
  RAYSLAM_CHECK(est.size() == gt.size(), "align: " << est.size() << " estimates but " << gt.size() << " references");
  RAYSLAM_CHECK(est.size() >= 3, "align: need at least 3 pairs, got " << est.size());
  for (size_t k = 0; k < est.size(); ++k)
    RAYSLAM_CHECK(est[k].allFinite() && gt[k].allFinite(), "align: non-finite position at pair " << k);
  lie::Sim3d T;
  const Status st = geometry::umeyama(est.data(), gt.data(), int(est.size()), with_scale, &T);
  // Positions that all agree to rounding define no rotation or scale; colinear ones (a straight trajectory) leave the
  // rotation about their line free, which the error does not see, so they are aligned.
  if (st == Status::degenerate) {
    const auto all_equal = [](const std::vector<Eigen::Vector3d>& p) {
      Eigen::Vector3d m = Eigen::Vector3d::Zero();
      for (const auto& x : p) m += x;
      m /= double(p.size());
      double var = 0;
      for (const auto& x : p) var += (x - m).squaredNorm();
      return !(var / double(p.size()) > 1e-20 * (1.0 + m.squaredNorm()));
    };
    RAYSLAM_CHECK(!all_equal(est), "align: the estimated positions are all equal");
    RAYSLAM_CHECK(!with_scale || !all_equal(gt),
                  "align: the reference positions are all equal (a stationary ground truth): the Sim(3) scale is "
                  "undefined (align in SE(3) or not at all)");
  }
  return T;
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
