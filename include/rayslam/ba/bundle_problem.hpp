#pragma once
/// \file bundle_problem.hpp
/// Bundle adjustment as a problem for the one driver (solve/nonlinear_solver.hpp) on the Schur system
/// (solve/schur_system.hpp): camera poses T_CW on SE(3) (left update, se3.hpp's tangent order: translation first),
/// optionally K intrinsic parameters per camera, and Euclidean world points; each observation u = π_θ(R·X + t) of an
/// image camera (camera/camera.hpp) with its weight and the robust loss:
///   F = ½ Σ_k ρ(w_k·‖π_k(T_{c(k)}·X_{p(k)}) − u_k‖²).
/// Per observation, with P = R·X + t:  ∂r/∂δ_T = J_π·[I | −P^],  ∂r/∂X = J_π·R,  ∂r/∂δ_θ = (∂π/∂params)·A;
/// IRLS weight w·ρ'. The free intrinsics θ move the camera's parameters along the columns of A (ParamDim × K):
/// params ← params + A·δθ — a selection (fx, fy, cx, cy, ...), or a tied combination (one focal length for fx and fy,
/// as BAL's cameras have). K = 0 keeps intrinsics fixed. The camera block is then 6 + K: translation, rotation, θ.
/// Cameras and points can be pinned (the gauge, a local window's boundary).
///
/// Rigs: with S sensors of extrinsics T_CB (body → camera; the default is one identity sensor), each pose is the rig
/// body's T_BW and observation k is seen by sensor s(k): P_c = T_CB,s·T_BW·X, so ∂P_c/∂δ_T = R_CB,s·[I | −P_b^] with
/// P_b = T_BW·X. The models are then one per image, state.cameras[pose·S + sensor].
#include <cmath>
#include <limits>
#include <type_traits>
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
  int sensor = 0;       ///< the rig camera that saw it (0 without a rig)
};

/// The variables: one pose per image (T_CW; a rig's body pose T_BW) and one camera model per image (pose·S + sensor
/// for S rig sensors), the world points. With K = 0 the models are constants.
template <class Cam>
struct BundleState {
  std::vector<lie::SE3d> T_CW;
  std::vector<Cam> cameras;
  std::vector<Eigen::Vector3d> X;
};

/// How the K free intrinsics map onto a camera's parameters (the columns of A); K = 0: none.
template <class Cam, int K>
using IntrinsicsMap = Eigen::Matrix<double, Cam::ParamDim, K>;

template <class Cam, class Loss, int K = 0>
class BundleProblem {
  static_assert(camera::is_image_camera_v<Cam>, "BundleProblem: Cam must be an image camera (camera/camera.hpp)");
  static_assert(std::is_same<typename Cam::Scalar, double>::value, "BundleProblem: Cam must be a double camera");
  static_assert(K >= 0 && K <= Cam::ParamDim, "BundleProblem: K free intrinsics, 0 <= K <= Cam::ParamDim");

 public:
  static constexpr int camera_dof = 6 + K;
  using State = BundleState<Cam>;
  using System = solve::SchurSystem<camera_dof>;
  using Intrinsics = IntrinsicsMap<Cam, K>;

  /// `num_cameras` poses, `fixed_points.size()` points; `intrinsics`: A (ignored for K = 0); `T_CB`: the rig's
  /// sensor extrinsics (empty: one sensor, the pose's own camera).
  BundleProblem(int num_cameras, std::vector<Observation> obs, std::vector<bool> fixed_cameras,
                std::vector<bool> fixed_points, const Loss& loss, const Intrinsics& intrinsics = Intrinsics::Zero(),
                std::vector<lie::SE3d> T_CB = {})
      : C_(num_cameras), obs_(std::move(obs)), fixed_c_(std::move(fixed_cameras)), fixed_p_(std::move(fixed_points)),
        loss_(loss), A_(intrinsics), T_CB_(std::move(T_CB)) {
    RAYSLAM_CHECK(C_ >= 0, "BundleProblem: " << C_ << " cameras");
    if (T_CB_.empty()) T_CB_.push_back(lie::SE3d());
    rig_ = T_CB_.size() > 1 || T_CB_[0].log().norm() > 0;
    RAYSLAM_CHECK(K == 0 || T_CB_.size() == 1,
                  "BundleProblem: free intrinsics need one sensor per pose (the camera block holds one set)");
    for (const auto& T : T_CB_) RAYSLAM_CHECK(T.params().allFinite(), "BundleProblem: a non-finite extrinsic");
    for (const Observation& o : obs_) {
      RAYSLAM_CHECK(o.sensor >= 0 && o.sensor < int(T_CB_.size()),
                    "BundleProblem: observation by sensor " << o.sensor << " of " << T_CB_.size());
      RAYSLAM_CHECK(o.camera >= 0 && o.camera < C_, "BundleProblem: observation of camera " << o.camera << " outside "
                                                                                           << C_);
      RAYSLAM_CHECK(o.point >= 0 && o.point < int(fixed_p_.size()),
                    "BundleProblem: observation of point " << o.point << " outside " << fixed_p_.size());
      RAYSLAM_CHECK(std::isfinite(o.weight) && o.weight > 0, "BundleProblem: weight " << o.weight);
      RAYSLAM_CHECK(o.uv.allFinite(), "BundleProblem: observation (" << o.uv.transpose() << ") is not finite");
    }
    RAYSLAM_CHECK(int(fixed_c_.size()) == C_, "BundleProblem: " << fixed_c_.size() << " camera flags for " << C_
                                                                << " cameras");
    RAYSLAM_CHECK(A_.allFinite(), "BundleProblem: the intrinsics map is not finite");
  }

  /// Points behind a camera or outside its model's valid region make the cost +∞ (the default), or are projected
  /// anyway (false: the BAL/Ceres objective, where the projection divides by any non-zero depth).
  bool check_validity = true;

  void structure(System& s) const {
    std::vector<std::pair<int, int>> links;
    links.reserve(obs_.size());
    for (const Observation& o : obs_) links.push_back({o.camera, o.point});
    s.set_structure(C_, int(fixed_p_.size()), links, {}, fixed_c_, fixed_p_);
    cross_ids_for_ = nullptr;  // a new structure: look the W blocks up again
  }
  double linearize(const State& x, System& s) { return evaluate(x, &s); }
  double cost(const State& x) { return evaluate(x, nullptr); }
  void retract(State& x, const Eigen::VectorXd& d, const System& s) const {
    for (std::size_t c = 0; c < x.T_CW.size(); ++c) {
      const int o = s.offset(int(c));
      if (o < 0) continue;
      x.T_CW[c] = lie::SE3d::exp(d.segment<6>(o)) * x.T_CW[c];
      x.T_CW[c].normalize();
      if constexpr (K > 0) x.cameras[c].set_params(x.cameras[c].params() + A_ * d.template segment<K>(o + 6));
    }
    for (std::size_t p = 0; p < x.X.size(); ++p) {
      const int o = s.offset(int(C_ + p));
      if (o >= 0) x.X[p] += d.segment<3>(o);
    }
  }

  /// The weighted residual √w·(π − u) of observation k at x (NaN when invalid and checked).
  Eigen::Vector2d residual(const State& x, int k) const {
    const Observation& o = obs_[std::size_t(k)];
    const Eigen::Vector3d P =
        T_CB_[std::size_t(o.sensor)].act(x.T_CW[std::size_t(o.camera)].act(x.X[std::size_t(o.point)]));
    const Cam& cam = x.cameras[model_index(o)];
    if (check_validity && !cam.valid_point(P)) return Eigen::Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
    return std::sqrt(o.weight) * (cam.project(P) - o.uv);
  }

  int num_cameras() const { return C_; }
  int num_points() const { return int(fixed_p_.size()); }
  const std::vector<Observation>& observations() const { return obs_; }

 private:
  double evaluate(const State& x, System* s) const {
    const std::size_t models = std::size_t(C_) * T_CB_.size();
    RAYSLAM_CHECK(int(x.T_CW.size()) == C_ && x.cameras.size() == models && x.X.size() == fixed_p_.size(),
                  "BundleProblem: a state of " << x.T_CW.size() << " poses, " << x.cameras.size() << " cameras and "
                                               << x.X.size() << " points for " << C_ << ", " << models << " and "
                                               << fixed_p_.size());
    if (s) {
      s->clear();
      if (cross_ids_for_ != s) {  // each observation's W block, looked up once per system
        cross_ids_.resize(obs_.size());
        for (std::size_t k = 0; k < obs_.size(); ++k) cross_ids_[k] = s->cross_id(obs_[k].camera, obs_[k].point);
        cross_ids_for_ = s;
      }
    }
    R_CB_.resize(T_CB_.size());
    for (std::size_t c = 0; c < T_CB_.size(); ++c) R_CB_[c] = T_CB_[c].rotation_matrix();
    R_.resize(std::size_t(C_));
    for (int c = 0; c < C_; ++c) R_[std::size_t(c)] = x.T_CW[std::size_t(c)].rotation_matrix();
    double F = 0;
    typename Cam::ProjectJacobian Jpi;
    typename Cam::ParamJacobian Jtheta;
    for (std::size_t k = 0; k < obs_.size(); ++k) {
      const Observation& o = obs_[k];
      const Eigen::Matrix3d& R = R_[std::size_t(o.camera)];
      // P_b in the pose's frame; P in the sensor's (the same without a rig).
      const Eigen::Vector3d Pb = R * x.X[std::size_t(o.point)] + x.T_CW[std::size_t(o.camera)].translation();
      const Eigen::Vector3d P = rig_ ? Eigen::Vector3d(R_CB_[std::size_t(o.sensor)] * Pb +
                                                       T_CB_[std::size_t(o.sensor)].translation())
                                     : Pb;
      const Cam& cam = x.cameras[model_index(o)];
      // A point that leaves a camera's valid region has no residual there: the cost is +∞ (the driver rejects the
      // step) rather than a silently dropped term.
      if (check_validity && !cam.valid_point(P)) return std::numeric_limits<double>::infinity();
      const Eigen::Vector2d r = cam.project(P, s ? &Jpi : nullptr, s && K > 0 ? &Jtheta : nullptr) - o.uv;
      if (!r.allFinite()) return std::numeric_limits<double>::infinity();
      const auto l = loss_(o.weight * r.squaredNorm());
      F += 0.5 * l.rho;
      if (!s) continue;
      const Eigen::Matrix<double, 2, 3> J = rig_ ? Eigen::Matrix<double, 2, 3>(Jpi * R_CB_[std::size_t(o.sensor)])
                                                 : Eigen::Matrix<double, 2, 3>(Jpi);  // ∂π/∂P_b
      Eigen::Matrix<double, 2, camera_dof> Jc;
      Jc.template leftCols<3>() = J;
      Jc.template middleCols<3>(3) = J * -lie::details::hat3(Pb);
      if constexpr (K > 0) Jc.template rightCols<K>() = Jtheta * A_;
      const Eigen::Matrix<double, 2, 3> Jx = J * R;
      const double w = o.weight * l.d1;
      const Eigen::Matrix<double, camera_dof, 2> wJcT = w * Jc.transpose();
      const Eigen::Matrix<double, 3, 2> wJxT = w * Jx.transpose();
      s->add_cameras(o.camera, o.camera, wJcT.lazyProduct(Jc));  // (lazy: small fixed products without GEMM)
      s->add_point(o.point, wJxT.lazyProduct(Jx));
      s->add_cross_at(cross_ids_[k], wJcT.lazyProduct(Jx));
      s->add_camera_gradient(o.camera, wJcT * r);
      s->add_point_gradient(o.point, wJxT * r);
    }
    return F;
  }

  std::size_t model_index(const Observation& o) const {
    return std::size_t(o.camera) * T_CB_.size() + std::size_t(o.sensor);
  }

  int C_;
  std::vector<Observation> obs_;
  mutable std::vector<Eigen::Matrix3d> R_;  // scratch: each camera's rotation at the state being evaluated
  mutable std::vector<int> cross_ids_;
  mutable const System* cross_ids_for_ = nullptr;
  std::vector<bool> fixed_c_, fixed_p_;
  Loss loss_;
  Intrinsics A_;
  std::vector<lie::SE3d> T_CB_;
  bool rig_ = false;                           // extrinsics other than one identity
  mutable std::vector<Eigen::Matrix3d> R_CB_;  // scratch: the extrinsics' rotations
};

}  // namespace ba
}  // namespace rayslam
