#pragma once
/// \file two_view.hpp
/// Two-view initialisation of a monocular map: the relative pose X₂ = R·X₁ + t (‖t‖ = 1: the scale is free) from
/// bearing correspondences with outliers, by the 5-point essential matrix inside the one RANSAC (ransac.hpp) with
/// eight-point refits, scored by the Sampson error on the bearings' tangent planes (the threshold in tangent units,
/// ≈ radians: pixels / focal length for a pinhole); then the decomposition whose cheirality puts the most inliers in
/// front of both cameras, and the scale-free map: each inlier triangulated (midpoint of the rays, triangulation.hpp)
/// in camera 1's frame with its own status. Between the two, a robust refinement of (R, t) on the Sampson error
/// (relative_pose_refinement.hpp: Huber at the threshold, on the inliers in front), after which the inliers are
/// recounted.
/// Status: ok; too_few_matches (fewer than 5 correspondences, or fewer than 5 inliers in front); degenerate (no sample
/// gave a model); low_parallax (the inliers' median parallax below params.min_parallax: pure rotation or a too short
/// baseline leaves t unobservable — the rotation is still returned); invalid_input (bad parameters).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "rayslam/core/error.hpp"
#include "rayslam/geometry/essential.hpp"
#include "rayslam/geometry/ransac.hpp"
#include "rayslam/geometry/relative_pose_refinement.hpp"
#include "rayslam/geometry/triangulation.hpp"
#include "rayslam/lie/se3.hpp"

namespace rayslam {
namespace geometry {

class EssentialEstimator {
 public:
  using Model = Eigen::Matrix3d;
  static constexpr int sample_size = 5;
  static constexpr int max_models = 10;

  EssentialEstimator(const std::vector<Eigen::Vector3d>& f1, const std::vector<Eigen::Vector3d>& f2) : f1_(f1), f2_(f2) {
    RAYSLAM_CHECK(f1.size() == f2.size(), "EssentialEstimator: " << f1.size() << " bearings against " << f2.size());
  }
  int num_data() const { return int(f1_.size()); }
  int fit_minimal(const int* s, Model* E) const {
    Eigen::Vector3d a[5], b[5];
    for (int k = 0; k < 5; ++k) a[k] = f1_[std::size_t(s[k])], b[k] = f2_[std::size_t(s[k])];
    return essential_5pt(a, b, E);
  }
  bool fit_nonminimal(const int* idx, int n, Model* E) const {
    if (n < 8) return false;
    std::vector<Eigen::Vector3d> a(static_cast<std::size_t>(n)), b(static_cast<std::size_t>(n));
    for (int k = 0; k < n; ++k) a[std::size_t(k)] = f1_[std::size_t(idx[k])], b[std::size_t(k)] = f2_[std::size_t(idx[k])];
    return essential_linear(a.data(), b.data(), n, E) == Status::ok;
  }
  /// The local optimisation's refit: `from`'s motion (cheirality on idx) refined on the Sampson error of idx by three
  /// Gauss–Newton steps (relative_pose_refinement.hpp), which the eight-point fit's algebraic error cannot match.
  bool refine(const Model& from, const int* idx, int n, Model* E) const {
    if (n < sample_size) return false;
    std::vector<Eigen::Vector3d> a(static_cast<std::size_t>(n)), b(static_cast<std::size_t>(n));
    for (int k = 0; k < n; ++k) a[std::size_t(k)] = f1_[std::size_t(idx[k])], b[std::size_t(k)] = f2_[std::size_t(idx[k])];
    Eigen::Matrix3d R;
    Eigen::Vector3d t;
    if (decompose_essential(from, a.data(), b.data(), nullptr, n, &R, &t) < sample_size) return false;
    RelativePoseState x0;
    x0.R = lie::SO3d(Eigen::Quaterniond(R).normalized());
    x0.t = t;
    solve::SolverOptions opt;
    opt.max_iterations = 3;
    const RefinedRelativePose r = refine_relative_pose(a.data(), b.data(), nullptr, n, x0, robust::NoLoss<double>(), opt);
    if (!std::isfinite(r.summary.final_cost) || !r.x.t.allFinite()) return false;
    *E = essential_from_motion(r.x.R.matrix(), r.x.t);
    return E->allFinite();
  }
  double squared_residual(const Model& E, int i) const {
    const double r2 = sampson_error2(E, f1_[std::size_t(i)], f2_[std::size_t(i)]);
    return std::isfinite(r2) ? r2 : std::numeric_limits<double>::infinity();
  }

 private:
  const std::vector<Eigen::Vector3d>& f1_;
  const std::vector<Eigen::Vector3d>& f2_;
};

struct RelativePoseParams {
  RansacParams ransac{};                      ///< threshold in tangent units (≈ rad)
  double min_parallax = 1.0 * M_PI / 180;     ///< rad: the inliers' median parallax needed for an observable t
  TriangulationParams<double> triangulation{};
  bool refine = true;  ///< robust Sampson-error refinement of (R, t) on the inliers (relative_pose_refinement.hpp)
  /// The refinement's stop rules: the noise decides the accuracy long before the cost stops falling by 1e-6.
  solve::SolverOptions solver = [] {
    solve::SolverOptions o;
    o.relative_decrease = 1e-4;
    o.max_iterations = 20;
    return o;
  }();
};

struct RelativePose {
  lie::SE3d T_21;                  ///< X₂ = T_21·X₁, ‖t‖ = 1
  Eigen::Matrix3d E = Eigen::Matrix3d::Zero();
  Status status = Status::invalid_input;
  std::vector<std::uint8_t> inliers;  ///< RANSAC inliers that are also in front of both cameras
  int num_inliers = 0;
  int iterations = 0;
  double median_parallax = 0;      ///< rad, over the inliers
  Status refinement = Status::ok;  ///< the refinement's status (ok when it was not asked for)
  int refinement_iterations = 0;
  std::vector<Eigen::Vector3d> points;  ///< per correspondence, camera 1's frame (NaN for outliers)
  std::vector<Status> point_status;     ///< per correspondence (invalid_input for outliers)
};

namespace detail {

/// The scale-free map of (R, t) (‖t‖ = 1): out->inliers (on entry, the model's inliers) keeps those in front of both
/// cameras, each triangulated in camera 1's frame; then the median parallax and the status.
inline void build_two_view_map(const Eigen::Matrix3d& R, const Eigen::Vector3d& t, const std::vector<Eigen::Vector3d>& u1,
                               const std::vector<Eigen::Vector3d>& u2, const RelativePoseParams& prm,
                               RelativePose* out) {
  out->T_21 = lie::SE3d(Eigen::Quaterniond(R).normalized(), t);
  const lie::SE3d T_WC1, T_WC2 = out->T_21.inverse();
  std::vector<double> parallax;
  out->num_inliers = 0;
  for (std::size_t i = 0; i < u1.size(); ++i) {
    if (!out->inliers[i]) continue;
    if (!in_front_of_both(R, t, u1[i], u2[i])) {
      out->inliers[i] = 0;
      continue;
    }
    ++out->num_inliers;
    const Triangulated<double> p = triangulate_midpoint(T_WC1, u1[i], T_WC2, u2[i], prm.triangulation);
    out->points[i] = p.X;
    out->point_status[i] = p.status;
    parallax.push_back(p.parallax);
  }
  if (out->num_inliers < EssentialEstimator::sample_size) {
    out->status = Status::too_few_matches;
    return;
  }
  std::nth_element(parallax.begin(), parallax.begin() + long(parallax.size() / 2), parallax.end());
  out->median_parallax = parallax[parallax.size() / 2];
  out->status = out->median_parallax >= prm.min_parallax ? Status::ok : Status::low_parallax;
}

/// Refines (R, t) robustly on out->inliers that lie in front of both cameras (Huber at the RANSAC threshold) and
/// recounts the inliers at the result; keeps (R, t) where the refinement finds no finite optimum.
inline void refine_relative_pose_inliers(const EssentialEstimator& unit, const RelativePoseParams& prm,
                                         const std::vector<Eigen::Vector3d>& u1, const std::vector<Eigen::Vector3d>& u2,
                                         Eigen::Matrix3d* R, Eigen::Vector3d* t, RelativePose* out) {
  std::vector<int> idx;
  for (std::size_t i = 0; i < u1.size(); ++i)
    if (out->inliers[i] && in_front_of_both(*R, *t, u1[i], u2[i])) idx.push_back(int(i));
  robust::Huber<double> huber;
  huber.k = prm.ransac.threshold;
  RelativePoseState x0;
  x0.R = lie::SO3d(Eigen::Quaterniond(*R).normalized());
  x0.t = *t;
  const RefinedRelativePose rp =
      refine_relative_pose(u1.data(), u2.data(), idx.data(), int(idx.size()), x0, huber, prm.solver);
  out->refinement = rp.status;
  out->refinement_iterations = rp.summary.iterations;
  if (!std::isfinite(rp.summary.final_cost) || !rp.x.t.allFinite() || !rp.x.R.matrix().allFinite()) return;
  *R = rp.x.R.matrix(), *t = rp.x.t;
  out->E = essential_from_motion(*R, *t);
  const double t2 = prm.ransac.threshold * prm.ransac.threshold;
  for (std::size_t i = 0; i < u1.size(); ++i) out->inliers[i] = unit.squared_residual(out->E, int(i)) <= t2;
}

/// Unit copies of the bearings (non-finite ones stay non-finite: every residual on them is +∞).
inline std::vector<Eigen::Vector3d> unit_bearings(const std::vector<Eigen::Vector3d>& f) {
  std::vector<Eigen::Vector3d> u(f.size());
  for (std::size_t i = 0; i < f.size(); ++i) u[i] = f[i].normalized();
  return u;
}

}  // namespace detail

/// The relative pose of two views from unit bearings f1[i] ↔ f2[i].
inline RelativePose estimate_relative_pose(const std::vector<Eigen::Vector3d>& f1, const std::vector<Eigen::Vector3d>& f2,
                                           const RelativePoseParams& prm = {}) {
  RAYSLAM_CHECK(f1.size() == f2.size(), "estimate_relative_pose: " << f1.size() << " bearings against " << f2.size());
  RelativePose out;
  const std::vector<Eigen::Vector3d> u1 = detail::unit_bearings(f1), u2 = detail::unit_bearings(f2);
  const EssentialEstimator unit(u1, u2);
  const RansacResult<Eigen::Matrix3d> rr = ransac(unit, prm.ransac);
  out.iterations = rr.iterations;
  out.inliers = rr.inliers;
  out.status = rr.status;
  out.points.assign(f1.size(), Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()));
  out.point_status.assign(f1.size(), Status::invalid_input);
  if (rr.status != Status::ok) return out;
  out.E = rr.model;
  Eigen::Matrix3d R;
  Eigen::Vector3d t;
  if (decompose_essential(rr.model, u1.data(), u2.data(), rr.inliers.data(), int(f1.size()), &R, &t) <
      EssentialEstimator::sample_size) {
    out.status = Status::too_few_matches;
    return out;
  }
  if (prm.refine) detail::refine_relative_pose_inliers(unit, prm, u1, u2, &R, &t, &out);
  detail::build_two_view_map(R, t, u1, u2, prm, &out);
  return out;
}

}  // namespace geometry
}  // namespace rayslam
