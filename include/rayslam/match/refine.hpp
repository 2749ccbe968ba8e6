#pragma once
/// \file refine.hpp
/// Descriptor refinement of a match (MASt3R-SLAM §2.5), per pixel and device-callable: for d = dilation_max … 1,
/// score the (2r+1)² candidates (u₀ + i·d, v₀ + j·d) inside image 1 by dot(D21_n, D11[v, u]), keep the global best
/// (strictly greater wins, scan order j then i), re-centre on it. The best score starts at 0, so a non-positive score
/// never moves the match. Descriptors may be float or Eigen::half; dot products accumulate in float.
#include <type_traits>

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

#if RAYSLAM_DEVICE_PASS
namespace detail {
/// Device form of descriptor_dot with the target already in registers as floats: the candidates of a pixel are
/// scattered, so the number of load instructions sets the speed — 16-byte loads (6 per float descriptor, 3 per half
/// one). Summed in the generic version's order (eight interleaved partial sums).
template <class T, int F>
__device__ inline float device_dot(const float (&t)[F], const T* b) {
  float acc[8] = {0.f, 0.f, 0.f, 0.f, 0.f, 0.f, 0.f, 0.f};
  if constexpr (F == 24 && std::is_same<T, float>::value) {
    const float4* b4 = reinterpret_cast<const float4*>(b);
#pragma unroll
    for (int c = 0; c < 6; ++c) {
      const float4 y = b4[c];
      const int o = 4 * (c & 1);
      acc[o] += t[4 * c] * y.x;
      acc[o + 1] += t[4 * c + 1] * y.y;
      acc[o + 2] += t[4 * c + 2] * y.z;
      acc[o + 3] += t[4 * c + 3] * y.w;
    }
  } else if constexpr (F == 24 && std::is_same<T, Eigen::half>::value) {
    const uint4* b4 = reinterpret_cast<const uint4*>(b);
#pragma unroll
    for (int c = 0; c < 3; ++c) {
      const uint4 y = b4[c];
      const unsigned ys[4] = {y.x, y.y, y.z, y.w};
#pragma unroll
      for (int k = 0; k < 4; ++k) {
        const float2 f = __half22float2(*reinterpret_cast<const __half2*>(&ys[k]));
        acc[2 * k] += t[8 * c + 2 * k] * f.x;
        acc[2 * k + 1] += t[8 * c + 2 * k + 1] * f.y;
      }
    }
  } else {
    constexpr int F8 = F / 8 * 8;
    for (int c = 0; c < F8; c += 8)
      for (int k = 0; k < 8; ++k) acc[k] += t[c + k] * float(b[c + k]);
    float tail = 0.f;
    for (int c = F8; c < F; ++c) tail += t[c] * float(b[c]);
    return ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail;
  }
  return ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
}
}  // namespace detail
#endif

/// Refines (u, v) in place for the descriptor `target` (F values).
template <class T, int F>
RAYSLAM_HD inline void refine_pixel(const ImageView<const T, F>& D11, const T* target, int& u, int& v,
                                    const MatchParams& prm) {
#if RAYSLAM_DEVICE_PASS
  float t[F];  // the target, read once into registers
#pragma unroll
  for (int c = 0; c < F; ++c) t[c] = float(target[c]);
#endif
  float best = 0.f;
  int bu = u, bv = v;
  for (int d = prm.dilation_max; d >= 1; --d) {
    const int u0 = bu, v0 = bv;
    for (int j = -prm.radius; j <= prm.radius; ++j) {
      for (int i = -prm.radius; i <= prm.radius; ++i) {
        if (i == 0 && j == 0 && d != prm.dilation_max) continue;  // the centre is the previous level's best
        const int uu = u0 + i * d, vv = v0 + j * d;
        if (!D11.contains(uu, vv)) continue;
#if RAYSLAM_DEVICE_PASS
        const float s = detail::device_dot<T, F>(t, D11.at(uu, vv));
#else
        const float s = descriptor_dot<T, F>(target, D11.at(uu, vv));
#endif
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
