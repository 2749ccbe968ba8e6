#pragma once
/// \file bundle_map.hpp
/// A small map for bundle adjustment — keyframes (rig poses T_WB), landmarks (world points) and their observations
/// through a rig's cameras (models and extrinsics T_BC) — that a SLAM system or a user's own stack fills, and the
/// two adjustments cuVSLAM runs on it:
///  * local_bundle_adjustment: the `window` newest keyframes free, every other keyframe that observes one of their
///    landmarks pinned (it anchors the gauge and the scale), the landmarks those free keyframes observe free;
///  * global_bundle_adjustment: everything free but the first keyframe (the gauge; a rig with a baseline fixes the
///    scale, a monocular map keeps the scale of its start).
/// Both build a BundleProblem (bundle_problem.hpp) over the chosen part, solve it with the one driver on the Schur
/// solver, write the poses and points back and then mark observations whose error exceeds `outlier_chi2` (in units
/// of the observation's σ², 5.991: 95 % for 2 degrees of freedom) as outliers, which later adjustments skip.
/// Observations a camera cannot project at the start (a landmark behind it) are marked outliers before the solve; a
/// landmark left with fewer than two observations in the chosen part is not adjusted (its depth would be free).
#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Core>

#include "rayslam/ba/bundle_problem.hpp"
#include "rayslam/core/error.hpp"
#include "rayslam/lie/se3.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/solve/nonlinear_solver.hpp"
#include "rayslam/solve/schur_solver.hpp"

namespace rayslam {
namespace ba {

struct MapObservation {
  int keyframe = 0, sensor = 0, point = 0;
  Eigen::Vector2d uv = Eigen::Vector2d::Zero();
  double weight = 1.0;  ///< 1/σ² (px⁻²)
  bool inlier = true;
};

template <class Cam>
struct BundleMap {
  std::vector<Cam> sensors;          ///< the rig's camera models (fixed intrinsics)
  std::vector<lie::SE3d> T_BC;       ///< each camera's pose in the rig (body) frame
  std::vector<lie::SE3d> T_WB;       ///< keyframes
  std::vector<Eigen::Vector3d> points;
  std::vector<MapObservation> observations;

  int add_keyframe(const lie::SE3d& T) {
    T_WB.push_back(T);
    return int(T_WB.size()) - 1;
  }
  int add_point(const Eigen::Vector3d& X) {
    RAYSLAM_CHECK(X.allFinite(), "BundleMap: a non-finite point");
    points.push_back(X);
    return int(points.size()) - 1;
  }
  void add_observation(int keyframe, int sensor, int point, const Eigen::Vector2d& uv, double weight = 1.0) {
    RAYSLAM_CHECK(keyframe >= 0 && keyframe < int(T_WB.size()) && sensor >= 0 && sensor < int(sensors.size()) &&
                      point >= 0 && point < int(points.size()),
                  "BundleMap: an observation of keyframe " << keyframe << ", camera " << sensor << ", point " << point
                                                           << " outside " << T_WB.size() << ", " << sensors.size()
                                                           << ", " << points.size());
    RAYSLAM_CHECK(uv.allFinite() && std::isfinite(weight) && weight > 0, "BundleMap: a non-finite pixel or weight");
    observations.push_back({keyframe, sensor, point, uv, weight, true});
  }
};

struct BundleAdjustmentOptions {
  solve::SolverOptions solver = [] {
    solve::SolverOptions o;
    o.method = solve::Method::levenberg_marquardt;
    o.max_iterations = 20;
    o.relative_decrease = 1e-6;
    return o;
  }();
  solve::LinearSolverKind linear = solve::default_linear_solver();
  double outlier_chi2 = 5.991;
};

struct BundleAdjustmentReport {
  solve::SolveSummary summary;
  int free_keyframes = 0, fixed_keyframes = 0, points = 0, observations = 0;
  int new_outliers = 0;  ///< observations marked outliers by this run
};

namespace detail {

/// Solves the part of `map` given by the keyframe roles (free / fixed / absent) and the free points.
template <class Cam, class Loss>
BundleAdjustmentReport adjust(BundleMap<Cam>& map, const std::vector<int>& role,  // 0 absent, 1 fixed, 2 free
                              const std::vector<bool>& point_free, const Loss& loss,
                              const BundleAdjustmentOptions& opt) {
  RAYSLAM_CHECK(map.sensors.size() == map.T_BC.size() && !map.sensors.empty(),
                "bundle adjustment: " << map.sensors.size() << " camera models and " << map.T_BC.size()
                                      << " extrinsics");
  BundleAdjustmentReport rep;
  const int S = int(map.sensors.size());
  std::vector<int> kf_index(map.T_WB.size(), -1), pt_index(map.points.size(), -1);
  BundleState<Cam> x;
  std::vector<bool> fixed_kf;
  for (std::size_t k = 0; k < map.T_WB.size(); ++k)
    if (role[k] > 0) {
      kf_index[k] = int(x.T_CW.size());
      x.T_CW.push_back(map.T_WB[k].inverse());
      for (int s = 0; s < S; ++s) x.cameras.push_back(map.sensors[std::size_t(s)]);
      fixed_kf.push_back(role[k] == 1);
      (role[k] == 1 ? rep.fixed_keyframes : rep.free_keyframes) += 1;
    }
  std::vector<lie::SE3d> T_CB;
  for (const auto& T : map.T_BC) T_CB.push_back(T.inverse());
  // The observations inside the part: inliers between a chosen keyframe and a requested point, projectable at the
  // start; a point keeps its place only with two or more of them (one view leaves its depth free).
  std::vector<int> candidates, count(map.points.size(), 0);
  for (std::size_t i = 0; i < map.observations.size(); ++i) {
    MapObservation& m = map.observations[i];
    if (!m.inlier || kf_index[std::size_t(m.keyframe)] < 0 || !point_free[std::size_t(m.point)]) continue;
    const Eigen::Vector3d P = T_CB[std::size_t(m.sensor)].act(
        x.T_CW[std::size_t(kf_index[std::size_t(m.keyframe)])].act(map.points[std::size_t(m.point)]));
    if (!map.sensors[std::size_t(m.sensor)].valid_point(P)) {
      m.inlier = false, ++rep.new_outliers;
      continue;
    }
    candidates.push_back(int(i));
    ++count[std::size_t(m.point)];
  }
  for (std::size_t p = 0; p < map.points.size(); ++p)
    if (count[p] >= 2) pt_index[p] = int(x.X.size()), x.X.push_back(map.points[p]);
  std::vector<Observation> obs;
  std::vector<int> source;
  for (int i : candidates) {
    const MapObservation& m = map.observations[std::size_t(i)];
    if (pt_index[std::size_t(m.point)] < 0) continue;
    obs.push_back({kf_index[std::size_t(m.keyframe)], pt_index[std::size_t(m.point)], m.uv, m.weight, m.sensor});
    source.push_back(i);
  }
  rep.points = int(x.X.size());
  rep.observations = int(obs.size());
  if (obs.empty() || rep.free_keyframes + rep.points == 0) return rep;
  using Problem = BundleProblem<Cam, Loss>;
  Problem problem(int(x.T_CW.size()), obs, fixed_kf, std::vector<bool>(x.X.size(), false), loss,
                  Problem::Intrinsics::Zero(), T_CB);
  typename Problem::System sys;
  problem.structure(sys);
  solve::SchurSolver<6> solver(opt.linear);
  rep.summary = solve::minimize(problem, x, sys, solver, opt.solver);
  if (!std::isfinite(rep.summary.final_cost)) return rep;
  for (std::size_t k = 0; k < map.T_WB.size(); ++k)
    if (role[k] == 2) map.T_WB[k] = x.T_CW[std::size_t(kf_index[k])].inverse();
  for (std::size_t p = 0; p < map.points.size(); ++p)
    if (pt_index[p] >= 0) map.points[p] = x.X[std::size_t(pt_index[p])];
  for (std::size_t k = 0; k < obs.size(); ++k) {
    const Eigen::Vector2d r = problem.residual(x, int(k));  // √w·(π − u)
    if (!(r.squaredNorm() <= opt.outlier_chi2)) {
      map.observations[std::size_t(source[k])].inlier = false;
      ++rep.new_outliers;
    }
  }
  return rep;
}

}  // namespace detail

/// The `window` newest keyframes free, their co-observing keyframes pinned, their landmarks free.
template <class Cam, class Loss = robust::Huber<double>>
BundleAdjustmentReport local_bundle_adjustment(BundleMap<Cam>& map, int window, const Loss& loss = Loss{},
                                               const BundleAdjustmentOptions& opt = {}) {
  RAYSLAM_CHECK(window >= 1, "local_bundle_adjustment: window " << window);
  const int K = int(map.T_WB.size());
  std::vector<int> role(std::size_t(K), 0);
  for (int k = std::max(0, K - window); k < K; ++k) role[std::size_t(k)] = 2;
  std::vector<bool> point_free(map.points.size(), false);
  for (const auto& m : map.observations)
    if (m.inlier && role[std::size_t(m.keyframe)] == 2) point_free[std::size_t(m.point)] = true;
  bool anchored = false;
  for (const auto& m : map.observations)
    if (m.inlier && point_free[std::size_t(m.point)] && role[std::size_t(m.keyframe)] == 0) role[std::size_t(m.keyframe)] = 1;
  for (int k = 0; k < K; ++k) anchored = anchored || role[std::size_t(k)] == 1;
  if (!anchored && K > 0) role[std::size_t(std::max(0, K - window))] = 1;  // the map's start: pin the oldest
  return detail::adjust(map, role, point_free, loss, opt);
}

/// Every keyframe and landmark free but the first keyframe.
template <class Cam, class Loss = robust::Huber<double>>
BundleAdjustmentReport global_bundle_adjustment(BundleMap<Cam>& map, const Loss& loss = Loss{},
                                                const BundleAdjustmentOptions& opt = {}) {
  std::vector<int> role(map.T_WB.size(), 2);
  if (!role.empty()) role[0] = 1;
  std::vector<bool> point_free(map.points.size(), false);
  for (const auto& m : map.observations)
    if (m.inlier) point_free[std::size_t(m.point)] = true;
  return detail::adjust(map, role, point_free, loss, opt);
}

}  // namespace ba
}  // namespace rayslam
