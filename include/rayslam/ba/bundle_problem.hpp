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
///
/// Policy: where the observations are evaluated and the system is summed (ba/bundle_evaluator.hpp) — exec::Seq,
/// exec::Par (the same numbers as seq, bit for bit) or exec::Cuda (rayslam/cuda.cuh).
#include <cmath>
#include <limits>
#include <type_traits>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "rayslam/ba/bundle_evaluator.hpp"
#include "rayslam/camera/camera.hpp"
#include "rayslam/core/error.hpp"
#include "rayslam/exec/policy.hpp"
#include "rayslam/lie/details.hpp"
#include "rayslam/lie/se3.hpp"
#include "rayslam/solve/schur_system.hpp"

namespace rayslam {
namespace ba {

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

template <class Cam, class Loss, int K = 0, class Policy = exec::Seq>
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
                std::vector<lie::SE3d> T_CB = {}, const Policy& policy = Policy())
      : C_(num_cameras), obs_(std::move(obs)), fixed_c_(std::move(fixed_cameras)), fixed_p_(std::move(fixed_points)),
        loss_(loss), A_(intrinsics), T_CB_(std::move(T_CB)), evaluator_(policy) {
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
    evaluator_.unbind();  // a new structure: look the blocks up again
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
  double evaluate(const State& x, System* s) {
    const std::size_t models = std::size_t(C_) * T_CB_.size();
    RAYSLAM_CHECK(int(x.T_CW.size()) == C_ && x.cameras.size() == models && x.X.size() == fixed_p_.size(),
                  "BundleProblem: a state of " << x.T_CW.size() << " poses, " << x.cameras.size() << " cameras and "
                                               << x.X.size() << " points for " << C_ << ", " << models << " and "
                                               << fixed_p_.size());
    R_CB_.clear(), t_CB_.clear();
    if (rig_)
      for (const auto& T : T_CB_) R_CB_.push_back(T.rotation_matrix()), t_CB_.push_back(T.translation());
    R_.resize(std::size_t(C_)), t_.resize(std::size_t(C_));
    for (int c = 0; c < C_; ++c) {
      R_[std::size_t(c)] = x.T_CW[std::size_t(c)].rotation_matrix();
      t_[std::size_t(c)] = x.T_CW[std::size_t(c)].translation();
    }
    BundleInputs<Cam> in;
    in.obs = &obs_;
    in.R = &R_, in.t = &t_;
    in.R_CB = &R_CB_, in.t_CB = &t_CB_;
    in.cameras = &x.cameras;
    in.sensors = T_CB_.size();
    in.X = &x.X;
    in.check_validity = check_validity;
    return evaluator_.evaluate(in, loss_, A_, s);
  }

  std::size_t model_index(const Observation& o) const {
    return std::size_t(o.camera) * T_CB_.size() + std::size_t(o.sensor);
  }

  int C_;
  std::vector<Observation> obs_;
  std::vector<Eigen::Matrix3d> R_;  // scratch: each pose's rotation and translation at the state being evaluated
  std::vector<Eigen::Vector3d> t_;
  std::vector<bool> fixed_c_, fixed_p_;
  Loss loss_;
  Intrinsics A_;
  std::vector<lie::SE3d> T_CB_;
  bool rig_ = false;                   // extrinsics other than one identity
  std::vector<Eigen::Matrix3d> R_CB_;  // scratch: the extrinsics (empty without a rig)
  std::vector<Eigen::Vector3d> t_CB_;
  mutable BundleEvaluator<Policy, Cam, Loss, K> evaluator_;  // caches per bound structure
};

}  // namespace ba
}  // namespace rayslam
