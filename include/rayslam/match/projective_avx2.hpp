#pragma once
/// \file projective_avx2.hpp
/// project_rays_lockstep for eight pixels in the lanes of AVX2 registers, on x86-64 CPUs that have AVX2 (detected at
/// run time, as refine_avx2.hpp; the default build targets any x86-64). Lane k computes what project_ray computes for
/// pixel k, operation for operation: the same products, sums in the same order, IEEE division and square root, the
/// same clamps and comparisons (the function is compiled without FMA, so nothing is contracted), so every pixel's
/// result is the scalar one bit for bit (tested). The bilinear samples of the 9-channel ray image are gathers.
#include <cstdint>

#include <Eigen/Core>

#include "rayslam/core/image.hpp"
#include "rayslam/match/projective.hpp"
#include "rayslam/match/refine_avx2.hpp"

namespace rayslam {
namespace match {

#if RAYSLAM_REFINE_AVX2
namespace detail {

#define RAYSLAM_AVX2_NOFMA_FN __attribute__((target("avx2"))) inline

/// True when the ray image's element offsets fit the gathers' 32-bit indices.
inline bool gather_indexable(const ImageView<const float, 9>& img) {
  return img.width > 0 && img.height > 0 &&
         double(img.height - 1) * double(img.row_stride) + 9.0 * double(img.width) < 2147483647.0;
}

/// x > lo ? (x < hi ? x : hi) : lo, lane by lane (detail::clampf; NaN gives lo).
RAYSLAM_AVX2_NOFMA_FN __m256 clamp8(__m256 x, __m256 lo, __m256 hi) {
  const __m256 inner = _mm256_blendv_ps(hi, x, _mm256_cmp_ps(x, hi, _CMP_LT_OQ));
  return _mm256_blendv_ps(lo, inner, _mm256_cmp_ps(x, lo, _CMP_GT_OQ));
}

/// a0·b0 + (a1·b1 + a2·b2): Eigen's order for a 3-vector's dot product and squared norm (its unrolled reduction
/// splits 3 as 1 + 2).
RAYSLAM_AVX2_NOFMA_FN __m256 dot3(__m256 a0, __m256 a1, __m256 a2, __m256 b0, __m256 b1, __m256 b2) {
  return _mm256_add_ps(_mm256_mul_ps(a0, b0), _mm256_add_ps(_mm256_mul_ps(a1, b1), _mm256_mul_ps(a2, b2)));
}

/// ray_cost with its Jacobian for eight points (x, y) already clamped into the image: s[c] the bilinear sample of
/// channel c, e the error r/‖r‖ − q, the return value ‖e‖².
RAYSLAM_AVX2_NOFMA_FN __m256 ray_cost8(const ImageView<const float, 9>& img, __m256 x, __m256 y, const __m256 (&q)[3],
                                       __m256 (&s)[9], __m256 (&e)[3]) {
  const __m256i x0 = _mm256_cvttps_epi32(x), y0 = _mm256_cvttps_epi32(y);
  const __m256i one = _mm256_set1_epi32(1);
  const __m256i x1 = _mm256_blendv_epi8(x0, _mm256_add_epi32(x0, one),
                                        _mm256_cmpgt_epi32(_mm256_set1_epi32(img.width), _mm256_add_epi32(x0, one)));
  const __m256i y1 = _mm256_blendv_epi8(y0, _mm256_add_epi32(y0, one),
                                        _mm256_cmpgt_epi32(_mm256_set1_epi32(img.height), _mm256_add_epi32(y0, one)));
  const __m256 ax = _mm256_sub_ps(x, _mm256_cvtepi32_ps(x0)), ay = _mm256_sub_ps(y, _mm256_cvtepi32_ps(y0));
  const __m256 bx = _mm256_sub_ps(_mm256_set1_ps(1.f), ax), by = _mm256_sub_ps(_mm256_set1_ps(1.f), ay);
  const __m256i rs = _mm256_set1_epi32(int(img.row_stride)), nine = _mm256_set1_epi32(9);
  const __m256i r0 = _mm256_mullo_epi32(y0, rs), r1 = _mm256_mullo_epi32(y1, rs);
  const __m256i c0 = _mm256_mullo_epi32(x0, nine), c1 = _mm256_mullo_epi32(x1, nine);
  const __m256i i00 = _mm256_add_epi32(r0, c0), i10 = _mm256_add_epi32(r0, c1);
  const __m256i i01 = _mm256_add_epi32(r1, c0), i11 = _mm256_add_epi32(r1, c1);
  for (int c = 0; c < 9; ++c) {
    const float* base = img.data + c;
    const __m256 v00 = _mm256_i32gather_ps(base, i00, 4), v10 = _mm256_i32gather_ps(base, i10, 4);
    const __m256 v01 = _mm256_i32gather_ps(base, i01, 4), v11 = _mm256_i32gather_ps(base, i11, 4);
    // (1 − ay)·((1 − ax)·v00 + ax·v10) + ay·((1 − ax)·v01 + ax·v11)
    const __m256 top = _mm256_add_ps(_mm256_mul_ps(bx, v00), _mm256_mul_ps(ax, v10));
    const __m256 bottom = _mm256_add_ps(_mm256_mul_ps(bx, v01), _mm256_mul_ps(ax, v11));
    s[c] = _mm256_add_ps(_mm256_mul_ps(by, top), _mm256_mul_ps(ay, bottom));
  }
  const __m256 n = _mm256_sqrt_ps(dot3(s[0], s[1], s[2], s[0], s[1], s[2]));
  for (int c = 0; c < 3; ++c) e[c] = _mm256_sub_ps(_mm256_div_ps(s[c], n), q[c]);
  return dot3(e[0], e[1], e[2], e[0], e[1], e[2]);
}

/// project_rays_lockstep<8>'s numbers for the ray image img (gather_indexable(img) must hold).
RAYSLAM_AVX2_NOFMA_FN void project_rays8_avx2(const ImageView<const float, 9>& img, const Eigen::Vector3f (&q)[8],
                                              Eigen::Vector2f (&p)[8], bool (&converged)[8], int max_iter,
                                              float lambda_init, float convergence_thresh) {
  const detail::LmBounds box = detail::lm_bounds(img);
  const __m256 ulo = _mm256_set1_ps(box.umin), vlo = _mm256_set1_ps(box.vmin);
  const __m256 uhi = _mm256_set1_ps(box.umax), vhi = _mm256_set1_ps(box.vmax);
  alignas(32) float in[5][8];  // q's three coordinates and p's two, lane by lane
  for (int k = 0; k < 8; ++k) {
    in[0][k] = q[k].x(), in[1][k] = q[k].y(), in[2][k] = q[k].z();
    in[3][k] = p[k].x(), in[4][k] = p[k].y();
  }
  const __m256 qv[3] = {_mm256_load_ps(in[0]), _mm256_load_ps(in[1]), _mm256_load_ps(in[2])};
  __m256 px = clamp8(_mm256_load_ps(in[3]), ulo, uhi), py = clamp8(_mm256_load_ps(in[4]), vlo, vhi);
  __m256 lambda = _mm256_set1_ps(lambda_init), conv = _mm256_setzero_ps();
  const __m256 thresh = _mm256_set1_ps(convergence_thresh);
  __m256 s[9], e[3], sn[9], en[3];
  __m256 cost = max_iter > 0 ? ray_cost8(img, px, py, qv, s, e) : _mm256_setzero_ps();
  for (int it = 0; it < max_iter; ++it) {
    const __m256 a = _mm256_add_ps(dot3(s[3], s[4], s[5], s[3], s[4], s[5]), lambda);
    const __m256 b = dot3(s[3], s[4], s[5], s[6], s[7], s[8]);
    const __m256 d = _mm256_add_ps(dot3(s[6], s[7], s[8], s[6], s[7], s[8]), lambda);
    const __m256 sign = _mm256_set1_ps(-0.f);  // negation flips the sign bit (−x, not 0 − x)
    const __m256 g0 = _mm256_xor_ps(sign, dot3(s[3], s[4], s[5], e[0], e[1], e[2]));
    const __m256 g1 = _mm256_xor_ps(sign, dot3(s[6], s[7], s[8], e[0], e[1], e[2]));
    const __m256 det = _mm256_sub_ps(_mm256_mul_ps(a, d), _mm256_mul_ps(b, b));
    const __m256 dx = _mm256_div_ps(_mm256_sub_ps(_mm256_mul_ps(d, g0), _mm256_mul_ps(b, g1)), det);
    const __m256 dy = _mm256_div_ps(_mm256_sub_ps(_mm256_mul_ps(a, g1), _mm256_mul_ps(b, g0)), det);
    const __m256 nx = clamp8(_mm256_add_ps(dx, px), ulo, uhi), ny = clamp8(_mm256_add_ps(dy, py), vlo, vhi);
    const __m256 cost_new = ray_cost8(img, nx, ny, qv, sn, en);
    const __m256 acc = _mm256_cmp_ps(cost_new, cost, _CMP_LT_OQ);
    px = _mm256_blendv_ps(px, nx, acc);
    py = _mm256_blendv_ps(py, ny, acc);
    for (int c = 0; c < 9; ++c) s[c] = _mm256_blendv_ps(s[c], sn[c], acc);
    for (int c = 0; c < 3; ++c) e[c] = _mm256_blendv_ps(e[c], en[c], acc);
    cost = _mm256_blendv_ps(cost, cost_new, acc);
    lambda = _mm256_blendv_ps(_mm256_mul_ps(lambda, _mm256_set1_ps(10.f)), _mm256_mul_ps(lambda, _mm256_set1_ps(0.1f)),
                              acc);
    conv = _mm256_cmp_ps(cost, thresh, _CMP_LT_OQ);  // the accepted cost, or the kept one
  }
  alignas(32) float ox[8], oy[8];
  _mm256_store_ps(ox, px);
  _mm256_store_ps(oy, py);
  const int cm = _mm256_movemask_ps(conv);
  for (int k = 0; k < 8; ++k) {
    p[k] = Eigen::Vector2f(ox[k], oy[k]);
    converged[k] = (cm >> k) & 1;
  }
}

#undef RAYSLAM_AVX2_NOFMA_FN

}  // namespace detail
#endif

/// project_rays_lockstep<K> on the host: eight pixels in AVX2 lanes where the CPU has it (and prm.simd), the
/// portable lockstep loop otherwise; the same numbers either way.
template <int K>
inline void project_rays_on_host(const ImageView<const float, 9>& img, const Eigen::Vector3f (&q)[K],
                                 Eigen::Vector2f (&p)[K], bool (&converged)[K], const MatchParams& prm) {
#if RAYSLAM_REFINE_AVX2
  if constexpr (K == 8) {
    if (prm.simd && detail::cpu_has_avx2_fma() && detail::gather_indexable(img)) {
      detail::project_rays8_avx2(img, q, p, converged, prm.max_iter, prm.lambda_init, prm.convergence_thresh);
      return;
    }
  }
#endif
  project_rays_lockstep<K>(img, q, p, converged, prm);
}

}  // namespace match
}  // namespace rayslam
