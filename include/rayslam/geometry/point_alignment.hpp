#pragma once
/// \file point_alignment.hpp
/// Sim(3) or SE(3) alignment of 3D–3D correspondences a_k ↔ b_k (b ≈ T·a) inside RANSAC: the minimal solver and the
/// least-squares refit are Umeyama's (umeyama.hpp), the residual ‖b_k − T·a_k‖ in the units of b. For loop closure
/// between maps (a monocular map's unknown scale: `with_scale`) and map merging.
#include <vector>

#include <Eigen/Core>

#include "rayslam/core/error.hpp"
#include "rayslam/geometry/ransac.hpp"
#include "rayslam/geometry/umeyama.hpp"
#include "rayslam/lie/sim3.hpp"

namespace rayslam {
namespace geometry {

class PointAlignmentEstimator {
 public:
  using Model = lie::Sim3d;
  static constexpr int sample_size = 3;
  static constexpr int max_models = 1;

  PointAlignmentEstimator(const std::vector<Eigen::Vector3d>& a, const std::vector<Eigen::Vector3d>& b, bool with_scale)
      : a_(a), b_(b), with_scale_(with_scale) {
    RAYSLAM_CHECK(a.size() == b.size(), "PointAlignmentEstimator: " << a.size() << " points against " << b.size());
  }

  int num_data() const { return int(a_.size()); }

  int fit_minimal(const int* sample, Model* m) const {
    Eigen::Vector3d pa[3], pb[3];
    for (int k = 0; k < 3; ++k) pa[k] = a_[std::size_t(sample[k])], pb[k] = b_[std::size_t(sample[k])];
    return umeyama(pa, pb, 3, with_scale_, m) == Status::ok ? 1 : 0;  // colinear samples give no model
  }

  bool fit_nonminimal(const int* idx, int n, Model* m) const {
    std::vector<Eigen::Vector3d> pa, pb;
    for (int k = 0; k < n; ++k) pa.push_back(a_[std::size_t(idx[k])]), pb.push_back(b_[std::size_t(idx[k])]);
    return umeyama(pa.data(), pb.data(), n, with_scale_, m) == Status::ok;
  }

  double squared_residual(const Model& T, int i) const {
    const double r2 = (b_[std::size_t(i)] - T.act(a_[std::size_t(i)])).squaredNorm();
    return std::isfinite(r2) ? r2 : std::numeric_limits<double>::infinity();
  }

 private:
  const std::vector<Eigen::Vector3d>& a_;
  const std::vector<Eigen::Vector3d>& b_;
  bool with_scale_;
};

/// T with b ≈ T·a from correspondences with outliers; with_scale: Sim(3), else SE(3) (scale 1).
inline RansacResult<lie::Sim3d> align_points_ransac(const std::vector<Eigen::Vector3d>& a,
                                                    const std::vector<Eigen::Vector3d>& b, bool with_scale,
                                                    const RansacParams& prm, const lie::Sim3d* prior = nullptr) {
  return ransac(PointAlignmentEstimator(a, b, with_scale), prm, prior);
}

}  // namespace geometry
}  // namespace rayslam
