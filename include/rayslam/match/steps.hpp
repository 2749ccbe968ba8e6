#pragma once
/// \file steps.hpp
/// The matching steps one at a time over caller arrays, for callers that run the rest of match.hpp themselves — the
/// reference's Python loop calls its extension's `iter_proj` and `refine_matches` this way:
///  * ray_image_into: the 9-channel ray image [r, ∂r/∂u, ∂r/∂v] of a pointmap (projective.hpp);
///  * project_rays_into: the projective LM from float starts p_init (sub-pixel warm starts: a previous frame's p),
///    with its per-pixel `converged` flag kept apart;
///  * refine_matches_into: descriptor refinement from given integer matches (int32 or int64 [u, v] pairs).
/// Each pixel runs the same device-callable function as match_pixel, so these give match()'s numbers.
#include <cstddef>
#include <cstdint>
#include <type_traits>

#include "rayslam/core/error.hpp"
#include "rayslam/core/image.hpp"
#include "rayslam/exec/policy.hpp"
#include "rayslam/match/projective.hpp"
#include "rayslam/match/projective_avx2.hpp"
#include "rayslam/match/refine.hpp"

namespace rayslam {
namespace match {

namespace detail {
template <class Policy>
constexpr void require_host_policy() {
  static_assert(!exec::is_device_policy<Policy>::value,
                "match steps: host arrays under the seq or par policy (match() runs the whole match on the device)");
}
inline void check_lm_params(const MatchParams& prm, const char* who) {
  RAYSLAM_CHECK(prm.max_iter >= 0, who << ": max_iter must be non-negative, not " << prm.max_iter);
  RAYSLAM_CHECK(prm.lambda_init > 0 && std::isfinite(prm.lambda_init),
                who << ": lambda_init must be positive and finite, not " << prm.lambda_init);
  RAYSLAM_CHECK(prm.convergence_thresh >= 0 && std::isfinite(prm.convergence_thresh),
                who << ": the cost threshold must be non-negative and finite, not " << prm.convergence_thresh);
}
/// An int64 coordinate as an int that cannot overflow in u + i·d (far outside any image stays far outside).
RAYSLAM_HD inline int clamp_coordinate(long long x) {
  return x < -(1LL << 28) ? -(1 << 28) : (x > (1LL << 28) ? (1 << 28) : int(x));
}
}  // namespace detail

/// The ray image of X into `rays` (same size as X; any row stride).
template <class Policy, class S>
void ray_image_into(const Policy& policy, const PointmapView<const S>& X, const ImageView<float, 9>& rays) {
  detail::require_host_policy<Policy>();
  X.check("ray image: X");
  rays.check("ray image: rays", X.width, X.height);
  const int W = X.width;
  exec::for_each_index(policy, std::ptrdiff_t(W) * X.height,
                       [&](std::ptrdiff_t k) { ray_image_rays(X, int(k % W), int(k / W), rays); });
  exec::for_each_index(policy, std::ptrdiff_t(W) * X.height,
                       [&](std::ptrdiff_t k) { ray_image_gradients(rays, int(k % W), int(k / W)); });
}

/// Pixel n's start for project_rays_into: its target ray and its warm start (a non-finite one becomes 0, which the
/// clamp then puts on the image).
RAYSLAM_HD inline void project_ray_start(std::ptrdiff_t n, const float* q, const float* p_init, Eigen::Vector3f& qn,
                                         Eigen::Vector2f& p) {
  qn = Eigen::Vector3f(q[3 * n], q[3 * n + 1], q[3 * n + 2]);
  p = Eigen::Vector2f(p_init[2 * n], p_init[2 * n + 1]);
  if (!(sm::isfinite(p.x()) && sm::isfinite(p.y()))) p.setZero();
}

/// Pixel n of project_rays_into (device-callable: the CUDA path, rayslam/cuda/array_kernels.cuh, runs it too). Img is
/// the ray image as ImageView<const float, 9> (interleaved) or RayPlanes<const float> (projective.hpp; the same
/// samples either way).
template <class Img>
RAYSLAM_HD inline void project_ray_at(std::ptrdiff_t n, const MatchParams& prm, const Img& rays, const float* q,
                                      const float* p_init, float* p_out, std::uint8_t* converged_out) {
  Eigen::Vector3f qn;
  Eigen::Vector2f p;
  project_ray_start(n, q, p_init, qn, p);
  converged_out[n] = project_ray(rays, qn, p, prm) ? 1 : 0;
  p_out[2 * n] = p.x();
  p_out[2 * n + 1] = p.y();
}

/// Match n of refine_matches_into (device-callable, as project_ray_at). A start far outside the image never moves
/// (no candidate lies inside): it comes back as given. Image1 is ImageView<const T, F> or ChunkedDescriptors<T, F>
/// (refine.hpp; the same scores either way).
template <class T, int F, class Index, class Image1>
RAYSLAM_HD inline void refine_match_at(std::ptrdiff_t n, const MatchParams& prm, const Image1& D11, const T* D21,
                                       const Index* p_in, Index* p_out) {
  const Index u0 = p_in[2 * n], v0 = p_in[2 * n + 1];
  const int uc = detail::clamp_coordinate(u0), vc = detail::clamp_coordinate(v0);
  int u = uc, v = vc;
  refine_pixel<T, F>(D11, D21 + std::ptrdiff_t(F) * n, u, v, prm);
  const bool unmoved = (uc != u0 || vc != v0) && u == uc && v == vc;
  p_out[2 * n] = unmoved ? u0 : Index(u);
  p_out[2 * n + 1] = unmoved ? v0 : Index(v);
}

/// For n in [0, count): the LM of project_ray for the target ray q[3n..3n+2] (taken as given: the caller normalises)
/// from p_init[2n..2n+1] = (u, v) into p_out (may be p_init) and converged_out[n] ∈ {0, 1}. Uses max_iter,
/// lambda_init and convergence_thresh of prm.
template <class Policy>
void project_rays_into(const Policy& policy, const MatchParams& prm, const ImageView<const float, 9>& rays,
                       const float* q, const float* p_init, std::ptrdiff_t count, float* p_out,
                       std::uint8_t* converged_out) {
  detail::require_host_policy<Policy>();
  detail::check_lm_params(prm, "project_rays");
  rays.check("project_rays: rays");
  RAYSLAM_CHECK(count >= 0, "project_rays: negative count " << count);
  RAYSLAM_CHECK(count == 0 || (q && p_init && p_out && converged_out), "project_rays: null array");
  constexpr int K = 8;  // pixels per host lockstep group (project_rays_on_host), the same numbers as one by one
  exec::for_each_index(policy, (count + K - 1) / K, [&](std::ptrdiff_t g) {
    const std::ptrdiff_t n = g * K;
    if (n + K > count) {
      for (std::ptrdiff_t m = n; m < count; ++m) project_ray_at(m, prm, rays, q, p_init, p_out, converged_out);
      return;
    }
    Eigen::Vector3f qs[K];
    Eigen::Vector2f ps[K];
    bool conv[K];
    for (int k = 0; k < K; ++k) project_ray_start(n + k, q, p_init, qs[k], ps[k]);
    project_rays_on_host<K>(rays, qs, ps, conv, prm);
    for (int k = 0; k < K; ++k) {
      converged_out[n + k] = conv[k] ? 1 : 0;
      p_out[2 * (n + k)] = ps[k].x();
      p_out[2 * (n + k) + 1] = ps[k].y();
    }
  });
}

/// For n in [0, count): refine_pixel from the integer match p_in[2n..2n+1] = (u, v) in image 1 for the descriptor
/// D21[n·F …] into p_out (may be p_in). Index is int32 or int64. Uses radius, dilation_max and reference_arithmetic.
template <class Policy, class T, int F, class Index>
void refine_matches_into(const Policy& policy, const MatchParams& prm, const ImageView<const T, F>& D11, const T* D21,
                         const Index* p_in, std::ptrdiff_t count, Index* p_out) {
  detail::require_host_policy<Policy>();
  static_assert(std::is_same<Index, std::int32_t>::value || std::is_same<Index, std::int64_t>::value,
                "refine_matches: matches are int32 or int64 (u, v) pairs");
  D11.check("refine_matches: D11");
  RAYSLAM_CHECK(prm.radius >= 0 && prm.dilation_max >= 0,
                "refine_matches: radius and dilation_max must be non-negative, not " << prm.radius << " and "
                                                                                     << prm.dilation_max);
  RAYSLAM_CHECK(count >= 0, "refine_matches: negative count " << count);
  RAYSLAM_CHECK(count == 0 || (D21 && p_in && p_out), "refine_matches: null array");
  exec::for_each_index(policy, count,
                       [&](std::ptrdiff_t n) { refine_match_at<T, F>(n, prm, D11, D21, p_in, p_out); });
}

}  // namespace match
}  // namespace rayslam
