#pragma once
/// \file pose_refinement.hpp
/// A camera pose T_CW refined on its observations of known world points, a problem for the one driver
/// (solve/nonlinear_solver.hpp) on SE(3) with the left update T ← Exp(δ)·T (tangent [τ, ω], DESIGN.md):
///   F(T) = ½ Σ_i ρ(w_i·‖r_i(T·X_i)‖²).
/// The residual r_i of a camera-frame point is a model of this file:
///  * ReprojectionResidual<Cam>: the pixel error π(P) − uv_i of an image camera (camera::is_image_camera), the
///    maximum-likelihood error for pixel noise (weights 1/σ² in px⁻²);
///  * BearingResidual: the tangent-plane error of a unit bearing, (u_i·P, w_i·P)/(f_i·P) with (u_i, w_i) ⟂ f_i — the
///    image error of a pinhole looking along f_i with unit focal length, for any central camera.
/// A residual model provides size(), weight(i) and `bool evaluate(i, P, r, J_r_P)` (false: P cannot be seen, e.g.
/// behind the camera); is_pose_residual<R> checks it. A step that makes an observation unseeable has infinite cost
/// and is rejected (Levenberg–Marquardt then damps more).
#include <cmath>
#include <limits>
#include <type_traits>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "rayslam/camera/camera.hpp"
#include "rayslam/core/error.hpp"
#include "rayslam/geometry/epnp.hpp"
#include "rayslam/lie/se3.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/solve/nonlinear_solver.hpp"
#include "rayslam/solve/small_dense_system.hpp"

namespace rayslam {
namespace geometry {

using Matrix23d = Eigen::Matrix<double, 2, 3>;

template <class Cam>
class ReprojectionResidual {
  static_assert(camera::is_image_camera_v<Cam>, "ReprojectionResidual: Cam must be an image camera (camera/camera.hpp)");
  static_assert(std::is_same<typename Cam::Scalar, double>::value, "ReprojectionResidual: the camera must be in double");

 public:
  /// weights: empty (all 1) or one per observation.
  ReprojectionResidual(const Cam& cam, const std::vector<Eigen::Vector2d>& uv, std::vector<double> weights = {})
      : cam_(cam), uv_(uv), w_(std::move(weights)) {
    RAYSLAM_CHECK(w_.empty() || w_.size() == uv.size(),
                  "ReprojectionResidual: " << w_.size() << " weights for " << uv.size() << " observations");
    for (double w : w_) RAYSLAM_CHECK(std::isfinite(w) && w > 0, "ReprojectionResidual: weight " << w << " is not positive");
  }
  int size() const { return int(uv_.size()); }
  double weight(int i) const { return w_.empty() ? 1.0 : w_[std::size_t(i)]; }
  bool evaluate(int i, const Eigen::Vector3d& P, Eigen::Vector2d* r, Matrix23d* J) const {
    if (!cam_.valid_point(P)) return false;
    typename Cam::ProjectJacobian Jp;
    *r = cam_.project(P, J ? &Jp : nullptr) - uv_[std::size_t(i)];
    if (J) *J = Jp;
    return r->allFinite();
  }
  const Cam& camera() const { return cam_; }

 private:
  const Cam& cam_;
  const std::vector<Eigen::Vector2d>& uv_;
  std::vector<double> w_;
};

class BearingResidual {
 public:
  explicit BearingResidual(const std::vector<Eigen::Vector3d>& bearings, std::vector<double> weights = {})
      : w_(std::move(weights)) {
    RAYSLAM_CHECK(w_.empty() || w_.size() == bearings.size(),
                  "BearingResidual: " << w_.size() << " weights for " << bearings.size() << " bearings");
    f_.reserve(bearings.size());
    for (const auto& b : bearings) {
      Frame fr;
      fr.f = b.normalized();  // a zero or non-finite bearing stays non-finite: every evaluation fails
      if (fr.f.allFinite()) detail::tangent_basis(fr.f, &fr.u, &fr.w);
      f_.push_back(fr);
    }
  }
  int size() const { return int(f_.size()); }
  double weight(int i) const { return w_.empty() ? 1.0 : w_[std::size_t(i)]; }
  bool evaluate(int i, const Eigen::Vector3d& P, Eigen::Vector2d* r, Matrix23d* J) const {
    const Frame& fr = f_[std::size_t(i)];
    const double z = fr.f.dot(P);
    if (!(z > 0)) return false;
    *r = Eigen::Vector2d(fr.u.dot(P), fr.w.dot(P)) / z;
    if (J) {  // ∂r/∂P = (Q − r·fᵀ)/z, Q = [u w]ᵀ
      J->row(0) = (fr.u - r->x() * fr.f).transpose() / z;
      J->row(1) = (fr.w - r->y() * fr.f).transpose() / z;
    }
    return r->allFinite();
  }
  const Eigen::Vector3d& bearing(int i) const { return f_[std::size_t(i)].f; }

 private:
  struct Frame {
    Eigen::Vector3d f, u, w;
  };
  std::vector<Frame> f_;
  std::vector<double> w_;
};

namespace detail {
template <class R, class = void>
struct is_pose_residual : std::false_type {};
template <class R>
struct is_pose_residual<R, std::void_t<decltype(int(std::declval<const R&>().size())),
                                       decltype(double(std::declval<const R&>().weight(0))),
                                       decltype(bool(std::declval<const R&>().evaluate(
                                           0, std::declval<Eigen::Vector3d>(), std::declval<Eigen::Vector2d*>(),
                                           std::declval<Matrix23d*>())))>> : std::true_type {};
}  // namespace detail
template <class R>
constexpr bool is_pose_residual_v = detail::is_pose_residual<R>::value;

template <class Residual, class Loss>
class PoseRefinementProblem {
  static_assert(is_pose_residual_v<Residual>,
                "PoseRefinementProblem: the residual needs size(), weight(i) and evaluate(i, P, r, J) "
                "(geometry/pose_refinement.hpp)");

 public:
  using State = lie::SE3d;  ///< T_CW
  using System = solve::SmallDenseSystem<6>;

  /// Observations idx[0..n) of `res`, seeing world points X (indexed like res).
  PoseRefinementProblem(const Residual& res, const Eigen::Vector3d* X, const int* idx, int n, const Loss& loss)
      : res_(res), X_(X), idx_(idx), n_(n), loss_(loss) {}

  void structure(System& s) const { s.clear(); }
  double linearize(const State& T, System& s) { return evaluate(T, &s); }
  double cost(const State& T) { return evaluate(T, nullptr); }
  void retract(State& T, const Eigen::VectorXd& d, const System&) const {
    T = lie::SE3d::exp(d.head<6>()) * T;
    T.normalize();
  }

 private:
  double evaluate(const State& T, System* s) const {
    if (s) s->clear();
    double F = 0;
    const Eigen::Matrix3d R = T.rotation_matrix();  // once, not a quaternion rotation per point
    const Eigen::Vector3d t = T.translation();
    Matrix23d Jr;
    Eigen::Vector2d r;
    Eigen::Matrix<double, 2, 6> J;
    for (int k = 0; k < n_; ++k) {
      const int i = idx_ ? idx_[k] : k;
      const Eigen::Vector3d P = R * X_[i] + t;
      if (!res_.evaluate(i, P, &r, s ? &Jr : nullptr)) return std::numeric_limits<double>::infinity();
      const double w = res_.weight(i);
      const auto l = loss_(w * r.squaredNorm());
      F += 0.5 * l.rho;
      if (s) {  // ∂P/∂δ = [I | −P^] under the left update (se3.hpp's act)
        J.leftCols<3>() = Jr;
        J.rightCols<3>() = Jr * -lie::details::hat3(P);
        s->add<2>(J, r, w * l.d1);
      }
    }
    return F;
  }

  const Residual& res_;
  const Eigen::Vector3d* X_;
  const int* idx_;
  int n_;
  Loss loss_;
};

struct RefinedPose {
  lie::SE3d T_CW;
  Status status = Status::invalid_input;  ///< the driver's
  solve::SolveSummary summary;
};

/// Refines T0 on observations idx[0..n) of `res` (idx null: the first n) by opt's method (monotone Gauss–Newton by
/// default: a pose from a minimal solver starts in the basin; Levenberg–Marquardt for far starts); an unset
/// opt.absolute_cost becomes 1e-18·Σw (exact data stops at rounding).
template <class Residual, class Loss = robust::NoLoss<double>>
RefinedPose refine_pose(const Residual& res, const Eigen::Vector3d* X, const int* idx, int n, const lie::SE3d& T0,
                        const Loss& loss = Loss(), solve::SolverOptions opt = {}) {
  RefinedPose out;
  out.T_CW = T0;
  if (n < 3) {
    out.status = Status::too_few_matches;
    return out;
  }
  if (!T0.params().allFinite()) return out;
  if (opt.absolute_cost == 0) {
    double w = 0;
    for (int k = 0; k < n; ++k) w += res.weight(idx ? idx[k] : k);
    opt.absolute_cost = 1e-18 * w;
  }
  PoseRefinementProblem<Residual, Loss> problem(res, X, idx, n, loss);
  out.summary = solve::minimize_small(problem, out.T_CW, opt);
  out.status = out.summary.status;
  return out;
}

}  // namespace geometry
}  // namespace rayslam
