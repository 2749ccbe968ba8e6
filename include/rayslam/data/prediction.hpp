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
#include <sstream>
#include <string>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/core/hd.hpp"
#include "rayslam/core/image.hpp"

namespace rayslam {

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
    for (std::size_t k = 0; k < n; ++k)
      if (!pixel_ok(&X[3 * k], C[k], Q[k], &D[std::size_t(desc_dim) * k]))
        ::rayslam::detail::throw_error(__FILE__, __LINE__,
                                       pixel_problem(what, int(k % std::size_t(width)), int(k / std::size_t(width)),
                                                     &X[3 * k], C[k], Q[k]));
  }

  /// check()'s per-pixel test (device-callable: device-resident predictions are checked with it too): C and Q
  /// finite and ≥ 0, the point finite unless C = 0, and then its descriptor finite.
  RAYSLAM_HD static bool pixel_ok(const float* x, float c, float q, const float* d) {
    if (!(std::isfinite(c) && c >= 0 && std::isfinite(q) && q >= 0)) return false;
    if (!(std::isfinite(x[0]) && std::isfinite(x[1]) && std::isfinite(x[2]))) return c == 0;
    for (int k = 0; k < desc_dim; ++k)
      if (!std::isfinite(d[k])) return false;
    return true;
  }

  /// check()'s message for pixel (u, v) failing pixel_ok.
  static std::string pixel_problem(const std::string& what, int u, int v, const float* x, float c, float q) {
    std::ostringstream os;
    const bool finite_point = std::isfinite(x[0]) && std::isfinite(x[1]) && std::isfinite(x[2]);
    if (!(std::isfinite(c) && c >= 0 && std::isfinite(q) && q >= 0))
      os << what << ": confidence C = " << c << ", Q = " << q << " at pixel (" << u << ", " << v
         << ") is not a finite non-negative number";
    else if (!finite_point)
      os << what << ": non-finite point with confidence " << c << " at pixel (" << u << ", " << v
         << ") (set C = 0 for pixels that image nothing)";
    else
      os << what << ": non-finite descriptor at pixel (" << u << ", " << v << ")";
    return os.str();
  }
};

/// The host data of a prediction System keeps (a new keyframe's map, retrieval features): the prediction itself
/// here; device predictions (rayslam/slam/cuda/prediction.cuh) have an overload that downloads.
inline const ImagePrediction& host_of(const ImagePrediction& p) { return p; }

/// ImagePrediction::check under the name device predictions share (argument-dependent lookup).
inline void check_prediction(const ImagePrediction& p, int expect_w, int expect_h, const std::string& what) {
  p.check(expect_w, expect_h, what);
}

/// The pair (i, j): ii = image i, ji = image j, both in frame i.
struct PairPrediction {
  ImagePrediction ii, ji;
  double scale = 1.0;  ///< synthetic predictors: the scale factor the pair was given (1 otherwise)
};

}  // namespace rayslam
