#pragma once
/// \file dense_matches.hpp
/// The two views the tracker, the backend and their device twins read. KeyframeView: one image's pointmap with its
/// per-pixel confidence (a keyframe's canonical map and C/N, or a frame's prediction). DenseMatchesView: a dense match
/// between two images,
/// for every pixel n of the "anchor" image (a tracked frame's keyframe, an edge's source keyframe j), its matched
/// pixel idx[n] in the other image, a match flag, a confidence q and optionally the sub-pixel match (u, v) in the other
/// image (p_sub, two floats per pixel). Raw pointers into caller memory, so CPU and GPU share it.
#include <cstdint>

#include "rayslam/core/hd.hpp"
#include "rayslam/core/image.hpp"
#include "rayslam/core/scalar.hpp"

namespace rayslam {

struct KeyframeView {
  PointmapView<const float> X;
  ImageView<const float, 1> C;
};

struct DenseMatchesView {
  const std::int32_t* idx = nullptr;
  const std::uint8_t* valid = nullptr;  ///< 0 or 1 (a C++ or PyTorch bool array may be passed as it is)
  const float* q = nullptr;
  const float* p_sub = nullptr;  ///< optional
  /// Instead of idx: 64-bit indices read in place (a PyTorch caller's int64 tensors), no narrowing copy.
  const std::int64_t* idx64 = nullptr;

  /// The matched pixel of anchor pixel n (64-bit so that an out-of-range int64 index cannot wrap into range).
  RAYSLAM_HD long long index(int n) const { return idx64 ? (long long)idx64[n] : (long long)idx[n]; }
  RAYSLAM_HD bool has_index() const { return idx64 != nullptr || idx != nullptr; }
};

/// The confidence of a match (reference §3): q = √(Q_matched·Q_anchor), the descriptor confidences of the matched
/// pixel and of the anchor pixel. The one definition the front end, the edge builder and the device kernels use.
RAYSLAM_HD inline float match_confidence(float Q_matched, float Q_anchor) { return sm::sqrt(Q_matched * Q_anchor); }

}  // namespace rayslam
