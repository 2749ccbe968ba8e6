#pragma once
/// \file absolute_pose.hpp
/// PnP: a camera's pose from 2D observations of known 3D points with outliers. The minimal solver (p3p.hpp) and the
/// non-minimal one (epnp.hpp, then Gauss–Newton on the scoring residual) work on unit bearings, so every central
/// camera works; both run inside the one RANSAC (ransac.hpp), scored by a residual model of pose_refinement.hpp —
/// pixels through an image camera (the threshold in px, as OpenCV's reprojectionError) or bearings (the threshold in
/// tangent-plane units, ≈ radians). The RANSAC pose is then refined on its inliers by robust Levenberg–Marquardt on
/// SE(3) with a loss of robust/loss.hpp (Huber at the inlier threshold unless another is given), the inliers are
/// recounted at the refined pose, and refinement and recount repeat (AbsolutePoseParams::refine_rounds at most) until
/// the inlier set holds.
/// Status: ok; too_few_matches (fewer than 4 observations, or fewer than 4 inliers); degenerate (no sample gave a
/// pose: all points colinear or coincident); invalid_input (mismatched sizes are a rayslam::Error; bad parameters);
/// a refinement that fails keeps the last pose before it (the RANSAC pose in the first round), and its status is in
/// `refinement`.
#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "rayslam/camera/camera.hpp"
#include "rayslam/core/error.hpp"
#include "rayslam/geometry/epnp.hpp"
#include "rayslam/geometry/p3p.hpp"
#include "rayslam/geometry/pose_refinement.hpp"
#include "rayslam/geometry/ransac.hpp"
#include "rayslam/lie/se3.hpp"
#include "rayslam/robust/loss.hpp"

namespace rayslam {
namespace geometry {

/// RANSAC over P3P with EPnP + Gauss–Newton refits, scored by `Residual`; bearings and world points indexed alike.
template <class Residual>
class AbsolutePoseEstimator {
 public:
  using Model = lie::SE3d;  ///< T_CW
  static constexpr int sample_size = 3;
  static constexpr int max_models = 4;

  AbsolutePoseEstimator(const std::vector<Eigen::Vector3d>& bearings, const std::vector<Eigen::Vector3d>& X,
                        const Residual& res)
      : f_(bearings), X_(X), res_(res) {
    RAYSLAM_CHECK(bearings.size() == X.size() && int(X.size()) == res.size(),
                  "AbsolutePoseEstimator: " << bearings.size() << " bearings, " << X.size() << " points and "
                                            << res.size() << " observations");
  }

  int num_data() const { return int(X_.size()); }

  int fit_minimal(const int* s, Model* models) const {
    const Eigen::Vector3d f[3] = {f_[std::size_t(s[0])], f_[std::size_t(s[1])], f_[std::size_t(s[2])]};
    const Eigen::Vector3d X[3] = {X_[std::size_t(s[0])], X_[std::size_t(s[1])], X_[std::size_t(s[2])]};
    Eigen::Matrix3d R[4];
    Eigen::Vector3d t[4];
    const int n = p3p(f, X, R, t);
    for (int k = 0; k < n; ++k) models[k] = lie::SE3d(Eigen::Quaterniond(R[k]).normalized(), t[k]);
    return n;
  }

  bool fit_nonminimal(const int* idx, int n, Model* model) const {
    if (n < 4) return false;
    std::vector<Eigen::Vector3d> f(static_cast<std::size_t>(n)), X(static_cast<std::size_t>(n));
    for (int k = 0; k < n; ++k) f[std::size_t(k)] = f_[std::size_t(idx[k])], X[std::size_t(k)] = X_[std::size_t(idx[k])];
    lie::SE3d T;
    if (epnp(f.data(), X.data(), n, &T) != Status::ok) return false;
    if (!refine(T, idx, n, model)) *model = T;
    return true;
  }

  /// A few Gauss–Newton steps on the scoring residual from `from` (the local optimisation's refit).
  bool refine(const Model& from, const int* idx, int n, Model* model) const {
    solve::SolverOptions opt;
    opt.method = solve::Method::gauss_newton;
    opt.max_iterations = 3;
    const RefinedPose r = refine_pose(res_, X_.data(), idx, n, from, robust::NoLoss<double>(), opt);
    if (!std::isfinite(r.summary.final_cost) || !r.T_CW.params().allFinite()) return false;
    *model = r.T_CW;
    return true;
  }

  double squared_residual(const Model& T, int i) const {
    Eigen::Vector2d r;
    if (!res_.evaluate(i, T.act(X_[std::size_t(i)]), &r, nullptr)) return std::numeric_limits<double>::infinity();
    return r.squaredNorm();
  }

 private:
  const std::vector<Eigen::Vector3d>& f_;
  const std::vector<Eigen::Vector3d>& X_;
  const Residual& res_;
};

struct AbsolutePoseParams {
  RansacParams ransac{};    ///< threshold: px for estimate_pose, tangent units (≈ rad) for estimate_pose_bearings
  bool refine = true;       ///< robust refinement on the inliers after RANSAC
  int refine_rounds = 4;    ///< refine–recount rounds at most (each stops early when the inlier set holds)
  solve::SolverOptions solver{};
};

struct AbsolutePose {
  lie::SE3d T_CW;
  Status status = Status::invalid_input;
  std::vector<std::uint8_t> inliers;  ///< per observation, at the returned pose
  int num_inliers = 0;
  int iterations = 0;                 ///< RANSAC samples
  double rms_error = std::numeric_limits<double>::quiet_NaN();  ///< over the inliers, in the threshold's units
  Status refinement = Status::ok;     ///< the refinement's status (ok when it was not asked for)
  int refinement_iterations = 0;      ///< the refinement's accepted steps, over every round
};

namespace detail {

template <class Residual, class Loss>
AbsolutePose estimate_pose_with(const std::vector<Eigen::Vector3d>& f, const std::vector<Eigen::Vector3d>& X,
                                const Residual& res, const AbsolutePoseParams& prm, const lie::SE3d* prior,
                                const Loss& loss) {
  AbsolutePose out;
  if (prm.refine && prm.refine_rounds < 1) return out;  // invalid_input: a refinement of no rounds
  const AbsolutePoseEstimator<Residual> est(f, X, res);
  RansacParams rp = prm.ransac;
  if (prm.refine) rp.final_fit = false;  // the robust refinement below fits every inlier
  const RansacResult<lie::SE3d> rr = ransac(est, rp, prior);
  out.iterations = rr.iterations;
  out.inliers = rr.inliers;
  out.status = rr.status;
  if (rr.status != Status::ok) return out;
  out.T_CW = rr.model;
  const double t2 = prm.ransac.threshold * prm.ransac.threshold;
  auto recount = [&](const lie::SE3d& T, std::vector<std::uint8_t>* inl, double* sum) {
    int c = 0;
    *sum = 0;
    for (int i = 0; i < est.num_data(); ++i) {
      const double r2 = est.squared_residual(T, i);
      const bool in = r2 <= t2;
      (*inl)[std::size_t(i)] = in;
      c += in;
      if (in) *sum += r2;
    }
    return c;
  };
  double sum = 0;
  bool counted = false;
  // Refine on the inliers, recount at the refined pose, and refine again while that changes the set (a minimal
  // sample's pose misses inliers near the threshold that the refined pose takes in): the result is then the optimum
  // on the very set it reports.
  out.num_inliers = rr.num_inliers;
  for (int round = 0; prm.refine && round < prm.refine_rounds && out.num_inliers >= 4; ++round) {
    std::vector<int> idx;
    for (int i = 0; i < est.num_data(); ++i)
      if (out.inliers[std::size_t(i)]) idx.push_back(i);
    const RefinedPose rp = refine_pose(res, X.data(), idx.data(), int(idx.size()), out.T_CW, loss, prm.solver);
    out.refinement = rp.status;
    out.refinement_iterations += rp.summary.iterations;
    if (!(std::isfinite(rp.summary.final_cost) && rp.T_CW.params().allFinite())) break;
    std::vector<std::uint8_t> inl(out.inliers.size());
    double s2 = 0;
    const int c = recount(rp.T_CW, &inl, &s2);
    if (c < 4) break;
    const bool same = inl == out.inliers;
    out.T_CW = rp.T_CW, out.inliers = std::move(inl), out.num_inliers = c, sum = s2, counted = true;
    if (same) break;
  }
  if (!counted) out.num_inliers = recount(out.T_CW, &out.inliers, &sum);
  out.rms_error = out.num_inliers > 0 ? std::sqrt(sum / out.num_inliers) : out.rms_error;
  out.status = out.num_inliers >= 4 ? Status::ok : Status::too_few_matches;
  return out;
}

/// The refinement's kernel: the caller's, else the default-constructed one (Huber scaled to the inlier threshold).
template <class Loss>
Loss refinement_loss(const Loss* loss, double threshold) {
  static_assert(robust::is_loss<Loss>::value, "estimate_pose: Loss must be a loss kernel of robust/loss.hpp");
  if (loss) return *loss;
  Loss l{};
  if constexpr (std::is_same<Loss, robust::Huber<double>>::value) l.k = threshold;
  return l;
}

}  // namespace detail

/// T_CW of `cam` from pixels uv of world points X, the threshold in px. Pixels the camera cannot unproject are
/// outliers. loss: the refinement's kernel on the squared pixel error (default Huber at the threshold).
template <class Cam, class Loss = robust::Huber<double>>
AbsolutePose estimate_pose(const Cam& cam, const std::vector<Eigen::Vector2d>& uv, const std::vector<Eigen::Vector3d>& X,
                           const AbsolutePoseParams& prm = {}, const lie::SE3d* prior = nullptr,
                           const Loss* loss = nullptr) {
  static_assert(camera::is_image_camera_v<Cam>, "estimate_pose: Cam must be an image camera (camera/camera.hpp)");
  RAYSLAM_CHECK(uv.size() == X.size(), "estimate_pose: " << uv.size() << " pixels against " << X.size() << " points");
  std::vector<Eigen::Vector3d> f(uv.size());
  for (std::size_t i = 0; i < uv.size(); ++i) {
    Status st = Status::ok;
    f[i] = uv[i].allFinite() ? cam.unproject(uv[i], &st) : Eigen::Vector3d::Constant(std::nan(""));
    if (st != Status::ok) f[i].setConstant(std::nan(""));  // never sampled into a pose
  }
  const ReprojectionResidual<Cam> res(cam, uv);
  return detail::estimate_pose_with(f, X, res, prm, prior, detail::refinement_loss(loss, prm.ransac.threshold));
}

/// T_CW from unit bearings f (camera frame) of world points X, the threshold in tangent-plane units
/// (pixels / focal length for a pinhole).
template <class Loss = robust::Huber<double>>
AbsolutePose estimate_pose_bearings(const std::vector<Eigen::Vector3d>& f, const std::vector<Eigen::Vector3d>& X,
                                    const AbsolutePoseParams& prm = {}, const lie::SE3d* prior = nullptr,
                                    const Loss* loss = nullptr) {
  RAYSLAM_CHECK(f.size() == X.size(), "estimate_pose_bearings: " << f.size() << " bearings against " << X.size() << " points");
  const BearingResidual res(f);
  return detail::estimate_pose_with(f, X, res, prm, prior, detail::refinement_loss(loss, prm.ransac.threshold));
}

}  // namespace geometry
}  // namespace rayslam
