#pragma once
/// \file refine_point.hpp
/// A landmark refined on the reprojection error, a problem for the one driver (solve/nonlinear_solver.hpp):
///   F(X) = ½ Σ_i ρ(w_i·‖π_i(T_CW,i·X) − uv_i‖²),
/// over any image camera (camera::is_image_camera), each view with its own camera, pose and weight (1/σ² in px⁻²),
/// with a robust loss of robust/loss.hpp. A step that leaves a camera's valid region has infinite cost and is
/// rejected (Levenberg–Marquardt then damps more). The result's status is the driver's, then cheirality and parallax
/// as in triangulation.hpp.
#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Core>

#include "rayslam/camera/camera.hpp"
#include "rayslam/core/error.hpp"
#include "rayslam/geometry/triangulation.hpp"
#include "rayslam/lie/se3.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/solve/nonlinear_solver.hpp"
#include "rayslam/solve/small_dense_system.hpp"

namespace rayslam {
namespace geometry {

/// One view of a landmark: the camera, its pose T_WC, the observed pixel and its weight.
template <class Cam>
struct PointObservation {
  const Cam* camera = nullptr;
  lie::SE3d T_WC;
  Eigen::Vector2d uv = Eigen::Vector2d::Zero();
  double weight = 1.0;
};

template <class Cam, class Loss>
class PointRefinementProblem {
  static_assert(camera::is_image_camera_v<Cam>, "refine_point: Cam must be an image camera (camera/camera.hpp)");
  static_assert(std::is_same<typename Cam::Scalar, double>::value, "refine_point: the camera must be in double");

 public:
  using State = Eigen::Vector3d;
  using System = solve::SmallDenseSystem<3>;

  PointRefinementProblem(const std::vector<PointObservation<Cam>>& obs, const Loss& loss) : obs_(obs), loss_(loss) {
    T_CW_.reserve(obs.size());
    for (const auto& o : obs) {
      RAYSLAM_CHECK(o.camera, "refine_point: an observation has no camera");
      RAYSLAM_CHECK(std::isfinite(o.weight) && o.weight > 0, "refine_point: weight " << o.weight << " is not positive");
      T_CW_.push_back(o.T_WC.inverse());
    }
  }

  void structure(System& s) const { s.clear(); }

  double linearize(const State& X, System& s) { return evaluate(X, &s); }
  double cost(const State& X) { return evaluate(X, nullptr); }
  void retract(State& X, const Eigen::VectorXd& d, const System&) const { X += d.head<3>(); }

 private:
  double evaluate(const State& X, System* s) const {
    if (s) s->clear();
    double F = 0;
    for (std::size_t i = 0; i < obs_.size(); ++i) {
      const auto& o = obs_[i];
      const Eigen::Vector3d Xc = T_CW_[i].act(X);
      if (!o.camera->valid_point(Xc)) return std::numeric_limits<double>::infinity();
      typename Cam::ProjectJacobian J;
      const Eigen::Vector2d r = o.camera->project(Xc, s ? &J : nullptr) - o.uv;
      const double sq = o.weight * r.squaredNorm();
      const auto l = loss_(sq);
      F += 0.5 * l.rho;
      if (s) {
        const Eigen::Matrix<double, 2, 3> Jx = J * T_CW_[i].rotation_matrix();
        s->add<2>(Jx, r, o.weight * l.d1);
      }
    }
    return F;
  }

  const std::vector<PointObservation<Cam>>& obs_;
  Loss loss_;
  std::vector<lie::SE3d> T_CW_;
};

struct RefinedPoint {
  Eigen::Vector3d X = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  Status status = Status::invalid_input;  ///< the driver's, or cheirality / parallax after it
  double parallax = 0;
  solve::SolveSummary summary;
};

/// Refines X0 (e.g. triangulate_dlt's point) on the reprojection error of `obs` (at least two views), by
/// Levenberg–Marquardt unless `opt` names another method; an unset opt.absolute_cost becomes 1e-18·Σw (residuals of
/// about 1e-9 px: exact data stops there).
template <class Cam, class Loss = robust::NoLoss<double>>
RefinedPoint refine_point(const std::vector<PointObservation<Cam>>& obs, const Eigen::Vector3d& X0,
                          const Loss& loss = Loss(), const TriangulationParams<double>& prm = {},
                          solve::SolverOptions opt = {}) {
  RefinedPoint out;
  if (obs.size() < 2) {
    out.status = Status::degenerate;
    return out;
  }
  if (!X0.allFinite()) return out;
  if (opt.method == solve::Method::gauss_newton) opt.method = solve::Method::levenberg_marquardt;
  if (opt.absolute_cost == 0) {  // exact data: stop at residuals of about 1e-9 px instead of chasing rounding
    double w = 0;
    for (const auto& o : obs) w += o.weight;
    opt.absolute_cost = 1e-18 * w;
  }
  PointRefinementProblem<Cam, Loss> problem(obs, loss);
  out.X = X0;
  out.summary = solve::minimize_small(problem, out.X, opt);
  out.status = out.summary.status;
  if (out.status != Status::ok) return out;
  std::vector<Eigen::Vector3d> c, d;
  for (const auto& o : obs) {
    c.push_back(o.T_WC.translation());
    d.push_back(o.T_WC.so3().act(o.T_WC.inverse().act(out.X)));  // the ray towards the point: in front iff z > 0
  }
  Triangulated<double> t;
  t.X = out.X;
  // Cheirality in each camera's own terms (valid_point held at the optimum); parallax over the views.
  detail::judge(t, c.data(), d.data(), int(obs.size()), prm);
  out.status = t.status;
  out.parallax = t.parallax;
  return out;
}

}  // namespace geometry
}  // namespace rayslam
