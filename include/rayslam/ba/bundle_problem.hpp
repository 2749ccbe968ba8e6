#pragma once
/// \file bundle_problem.hpp
/// Bundle adjustment as a problem for the one driver (solve/nonlinear_solver.hpp) on the Schur system
/// (solve/schur_system.hpp): camera poses T_CW on SE(3) (left update, se3.hpp's tangent order: translation first) and
/// Euclidean world points, each observation u = π(R·X + t) of an image camera with its weight and the robust loss:
///   F = ½ Σ_k ρ(w_k·‖π_k(T_{c(k)}·X_{p(k)}) − u_k‖²).
/// Per observation, with P = R·X + t and J_π = ∂π/∂P:  ∂r/∂δ_c = J_π·[I | −P^],  ∂r/∂X = J_π·R;  IRLS weight w·ρ'.
/// Cameras and points can be pinned (the gauge, a local window's boundary); intrinsics are fixed here.
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "rayslam/camera/camera.hpp"
#include "rayslam/core/error.hpp"
#include "rayslam/lie/details.hpp"
#include "rayslam/lie/se3.hpp"
#include "rayslam/solve/schur_system.hpp"

namespace rayslam {
namespace ba {

struct Observation {
  int camera = 0;  ///< index into the cameras (poses)
  int point = 0;   ///< index into the points
  Eigen::Vector2d uv = Eigen::Vector2d::Zero();
  double weight = 1.0;  ///< information (1/σ²)
};

struct BundleState {
  std::vector<lie::SE3d> T_CW;
  std::vector<Eigen::Vector3d> X;
};

/// `models[c]`: the image camera of pose c (copies; any camera of camera/ in double).
template <class Cam, class Loss>
class BundleProblem {
  static_assert(camera::is_image_camera_v<Cam>, "BundleProblem: Cam must be an image camera (camera/camera.hpp)");

 public:
  using State = BundleState;
  using System = solve::SchurSystem<6>;

  BundleProblem(std::vector<Cam> models, std::vector<Observation> obs, std::vector<bool> fixed_cameras,
                std::vector<bool> fixed_points, const Loss& loss)
      : cams_(std::move(models)), obs_(std::move(obs)), fixed_c_(std::move(fixed_cameras)),
        fixed_p_(std::move(fixed_points)), loss_(loss) {
    for (const Observation& o : obs_) {
      RAYSLAM_CHECK(o.camera >= 0 && o.camera < int(cams_.size()),
                    "BundleProblem: observation of camera " << o.camera << " outside " << cams_.size());
      RAYSLAM_CHECK(o.point >= 0 && o.point < int(fixed_p_.size()),
                    "BundleProblem: observation of point " << o.point << " outside " << fixed_p_.size());
      RAYSLAM_CHECK(std::isfinite(o.weight) && o.weight > 0, "BundleProblem: weight " << o.weight);
    }
    RAYSLAM_CHECK(fixed_c_.size() == cams_.size(),
                  "BundleProblem: " << fixed_c_.size() << " camera flags for " << cams_.size() << " cameras");
  }

  void structure(System& s) const {
    std::vector<std::pair<int, int>> links;
    links.reserve(obs_.size());
    for (const Observation& o : obs_) links.push_back({o.camera, o.point});
    s.set_structure(int(cams_.size()), int(fixed_p_.size()), links, {}, fixed_c_, fixed_p_);
  }
  double linearize(const State& x, System& s) { return evaluate(x, &s); }
  double cost(const State& x) { return evaluate(x, nullptr); }
  void retract(State& x, const Eigen::VectorXd& d, const System& s) const {
    for (std::size_t c = 0; c < x.T_CW.size(); ++c) {
      const int o = s.offset(int(c));
      if (o < 0) continue;
      x.T_CW[c] = lie::SE3d::exp(d.segment<6>(o)) * x.T_CW[c];
      x.T_CW[c].normalize();
    }
    for (std::size_t p = 0; p < x.X.size(); ++p) {
      const int o = s.offset(int(cams_.size() + p));
      if (o >= 0) x.X[p] += d.segment<3>(o);
    }
  }

  const std::vector<Observation>& observations() const { return obs_; }

 private:
  double evaluate(const State& x, System* s) const {
    RAYSLAM_CHECK(x.T_CW.size() == cams_.size() && x.X.size() == fixed_p_.size(),
                  "BundleProblem: a state of " << x.T_CW.size() << " poses and " << x.X.size() << " points for "
                                               << cams_.size() << " and " << fixed_p_.size());
    if (s) s->clear();
    double F = 0;
    typename Cam::ProjectJacobian Jpi;
    for (const Observation& o : obs_) {
      const lie::SE3d& T = x.T_CW[std::size_t(o.camera)];
      const Eigen::Matrix3d R = T.rotation_matrix();
      const Eigen::Vector3d P = R * x.X[std::size_t(o.point)] + T.translation();
      const Cam& cam = cams_[std::size_t(o.camera)];
      // A point that leaves a camera's valid region has no residual there: the cost is +∞ (the driver rejects the
      // step) rather than a silently dropped term.
      if (!cam.valid_point(P)) return std::numeric_limits<double>::infinity();
      const Eigen::Vector2d r = cam.project(P, s ? &Jpi : nullptr) - o.uv;
      if (!r.allFinite()) return std::numeric_limits<double>::infinity();
      const auto l = loss_(o.weight * r.squaredNorm());
      F += 0.5 * l.rho;
      if (!s) continue;
      const Eigen::Matrix<double, 2, 3> J = Jpi;
      Eigen::Matrix<double, 2, 6> Jc;
      Jc.leftCols<3>() = J;
      Jc.rightCols<3>() = J * -lie::details::hat3(P);
      const Eigen::Matrix<double, 2, 3> Jx = J * R;
      const double w = o.weight * l.d1;
      s->add_cameras(o.camera, o.camera, w * Jc.transpose() * Jc);
      s->add_point(o.point, w * Jx.transpose() * Jx);
      s->add_cross(o.camera, o.point, w * Jc.transpose() * Jx);
      s->add_camera_gradient(o.camera, w * Jc.transpose() * r);
      s->add_point_gradient(o.point, w * Jx.transpose() * r);
    }
    return F;
  }

  std::vector<Cam> cams_;
  std::vector<Observation> obs_;
  std::vector<bool> fixed_c_, fixed_p_;
  Loss loss_;
};

}  // namespace ba
}  // namespace rayslam
