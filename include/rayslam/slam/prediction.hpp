#pragma once
/// \file prediction.hpp
/// What the network gives the estimation engine, per image: the pointmap X (H·W·3, float, in the frame named by the
/// call), its confidence C (≥ 1 for MASt3R, 0 = unusable), 24-dim descriptors D and their confidence Q (≥ 0).
/// A pair prediction (i, j) holds ii = image i's pixels and ji = image j's pixels, both in frame i (§0 of the
/// reference). check() turns a malformed prediction (wrong sizes, NaN or Inf in C, Q or D, NaN in X where C > 0)
/// into a rayslam::Error naming the image and the first bad pixel; NaN points with C = 0 are allowed (pixels that
/// image nothing).
#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/core/image.hpp"

namespace rayslam {
namespace slam {

struct ImagePrediction {
  static constexpr int desc_dim = 24;
  int width = 0, height = 0;
  std::vector<float> X;  ///< H·W·3
  std::vector<float> C;  ///< H·W
  std::vector<float> D;  ///< H·W·24
  std::vector<float> Q;  ///< H·W

  int size() const { return width * height; }
  PointmapView<const float> points() const { return {X.data(), width, height}; }
  ImageView<const float, 1> conf() const { return {C.data(), width, height}; }
  ImageView<const float, 24> desc() const { return {D.data(), width, height}; }
  ImageView<const float, 1> desc_conf() const { return {Q.data(), width, height}; }

  /// Throws rayslam::Error when the prediction is not a well-formed width×height one (what: for the message).
  void check(int expect_w, int expect_h, const std::string& what) const {
    RAYSLAM_CHECK(width == expect_w && height == expect_h,
                  what << ": prediction is " << width << "x" << height << ", expected " << expect_w << "x" << expect_h);
    const std::size_t n = std::size_t(width) * std::size_t(height);
    RAYSLAM_CHECK(X.size() == 3 * n && C.size() == n && D.size() == std::size_t(desc_dim) * n && Q.size() == n,
                  what << ": prediction arrays have sizes X " << X.size() << ", C " << C.size() << ", D " << D.size()
                       << ", Q " << Q.size() << " for " << n << " pixels");
    for (std::size_t k = 0; k < n; ++k) {
      const bool finite_point = std::isfinite(X[3 * k]) && std::isfinite(X[3 * k + 1]) && std::isfinite(X[3 * k + 2]);
      RAYSLAM_CHECK(std::isfinite(C[k]) && C[k] >= 0 && std::isfinite(Q[k]) && Q[k] >= 0,
                    what << ": confidence C = " << C[k] << ", Q = " << Q[k] << " at pixel (" << k % std::size_t(width)
                         << ", " << k / std::size_t(width) << ") is not a finite non-negative number");
      RAYSLAM_CHECK(finite_point || C[k] == 0,
                    what << ": non-finite point with confidence " << C[k] << " at pixel (" << k % std::size_t(width)
                         << ", " << k / std::size_t(width) << ") (set C = 0 for pixels that image nothing)");
      if (!finite_point) continue;
      for (int c = 0; c < desc_dim; ++c)
        RAYSLAM_CHECK(std::isfinite(D[std::size_t(desc_dim) * k + std::size_t(c)]),
                      what << ": non-finite descriptor at pixel (" << k % std::size_t(width) << ", "
                           << k / std::size_t(width) << ")");
    }
  }
};

/// The pair (i, j): ii = image i, ji = image j, both in frame i.
struct PairPrediction {
  ImagePrediction ii, ji;
  double scale = 1.0;  ///< synthetic predictors: the scale factor the pair was given (1 otherwise)
};

}  // namespace slam
}  // namespace rayslam
