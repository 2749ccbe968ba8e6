#pragma once
/// \file refine.hpp
/// Descriptor refinement of a match (MASt3R-SLAM §2.5), per pixel and device-callable: for d = dilation_max … 1,
/// score the (2r+1)² candidates (u₀ + i·d, v₀ + j·d) inside image 1 by dot(D21_n, D11[v, u]), keep the global best
/// (strictly greater wins, scan order j then i), re-centre on it. The best score starts at 0, so a non-positive score
/// never moves the match. Descriptors may be float or Eigen::half; dot products accumulate in float.
#include <Eigen/Core>

#include "rayslam/core/hd.hpp"
#include "rayslam/core/image.hpp"
#include "rayslam/match/projective.hpp"

namespace rayslam {
namespace match {

/// dot(a, b) in float with eight interleaved partial sums (a fixed summation order, so every policy gives the same
/// bits, and one the compiler can vectorise without -ffast-math).
template <class T, int F>
RAYSLAM_HD inline float descriptor_dot(const T* a, const T* b);

/// float descriptors: Eigen's packet reduction (SSE/AVX on the host), a fixed order for a given build.
template <>
RAYSLAM_HD inline float descriptor_dot<float, 24>(const float* a, const float* b) {
  return Eigen::Map<const Eigen::Matrix<float, 24, 1>>(a).dot(Eigen::Map<const Eigen::Matrix<float, 24, 1>>(b));
}

template <class T, int F>
RAYSLAM_HD inline float descriptor_dot(const T* a, const T* b) {
  float acc[8] = {0.f, 0.f, 0.f, 0.f, 0.f, 0.f, 0.f, 0.f};
  constexpr int F8 = F / 8 * 8;
  for (int c = 0; c < F8; c += 8)
    for (int k = 0; k < 8; ++k) acc[k] += float(a[c + k]) * float(b[c + k]);
  float tail = 0.f;
  for (int c = F8; c < F; ++c) tail += float(a[c]) * float(b[c]);
  return ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail;
}

/// Refines (u, v) in place for the descriptor `target` (F values).
template <class T, int F>
RAYSLAM_HD inline void refine_pixel(const ImageView<const T, F>& D11, const T* target, int& u, int& v,
                                    const MatchParams& prm) {
  float best = 0.f;
  int bu = u, bv = v;
  for (int d = prm.dilation_max; d >= 1; --d) {
    const int u0 = bu, v0 = bv;
    for (int j = -prm.radius; j <= prm.radius; ++j) {
      for (int i = -prm.radius; i <= prm.radius; ++i) {
        if (i == 0 && j == 0 && d != prm.dilation_max) continue;  // the centre is the previous level's best
        const int uu = u0 + i * d, vv = v0 + j * d;
        if (!D11.contains(uu, vv)) continue;
        const float s = descriptor_dot<T, F>(target, D11.at(uu, vv));
        if (s > best) {
          best = s;
          bu = uu;
          bv = vv;
        }
      }
    }
  }
  u = bu;
  v = bv;
}

}  // namespace match
}  // namespace rayslam
