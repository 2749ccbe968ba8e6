#pragma once
/// \file bal_bundle.hpp
/// A BAL problem (io/bal.hpp) as bundle adjustment (ba/bundle_problem.hpp) and back.
/// BAL's camera looks down −z with the image y axis up; rayslam's cameras look down +z with y down. The two differ by
/// the rotation F = diag(1, −1, −1) (π about x): P' = F·P, so T'_CW = F·T_CW, and BAL's pixel (u, v) is (u, −v) here.
/// BAL's f, k₁, k₂ then are a radial–tangential camera with fx = fy = f, cx = cy = 0, k₁, k₂ (camera/radial_tangential.hpp),
/// and its free intrinsics are K = 3 parameters tied by bal_intrinsics(): f moves fx and fy together.
/// The objective is BAL's (and Ceres's BAL example's): ½Σ‖π − u‖² in pixels, projecting through any non-zero depth
/// (BundleProblem::check_validity = false).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

#include "rayslam/ba/bundle_problem.hpp"
#include "rayslam/camera/radial_tangential.hpp"
#include "rayslam/core/error.hpp"
#include "rayslam/io/bal.hpp"
#include "rayslam/lie/se3.hpp"
#include "rayslam/lie/so3.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/solve/nonlinear_solver.hpp"
#include "rayslam/solve/schur_pcg_solver.hpp"
#include "rayslam/solve/schur_solver.hpp"

namespace rayslam {
namespace ba {

using BalCameraModel = camera::RadialTangential<double>;
using BalState = BundleState<BalCameraModel>;

struct BalBundle {
  BalState state;
  std::vector<Observation> observations;  ///< unit weights, pixels in rayslam's convention (v negated)
};

/// A: θ = (f, k₁, k₂) → (fx, fy, cx, cy, k₁, k₂, p₁, p₂, k₃).
inline IntrinsicsMap<BalCameraModel, 3> bal_intrinsics() {
  IntrinsicsMap<BalCameraModel, 3> A = IntrinsicsMap<BalCameraModel, 3>::Zero();
  A(0, 0) = A(1, 0) = 1;
  A(4, 1) = 1;
  A(5, 2) = 1;
  return A;
}

namespace detail {
inline const Eigen::Matrix3d& bal_flip() {
  static const Eigen::Matrix3d F = Eigen::Vector3d(1, -1, -1).asDiagonal();
  return F;
}
}  // namespace detail

/// BAL's camera for a pose T_CW of rayslam's convention (+z forward, y down) with BAL's f, k₁, k₂.
inline io::BalCamera bal_camera(const lie::SE3d& T_CW, double f, double k1, double k2) {
  const Eigen::Matrix3d& F = detail::bal_flip();
  io::BalCamera c;
  c.rotation = lie::SO3d::from_matrix(F * T_CW.rotation_matrix()).log();
  c.translation = F * T_CW.translation();
  c.f = f, c.k1 = k1, c.k2 = k2;
  return c;
}

inline BalBundle bundle_from_bal(const io::BalProblem& bp) {
  BalBundle b;
  const Eigen::Matrix3d& F = detail::bal_flip();
  for (const io::BalCamera& c : bp.cameras) {
    RAYSLAM_CHECK(c.rotation.allFinite() && c.translation.allFinite() && std::isfinite(c.f) && c.f > 0 &&
                      std::isfinite(c.k1) && std::isfinite(c.k2),
                  "bundle_from_bal: a camera with a non-finite parameter or a non-positive focal length");
    const lie::SO3d R = lie::SO3d::exp(c.rotation);
    b.state.T_CW.push_back(lie::SE3d(lie::SO3d::from_matrix(F * R.matrix()), F * c.translation));
    BalCameraModel cam;
    typename BalCameraModel::Params p;
    p << c.f, c.f, 0, 0, c.k1, c.k2, 0, 0, 0;
    cam.set_params(p);
    b.state.cameras.push_back(cam);
  }
  b.state.X = bp.points;
  b.observations.reserve(bp.observations.size());
  for (const io::BalObservation& o : bp.observations)
    b.observations.push_back({o.camera, o.point, Eigen::Vector2d(o.uv.x(), -o.uv.y()), 1.0});
  return b;
}

/// `bp` with its cameras and points replaced by the state's (the observations kept). The state's cameras must have
/// fx = fy and no principal point, tangential terms or k₃ (what bal_intrinsics() can reach).
inline io::BalProblem bal_from_bundle(const BalState& x, io::BalProblem bp) {
  RAYSLAM_CHECK(x.T_CW.size() == bp.cameras.size() && x.cameras.size() == bp.cameras.size() &&
                    x.X.size() == bp.points.size(),
                "bal_from_bundle: a state of " << x.T_CW.size() << " cameras and " << x.X.size() << " points for "
                                               << bp.cameras.size() << " and " << bp.points.size());
  for (std::size_t i = 0; i < bp.cameras.size(); ++i) {
    const BalCameraModel& m = x.cameras[i];
    RAYSLAM_CHECK(m.fx == m.fy && m.cx == 0 && m.cy == 0 && m.p1 == 0 && m.p2 == 0 && m.k3 == 0,
                  "bal_from_bundle: camera " << i << " is not a BAL camera (fx = fy, no centre, p or k3 terms)");
    bp.cameras[i] = bal_camera(x.T_CW[i], m.fx, m.k1, m.k2);
  }
  bp.points = x.X;
  return bp;
}

/// BAL's cost ½Σ‖π − u‖² of a problem as read (the reference the conversion must reproduce).
inline double bal_cost(const io::BalProblem& bp) {
  double F = 0;
  for (const io::BalObservation& o : bp.observations)
    F += 0.5 * (io::bal_project(bp.cameras[std::size_t(o.camera)], bp.points[std::size_t(o.point)]) - o.uv).squaredNorm();
  return F;
}

struct BalSolveOptions {
  solve::SolverOptions solver = [] {
    solve::SolverOptions o;
    o.method = solve::Method::levenberg_marquardt;
    return o;
  }();
  solve::LinearSolverKind linear = solve::default_linear_solver();  ///< factorises the reduced camera system, or
  bool iterative = false;                                            ///< PCG on it (solve/schur_pcg_solver.hpp)
  solve::SchurPcgOptions pcg;
  bool optimize_intrinsics = true;                                   ///< f, k₁, k₂ per camera (BAL's problem)
  /// Pin what the data cannot determine — a camera with no observations, a point seen by fewer than two — instead
  /// of leaving it to the damping (Gauss–Newton would find H singular).
  bool pin_unconstrained = true;
};

struct BalSolution {
  io::BalProblem problem;  ///< the input with the solved cameras and points
  solve::SolveSummary summary;
  double time_s = 0;  ///< structure, analysis and the solve (the conversions excluded)
  int pinned_cameras = 0, pinned_points = 0;  ///< by pin_unconstrained
};

/// Solves a BAL problem as Ceres's BAL example does (every camera and point free, the gauge left to the damping),
/// with BAL's objective and the chosen robust loss, its observations evaluated under `policy`.
template <class Loss = robust::NoLoss<double>, class Policy = exec::Seq>
BalSolution solve_bal(const io::BalProblem& bp, const BalSolveOptions& opt = {}, const Loss& loss = {},
                      const Policy& policy = Policy()) {
  BalBundle b = bundle_from_bal(bp);
  std::vector<bool> fixed_c(bp.cameras.size(), false), fixed_p(bp.points.size(), false);
  BalSolution out;
  if (opt.pin_unconstrained) {
    std::vector<int> cam_obs(bp.cameras.size(), 0);
    std::vector<std::vector<int>> point_cams(bp.points.size());
    for (const auto& o : bp.observations) {
      ++cam_obs[std::size_t(o.camera)];
      auto& pc = point_cams[std::size_t(o.point)];
      if (std::find(pc.begin(), pc.end(), o.camera) == pc.end()) pc.push_back(o.camera);
    }
    for (std::size_t i = 0; i < fixed_c.size(); ++i)
      if (cam_obs[i] == 0) fixed_c[i] = true, ++out.pinned_cameras;
    for (std::size_t p = 0; p < fixed_p.size(); ++p)
      if (point_cams[p].size() < 2) fixed_p[p] = true, ++out.pinned_points;
  }
  const auto t0 = std::chrono::steady_clock::now();
  auto run = [&](auto& problem) {
    problem.check_validity = false;
    typename std::decay_t<decltype(problem)>::System sys;
    problem.structure(sys);
    constexpr int Dc = std::decay_t<decltype(problem)>::camera_dof;
    if (opt.iterative) {
      solve::SchurPcgSolver<Dc> solver(opt.pcg);
      out.summary = solve::minimize(problem, b.state, sys, solver, opt.solver);
    } else {
      solve::SchurSolver<Dc, Policy> solver(opt.linear, policy);
      out.summary = solve::minimize(problem, b.state, sys, solver, opt.solver);
    }
  };
  if (opt.optimize_intrinsics) {
    BundleProblem<BalCameraModel, Loss, 3, Policy> problem(int(bp.cameras.size()), b.observations, fixed_c, fixed_p,
                                                           loss, bal_intrinsics(), {}, policy);
    run(problem);
  } else {
    BundleProblem<BalCameraModel, Loss, 0, Policy> problem(int(bp.cameras.size()), b.observations, fixed_c, fixed_p,
                                                           loss, {}, {}, policy);
    run(problem);
  }
  out.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  out.problem = bal_from_bundle(b.state, bp);
  return out;
}

}  // namespace ba
}  // namespace rayslam
