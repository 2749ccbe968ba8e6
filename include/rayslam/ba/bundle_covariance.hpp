#pragma once
/// \file bundle_covariance.hpp
/// Marginal covariances of chosen poses and points of a bundle adjustment at a state (its optimum, usually): the
/// blocks of H⁻¹, H = JᵀWJ the Gauss–Newton information of BundleProblem::evaluate at that state (with a robust
/// loss, the IRLS weights there), by unit-vector solves through the Schur complement (solve/schur_solver.hpp) —
/// never the dense inverse. A pose block is the camera block of the problem: 6 + K (translation, rotation, the K free
/// intrinsics), in se3.hpp's tangent order with the left perturbation of BundleProblem::retract; a point block is
/// 3×3 in world coordinates. Pinned poses and points get zero.
///
/// H must be invertible: the gauge has to be fixed by what is pinned (a pose and the scale — a second pose or a
/// point — for a monocular problem; one pose for a rig or stereo problem whose baseline fixes the scale). A singular
/// H throws rayslam::Error, as an index outside the problem does.
#include <cmath>
#include <vector>

#include <Eigen/Core>

#include "rayslam/core/error.hpp"
#include "rayslam/solve/linear_solver.hpp"
#include "rayslam/solve/nonlinear_solver.hpp"
#include "rayslam/solve/schur_solver.hpp"

namespace rayslam {
namespace ba {

template <int Dc>
struct BundleCovariances {
  std::vector<Eigen::Matrix<double, Dc, Dc>> poses;  ///< one per requested pose, in the order asked
  std::vector<Eigen::Matrix3d> points;              ///< one per requested point, in the order asked
};

/// The marginal covariances of `poses` and `points` of `problem` at `x` (file comment). `kind` factorises the
/// reduced camera system.
template <class Problem>
BundleCovariances<Problem::camera_dof> bundle_covariances(
    Problem& problem, const typename Problem::State& x, const std::vector<int>& poses,
    const std::vector<int>& points, solve::LinearSolverKind kind = solve::default_linear_solver()) {
  constexpr int Dc = Problem::camera_dof;
  const int C = int(x.T_CW.size()), P = int(x.X.size());
  for (int c : poses) RAYSLAM_CHECK(c >= 0 && c < C, "ba::bundle_covariances: pose " << c << " of " << C);
  for (int p : points) RAYSLAM_CHECK(p >= 0 && p < P, "ba::bundle_covariances: point " << p << " of " << P);
  typename Problem::System sys;
  problem.structure(sys);
  const double F = problem.linearize(x, sys);
  RAYSLAM_CHECK(std::isfinite(F), "ba::bundle_covariances: the cost is not finite at this state (a point behind a "
                                  "camera or outside its model?)");
  solve::SchurSolver<Dc> solver(kind);
  solver.analyze(sys);
  RAYSLAM_CHECK(solver.factorize(sys), "ba::bundle_covariances: the information matrix is singular (a variable "
                                       "without usable measurements, or the gauge left free?)");
  BundleCovariances<Dc> out;  // poses and points from the one factorisation
  out.poses = solve::marginal_covariances<Dc>(sys, solver, poses, "ba::bundle_covariances", true);
  std::vector<int> point_vars;
  point_vars.reserve(points.size());
  for (int p : points) point_vars.push_back(C + p);  // the system's variables: cameras, then points
  out.points = solve::marginal_covariances<3>(sys, solver, point_vars, "ba::bundle_covariances", true);
  return out;
}

}  // namespace ba
}  // namespace rayslam
