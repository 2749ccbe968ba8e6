#pragma once
/// \file refine.hpp
/// Descriptor refinement of a match (MASt3R-SLAM §2.5), per pixel and device-callable: for d = dilation_max … 1,
/// score the (2r+1)² candidates (u₀ + i·d, v₀ + j·d) inside image 1 by dot(D21_n, D11[v, u]), keep the global best
/// (strictly greater wins, scan order j then i), re-centre on it. The best score starts at 0, so a non-positive score
/// never moves the match. Descriptors may be float or Eigen::half; dot products accumulate in float
/// (MatchParams::reference_arithmetic: in the descriptors' type, as the reference does).
///
/// Image 1's descriptors come as an ImageView (interleaved: a pixel's F values together) or as ChunkedDescriptors
/// (16-byte chunks, one plane per chunk), the layout the CUDA matcher builds: there the 32 lanes of a warp score
/// candidates of neighbouring pixels, so one load instruction reads one contiguous run of a plane instead of 32
/// descriptors' worth of cache lines. Both give the same scores (the same values in the same order).
#include <cstdint>
#include <cstring>
#include <type_traits>

#include <Eigen/Core>

#include "rayslam/core/hd.hpp"
#include "rayslam/core/image.hpp"
#include "rayslam/match/projective.hpp"
#include "rayslam/match/refine_avx2.hpp"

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

/// 16 bytes of a descriptor.
struct alignas(16) Chunk16 {
  unsigned char b[16];
};

/// Image 1's descriptors as kChunks planes of 16-byte chunks: chunk c of pixel (u, v) at data[(c·height + v)·width + u].
template <class T, int F>
struct ChunkedDescriptors {
  static_assert((F * sizeof(T)) % 16 == 0, "chunked descriptors need F·sizeof(T) to be a multiple of 16 bytes");
  static constexpr int kChunks = int(F * sizeof(T) / 16);
  const Chunk16* data = nullptr;
  int width = 0, height = 0;

  RAYSLAM_HD bool contains(int u, int v) const { return u >= 0 && v >= 0 && u < width && v < height; }
  RAYSLAM_HD const Chunk16* chunk(int c, int u, int v) const {
    return data + (std::ptrdiff_t(c) * height + v) * std::ptrdiff_t(width) + u;
  }
  /// Pixel (u, v)'s descriptor copied out (host checks and the generic device path).
  RAYSLAM_HD void gather(int u, int v, T (&out)[F]) const {
    for (int c = 0; c < kChunks; ++c) std::memcpy(reinterpret_cast<unsigned char*>(out) + 16 * c, chunk(c, u, v), 16);
  }
};

/// True when every pixel's descriptor of D starts on a 16-byte boundary (chunk_descriptor<…, true> may be used).
template <class T, int F>
RAYSLAM_HD inline bool descriptors_aligned16(const ImageView<const T, F>& D) {
  return reinterpret_cast<std::uintptr_t>(D.data) % 16 == 0 && (std::size_t(D.row_stride) * sizeof(T)) % 16 == 0 &&
         (F * sizeof(T)) % 16 == 0;
}

/// Interleaved layout → chunk planes, for pixel n (one thread per pixel on the device). Aligned16 (only where
/// descriptors_aligned16(D)): 16-byte loads; otherwise byte copies. A compile-time choice: a run-time branch between
/// the two lets the compiler merge them into the aligned load.
template <class T, int F, bool Aligned16 = false>
RAYSLAM_HD inline void chunk_descriptor(const ImageView<const T, F>& D, int n, Chunk16* planes) {
  constexpr int K = ChunkedDescriptors<T, F>::kChunks;
  const int u = n % D.width, v = n / D.width;
  const unsigned char* src = reinterpret_cast<const unsigned char*>(D.at(u, v));
  for (int c = 0; c < K; ++c) {
    Chunk16 x;
    if constexpr (Aligned16)
      x = reinterpret_cast<const Chunk16*>(src)[c];  // one 16-byte load
    else
      std::memcpy(&x, src + 16 * c, 16);
    planes[std::ptrdiff_t(c) * D.width * D.height + n] = x;
  }
}

namespace detail {
/// MatchParams::reference_arithmetic's dot: one term after another in T — fp16 through float with each product and
/// partial sum rounded back to half (c10::Half's operators), float by fused multiply–adds.
template <class T, int F>
RAYSLAM_HD inline float sequential_dot(const T* a, const T* b) {
  if constexpr (std::is_same<T, float>::value) {
    float acc = 0.f;
    for (int c = 0; c < F; ++c) acc = sm::fma(a[c], b[c], acc);
    return acc;
  } else {
    T acc = T(0.f);
    for (int c = 0; c < F; ++c) acc = T(float(acc) + float(T(float(a[c]) * float(b[c]))));
    return float(acc);
  }
}
/// The score of candidate (u, v): descriptor_dot, or sequential_dot for the reference's arithmetic.
template <class T, int F>
RAYSLAM_HD inline float host_score(const ImageView<const T, F>& D, const T* target, int u, int v, bool reference) {
  return reference ? sequential_dot<T, F>(target, D.at(u, v)) : descriptor_dot<T, F>(target, D.at(u, v));
}
template <class T, int F>
RAYSLAM_HD inline float host_score(const ChunkedDescriptors<T, F>& D, const T* target, int u, int v, bool reference) {
  T b[F];
  D.gather(u, v, b);
  return reference ? sequential_dot<T, F>(target, b) : descriptor_dot<T, F>(target, b);
}
}  // namespace detail

#if RAYSLAM_DEVICE_PASS
namespace detail {
/// Device form of descriptor_dot with the target already in registers as floats: the candidates of a pixel are
/// scattered, so the number of load instructions sets the speed — 16-byte loads (6 per float descriptor, 3 per half
/// one); chunk(c) gives the address of chunk c. Summed in the generic version's order (eight interleaved partial
/// sums).
template <class T, int F, class ChunkAt>
__device__ inline float device_dot_chunks(const float (&t)[F], const ChunkAt& chunk) {
  float acc[8] = {0.f, 0.f, 0.f, 0.f, 0.f, 0.f, 0.f, 0.f};
  if constexpr (F == 24 && std::is_same<T, float>::value) {
#pragma unroll
    for (int c = 0; c < 6; ++c) {
      const float4 y = *reinterpret_cast<const float4*>(chunk(c));
      const int o = 4 * (c & 1);
      acc[o] += t[4 * c] * y.x;
      acc[o + 1] += t[4 * c + 1] * y.y;
      acc[o + 2] += t[4 * c + 2] * y.z;
      acc[o + 3] += t[4 * c + 3] * y.w;
    }
  } else if constexpr (F == 24 && std::is_same<T, Eigen::half>::value) {
#pragma unroll
    for (int c = 0; c < 3; ++c) {
      const uint4 y = *reinterpret_cast<const uint4*>(chunk(c));
      const unsigned ys[4] = {y.x, y.y, y.z, y.w};
#pragma unroll
      for (int k = 0; k < 4; ++k) {
        const float2 f = __half22float2(*reinterpret_cast<const __half2*>(&ys[k]));
        acc[2 * k] += t[8 * c + 2 * k] * f.x;
        acc[2 * k + 1] += t[8 * c + 2 * k + 1] * f.y;
      }
    }
  }
  return ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
}

/// The generic device dot (any T, F): the same order as descriptor_dot.
template <class T, int F>
__device__ inline float device_dot_generic(const float (&t)[F], const T* b) {
  float acc[8] = {0.f, 0.f, 0.f, 0.f, 0.f, 0.f, 0.f, 0.f};
  constexpr int F8 = F / 8 * 8;
  for (int c = 0; c < F8; c += 8)
    for (int k = 0; k < 8; ++k) acc[k] += t[c + k] * float(b[c + k]);
  float tail = 0.f;
  for (int c = F8; c < F; ++c) tail += t[c] * float(b[c]);
  return ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail;
}

template <class T, int F>
constexpr bool has_chunked_dot = F == 24 && (std::is_same<T, float>::value || std::is_same<T, Eigen::half>::value);

template <class T, int F>
__device__ inline float device_score(const ImageView<const T, F>& D, const float (&t)[F], int u, int v) {
  const T* b = D.at(u, v);
  if constexpr (has_chunked_dot<T, F>)
    return device_dot_chunks<T, F>(t, [b](int c) { return reinterpret_cast<const unsigned char*>(b) + 16 * c; });
  else
    return device_dot_generic<T, F>(t, b);
}

template <class T, int F>
__device__ inline float device_score(const ChunkedDescriptors<T, F>& D, const float (&t)[F], int u, int v) {
  if constexpr (has_chunked_dot<T, F>) {
    return device_dot_chunks<T, F>(t, [&D, u, v](int c) { return D.chunk(c, u, v); });
  } else {
    T b[F];
    D.gather(u, v, b);
    return device_dot_generic<T, F>(t, b);
  }
}
}  // namespace detail
#endif

namespace detail {
/// The reference's starting best score, numeric_limits<T>::min(): the smallest positive normal number of T.
template <class T>
RAYSLAM_HD constexpr float smallest_normal() {
  return std::is_same<T, float>::value ? 1.17549435e-38f : 6.103515625e-05f;  // FLT_MIN; half: 2⁻¹⁴
}
}  // namespace detail

/// Refines (u, v) in place for the descriptor `target` (F values); Image1 is ImageView<const T, F> or
/// ChunkedDescriptors<T, F>.
template <class T, int F, class Image1>
RAYSLAM_HD inline void refine_pixel(const Image1& D11, const T* target, int& u, int& v, const MatchParams& prm) {
  static_assert(std::is_same<T, float>::value || std::is_same<T, Eigen::half>::value,
                "refine_pixel: descriptors are float or Eigen::half");
#if RAYSLAM_REFINE_AVX2 && !RAYSLAM_DEVICE_PASS
  if constexpr (F == 24 && std::is_same<Image1, ImageView<const T, F>>::value) {
    if (!prm.reference_arithmetic && prm.simd && detail::cpu_has_avx2_fma()) {
      detail::refine_pixel_avx2<T>(D11, target, u, v, prm.radius, prm.dilation_max);
      return;
    }
  }
#endif
#if RAYSLAM_DEVICE_PASS
  float t[F];  // the target, read once into registers
#pragma unroll
  for (int c = 0; c < F; ++c) t[c] = float(target[c]);
#endif
  const bool ref = prm.reference_arithmetic;
  float best = ref ? detail::smallest_normal<T>() : 0.f;
  int bu = u, bv = v;
  for (int d = prm.dilation_max; d >= 1; --d) {
    const int u0 = bu, v0 = bv;
    for (int j = -prm.radius; j <= prm.radius; ++j) {
      for (int i = -prm.radius; i <= prm.radius; ++i) {
        if (i == 0 && j == 0 && d != prm.dilation_max) continue;  // the centre is the previous level's best
        const int uu = u0 + i * d, vv = v0 + j * d;
        if (!D11.contains(uu, vv)) continue;
#if RAYSLAM_DEVICE_PASS
        const float s = ref ? detail::host_score(D11, target, uu, vv, true) : detail::device_score(D11, t, uu, vv);
#else
        const float s = detail::host_score(D11, target, uu, vv, ref);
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
