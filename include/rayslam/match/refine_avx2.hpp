#pragma once
/// \file refine_avx2.hpp
/// Descriptor refinement on x86-64 CPUs with AVX2, FMA and F16C, chosen at run time (the default build targets any
/// x86-64; these functions alone are compiled for AVX2 through the target attribute): eight candidates are scored at
/// once, each dot product summed in descriptor_dot's device order — eight interleaved partial sums accumulated by
/// fused multiply–adds, then ((s0 + s4) + (s1 + s5)) + ((s2 + s6) + (s3 + s7)) — so the scores are the CUDA
/// kernel's bit for bit, and the best candidate is then picked in refine_pixel's scan order with its strict `>`.
/// Host only (GCC or Clang, and the host side of nvcc's translation units); elsewhere RAYSLAM_REFINE_AVX2 is 0 and
/// refine_pixel keeps its portable loop.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <type_traits>

#include <Eigen/Core>

#include "rayslam/core/image.hpp"
#include "rayslam/core/x86_simd.hpp"

#define RAYSLAM_REFINE_AVX2 RAYSLAM_X86_SIMD

namespace rayslam {
namespace match {

#if RAYSLAM_REFINE_AVX2
namespace detail {

/// True when this CPU runs AVX2, FMA and F16C (checked once).
inline bool cpu_has_avx2_fma() { return cpu::has_avx2_fma_f16c(); }

#define RAYSLAM_AVX2_FN __attribute__((target("avx2,fma,f16c"))) inline

/// Radii up to this one score a window row in one 8-lane batch (MASt3R's radius is 3); larger ones take the
/// general path.
constexpr int kRowBatchRadius = 3;

RAYSLAM_AVX2_FN __m256 load8(const float* p) { return _mm256_loadu_ps(p); }
RAYSLAM_AVX2_FN __m256 load8(const Eigen::half* p) {
  return _mm256_cvtph_ps(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p)));
}

/// The scores of eight 24-value descriptors b[0..8) against the target t (three 8-lane registers) into out[0..8).
template <class T>
RAYSLAM_AVX2_FN void score8(const __m256 (&t)[3], const T* const (&b)[8], float* out) {
  __m256 acc[8];
  for (int c = 0; c < 8; ++c) {
    __m256 a = _mm256_mul_ps(t[0], load8(b[c]));  // lane k: element k, then k + 8, k + 16
    a = _mm256_fmadd_ps(t[1], load8(b[c] + 8), a);
    acc[c] = _mm256_fmadd_ps(t[2], load8(b[c] + 16), a);
  }
  // Lane k + lane k + 4 (two candidates per register), then two rounds of pairwise sums: candidate c ends in lane c.
  __m256 h[4];
  for (int c = 0; c < 4; ++c)
    h[c] = _mm256_add_ps(_mm256_permute2f128_ps(acc[c], acc[c + 4], 0x20),
                         _mm256_permute2f128_ps(acc[c], acc[c + 4], 0x31));
  const __m256 s = _mm256_hadd_ps(_mm256_hadd_ps(h[0], h[1]), _mm256_hadd_ps(h[2], h[3]));
  _mm256_storeu_ps(out, s);
}

/// score8 for a target given in memory (callers compiled without AVX2).
template <class T>
RAYSLAM_AVX2_FN void score8(const T* target, const T* const (&b)[8], float* out) {
  const __m256 t[3] = {load8(target), load8(target + 8), load8(target + 16)};
  score8<T>(t, b, out);
}

/// Scores the first m of ptr (the rest padded) and keeps the best in scan order: strictly greater wins.
template <class T>
RAYSLAM_AVX2_FN void pick8(const __m256 (&t)[3], const T* (&ptr)[8], const int (&cu)[8], const int (&cv)[8], int m,
                           float& best, int& bu, int& bv) {
  for (int c = m; c < 8; ++c) ptr[c] = ptr[0];  // padding: scored, never read back
  float s[8];
  score8<T>(t, ptr, s);
  for (int c = 0; c < m; ++c)
    if (s[c] > best) best = s[c], bu = cu[c], bv = cv[c];
}

/// Scores s with the lanes outside the bit mask `lanes`, and NaN ones, set to −∞ (they never win).
RAYSLAM_AVX2_FN __m256 masked_scores(__m256 s, int lanes) {
  const __m256 lane_ok = _mm256_castsi256_ps(_mm256_cmpgt_epi32(
      _mm256_and_si256(_mm256_set1_epi32(lanes), _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128)),
      _mm256_setzero_si256()));
  return _mm256_blendv_ps(_mm256_set1_ps(-INFINITY), s, _mm256_and_ps(lane_ok, _mm256_cmp_ps(s, s, _CMP_ORD_Q)));
}
/// The largest lane of m, in every lane.
RAYSLAM_AVX2_FN __m256 all_lanes_max(__m256 m) {
  m = _mm256_max_ps(m, _mm256_permute2f128_ps(m, m, 0x01));
  m = _mm256_max_ps(m, _mm256_shuffle_ps(m, m, _MM_SHUFFLE(1, 0, 3, 2)));
  return _mm256_max_ps(m, _mm256_shuffle_ps(m, m, _MM_SHUFFLE(2, 3, 0, 1)));
}

/// refine_pixel for 24-value float or half descriptors in an ImageView (the arithmetic described above). A level
/// whose window lies inside the image is scored a row at a time (8 lanes per batch); one that crosses the border
/// collects its candidates inside the image in scan order.
template <class T>
RAYSLAM_AVX2_FN void refine_pixel_avx2(const ImageView<const T, 24>& D11, const T* target, int& u, int& v, int radius,
                                       int dilation_max) {
  const __m256 t[3] = {load8(target), load8(target + 8), load8(target + 16)};
  float best = 0.f;
  int bu = u, bv = v;
  const T* ptr[8];
  int cu[8], cv[8];
  for (int d = dilation_max; d >= 1; --d) {
    const int u0 = bu, v0 = bv, reach = radius * d;
    const bool skip_centre = d != dilation_max;  // the centre is the previous level's best
    if (u0 - reach >= 0 && v0 - reach >= 0 && u0 + reach < D11.width && v0 + reach < D11.height &&
        radius <= kRowBatchRadius) {
      // All rows first (independent chains), then one maximum: the first lane in scan order holding it wins if it
      // beats the best so far — what a scan with a strict `>` keeps.
      __m256 S[2 * kRowBatchRadius + 1];
      __m256 top = _mm256_set1_ps(-INFINITY);
      for (int j = -radius; j <= radius; ++j) {
        const T* row = D11.at(u0, v0 + j * d);
        for (int c = 0; c < 8; ++c) ptr[c] = row + std::ptrdiff_t(24) * ((c <= 2 * radius ? c : 0) - radius) * d;
        int lanes = (1 << (2 * radius + 1)) - 1;
        if (skip_centre && j == 0) lanes &= ~(1 << radius);
        float s[8];
        score8<T>(t, ptr, s);
        S[j + radius] = masked_scores(_mm256_loadu_ps(s), lanes);
        top = _mm256_max_ps(top, S[j + radius]);
      }
      top = all_lanes_max(top);
      const float m = _mm256_cvtss_f32(top);
      if (m > best) {
        best = m;
        for (int r = 0; r <= 2 * radius; ++r) {
          const int hit = _mm256_movemask_ps(_mm256_cmp_ps(S[r], top, _CMP_EQ_OQ));
          if (hit) {
            bu = u0 + (__builtin_ctz(unsigned(hit)) - radius) * d, bv = v0 + (r - radius) * d;
            break;
          }
        }
      }
      continue;
    }
    int m = 0;
    for (int j = -radius; j <= radius; ++j) {
      for (int i = -radius; i <= radius; ++i) {
        if (i == 0 && j == 0 && skip_centre) continue;
        const int uu = u0 + i * d, vv = v0 + j * d;
        if (!D11.contains(uu, vv)) continue;
        ptr[m] = D11.at(uu, vv), cu[m] = uu, cv[m] = vv;
        if (++m == 8) pick8<T>(t, ptr, cu, cv, m, best, bu, bv), m = 0;
      }
    }
    if (m) pick8<T>(t, ptr, cu, cv, m, best, bu, bv);  // the level's last ones, before re-centring
  }
  u = bu;
  v = bv;
}

#undef RAYSLAM_AVX2_FN

}  // namespace detail
#endif

}  // namespace match
}  // namespace rayslam
