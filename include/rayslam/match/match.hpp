#pragma once
/// \file match.hpp
/// Dense matching of a pair: for every pixel n of image 2, its pixel idx[n] = u + W·v in image 1.
///
/// match(policy, params, X11, X21, D11, D21, …): X11 is image 1 in frame 1, X21 image 2 in frame 1 (MASt3R's pair
/// output); D are the descriptors. Steps per pixel n (the same device-callable functions under every policy):
///  1. projective LM (projective.hpp) from the identity or a previous match;
///  2. p rounded to the nearest pixel (MatchParams::rounding; the reference truncates, which biases matches by half
///     a pixel);
///  3. descriptor refinement (refine.hpp);
///  4. valid = converged ∧ X11[p], X21_n finite ∧ ‖X11[p] − X21_n‖ < max(dist_thresh, dist_thresh_rel·‖X21_n‖),
///     tested at the final pixel (validate_after_refinement; the reference tests before refinement and never
///     re-checks). MatchParams::reference() reproduces the reference's steps and arithmetic.
/// seq and par give identical outputs (each pixel is independent).
#include <cmath>
#include <cstdint>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/core/image.hpp"
#include "rayslam/exec/policy.hpp"
#include "rayslam/match/projective.hpp"
#include "rayslam/match/projective_avx2.hpp"
#include "rayslam/match/refine.hpp"
#include "rayslam/match/steps.hpp"

namespace rayslam {
namespace match {

struct MatchResult {
  std::vector<std::int32_t> idx;   ///< for pixel n of image 2: its pixel in image 1
  std::vector<std::uint8_t> valid;  ///< 1 where the match passed convergence and the occlusion test
  std::vector<float> p;            ///< sub-pixel match (u, v): the LM result, or the refined pixel where refinement moved it
  int num_valid = 0;

  double valid_fraction() const { return idx.empty() ? 0.0 : double(num_valid) / double(idx.size()); }
};

/// Scratch memory reused across calls (the 9-channel ray image).
struct MatchWorkspace {
  std::vector<float> rays;
};

/// Step 4's occlusion test for pixel n of image 2 matched to pixel m of image 1 (NaN points fail).
template <class S>
RAYSLAM_HD inline bool match_passes_occlusion_test(const PointmapView<const S>& X11, const PointmapView<const S>& X21,
                                                   int n, int m, const MatchParams& prm) {
  const Eigen::Vector3f a = point_at(X11, m).template cast<float>();
  const Eigen::Vector3f b = point_at(X21, n).template cast<float>();
  const float dist = (a - b).norm();
  const float rel = prm.dist_thresh_rel * b.norm();
  return dist < (rel > prm.dist_thresh ? rel : prm.dist_thresh);
}

/// Step 1 for pixel n: the LM's start in image 1 (idx_init's pixel, else n's own, clamped into the image) and the
/// target ray.
template <class S>
RAYSLAM_HD inline void match_pixel_start(int n, const PointmapView<const S>& X11, const PointmapView<const S>& X21,
                                         const std::int32_t* idx_init, Eigen::Vector2f& p, Eigen::Vector3f& q) {
  const int W = X21.width;
  const int n0 = idx_init ? idx_init[n] : n;
  const int n1 = (n0 >= 0 && n0 < X11.width * X11.height) ? n0 : (n < X11.width * X11.height ? n : 0);
  p = Eigen::Vector2f(float(n1 % X11.width), float(n1 / X11.width));
  q = unit_ray(X21, n % W, n / W);
}

/// Steps 3–4 for pixel n after the LM ended at p: rounding, refinement, the occlusion test, the outputs.
template <class S, class T, int F, class Image1>
RAYSLAM_HD inline void match_pixel_finish(int n, Eigen::Vector2f p, bool converged, const PointmapView<const S>& X11,
                                          const PointmapView<const S>& X21, const Image1& D11,
                                          const ImageView<const T, F>& D21, const MatchParams& prm,
                                          std::int32_t* idx_out, std::uint8_t* valid_out, float* p_out) {
  const int W = X21.width;
  const float bias = prm.rounding == MatchParams::Rounding::nearest ? 0.5f : 0.f;  // p ≥ 0 after the clamp
  int u = int(p.x() + bias), v = int(p.y() + bias);
  bool passed = true;
  if (!prm.validate_after_refinement) passed = match_passes_occlusion_test(X11, X21, n, u + X11.width * v, prm);
  if (prm.dilation_max > 0 && D11.data && D21.data) {
    int ur = u, vr = v;
    refine_pixel<T, F>(D11, D21.at(n % W, n / W), ur, vr, prm);
    const int du = ur > u ? ur - u : u - ur, dv = vr > v ? vr - v : v - vr;
    if (!(converged && (du > dv ? du : dv) <= prm.keep_projective_within)) {
      u = ur;
      v = vr;
      p = Eigen::Vector2f(float(u), float(v));  // the sub-pixel result no longer applies
    }
  }
  if (p_out) {
    p_out[2 * n] = p.x();
    p_out[2 * n + 1] = p.y();
  }
  if (prm.validate_after_refinement) passed = match_passes_occlusion_test(X11, X21, n, u + X11.width * v, prm);
  idx_out[n] = u + X11.width * v;
  valid_out[n] = (converged && passed) ? 1 : 0;
}

/// Per-pixel steps 1–4 for pixel n; shared by every policy (and the CUDA kernels, which pass the ray image as
/// RayPlanes and image 1's descriptors as ChunkedDescriptors). The CPU policies run kLockstepPixels pixels'
/// LMs at once (project_rays_on_host), the same numbers per pixel.
template <class S, class T, int F, class Image1 = ImageView<const T, F>, class RayImage = ImageView<const float, 9>>
RAYSLAM_HD inline void match_pixel(int n, const RayImage& rays, const PointmapView<const S>& X11,
                                   const PointmapView<const S>& X21, const Image1& D11,
                                   const ImageView<const T, F>& D21, const std::int32_t* idx_init,
                                   const MatchParams& prm, std::int32_t* idx_out, std::uint8_t* valid_out,
                                   float* p_out) {
  Eigen::Vector2f p;
  Eigen::Vector3f q;
  match_pixel_start(n, X11, X21, idx_init, p, q);
  const bool converged = project_ray(rays, q, p, prm);
  match_pixel_finish<S, T, F>(n, p, converged, X11, X21, D11, D21, prm, idx_out, valid_out, p_out);
}

/// Pixels [n, n + K) through steps 1–4 with their LMs in lockstep (host policies).
template <int K, class S, class T, int F>
inline void match_pixels_lockstep(int n, const ImageView<const float, 9>& rays, const PointmapView<const S>& X11,
                                  const PointmapView<const S>& X21, const ImageView<const T, F>& D11,
                                  const ImageView<const T, F>& D21, const std::int32_t* idx_init,
                                  const MatchParams& prm, std::int32_t* idx_out, std::uint8_t* valid_out,
                                  float* p_out) {
  Eigen::Vector2f p[K];
  Eigen::Vector3f q[K];
  bool converged[K];
  for (int k = 0; k < K; ++k) match_pixel_start(n + k, X11, X21, idx_init, p[k], q[k]);
  project_rays_on_host<K>(rays, q, p, converged, prm);
  for (int k = 0; k < K; ++k)
    match_pixel_finish<S, T, F>(n + k, p[k], converged[k], X11, X21, D11, D21, prm, idx_out, valid_out, p_out);
}

/// Pixels per lockstep group on the host (the lanes of an AVX2 register).
constexpr int kLockstepPixels = 8;

/// Matches into caller memory: idx_out and valid_out hold X21.size() entries, p_out (optional) 2·X21.size().
/// X11 and X21 must have the same size (MASt3R predicts both at the network resolution); descriptors may be
/// absent (data == nullptr) to skip refinement. Throws rayslam::Error on inconsistent views.
template <class Policy, class S, class T, int F>
void match_into(const Policy& policy, const MatchParams& prm, const PointmapView<const S>& X11,
                const PointmapView<const S>& X21, const ImageView<const T, F>& D11,
                const ImageView<const T, F>& D21, const std::int32_t* idx_init, std::int32_t* idx_out,
                std::uint8_t* valid_out, float* p_out, MatchWorkspace& ws) {
  X11.check("match: X11");
  X21.check("match: X21", X11.width, X11.height);
  RAYSLAM_CHECK(prm.max_iter >= 0 && prm.radius >= 0 && prm.dilation_max >= 0,
                "match: max_iter, radius and dilation_max must be non-negative");
  RAYSLAM_CHECK(prm.lambda_init > 0 && std::isfinite(prm.lambda_init) && prm.convergence_thresh >= 0 &&
                    std::isfinite(prm.convergence_thresh) && prm.dist_thresh > 0 && prm.dist_thresh_rel >= 0 &&
                    std::isfinite(prm.dist_thresh_rel) && prm.keep_projective_within >= 0,
                "match: lambda_init must be positive and finite, convergence_thresh non-negative and finite, "
                "dist_thresh positive (not NaN), dist_thresh_rel non-negative and finite and keep_projective_within "
                "non-negative");
  RAYSLAM_CHECK(idx_out && valid_out, "match: null output buffer");
  const bool refine = prm.dilation_max > 0 && D11.data && D21.data;
  if (refine) {
    D11.check("match: D11", X11.width, X11.height);
    D21.check("match: D21", X11.width, X11.height);
  }
  if constexpr (exec::is_device_policy<Policy>::value) {
    // Host views through the device policy: rayslam/cuda/match.cuh uploads, runs the same per-pixel steps, downloads.
    (void)ws;
    device_match_into(policy, prm, X11, X21, refine ? D11 : ImageView<const T, F>(), refine ? D21 : ImageView<const T, F>(),
                      idx_init, idx_out, valid_out, p_out);
  } else {
    const int W = X11.width, H = X11.height, N = W * H;
    ws.rays.resize(std::size_t(N) * 9);
    float* rays = ws.rays.data();
    ray_image_into(policy, X11, ImageView<float, 9>(rays, W, H));
    const ImageView<const float, 9> rv(rays, W, H);
    const ImageView<const T, F> d11 = refine ? D11 : ImageView<const T, F>();
    const ImageView<const T, F> d21 = refine ? D21 : ImageView<const T, F>();
    constexpr int K = kLockstepPixels;
    exec::for_each_index(policy, (N + K - 1) / K, [&](std::ptrdiff_t g) {
      const int n = int(g) * K;
      if (n + K <= N) {
        match_pixels_lockstep<K, S, T, F>(n, rv, X11, X21, d11, d21, idx_init, prm, idx_out, valid_out, p_out);
      } else {
        for (int m = n; m < N; ++m)
          match_pixel<S, T, F>(m, rv, X11, X21, d11, d21, idx_init, prm, idx_out, valid_out, p_out);
      }
    });
  }
}

/// Convenience form returning a MatchResult. `idx_init` (optional) holds X21.size() initial matches.
template <class Policy, class S, class T, int F>
MatchResult match(const Policy& policy, const MatchParams& prm, const PointmapView<const S>& X11,
                  const PointmapView<const S>& X21, const ImageView<const T, F>& D11, const ImageView<const T, F>& D21,
                  const std::vector<std::int32_t>* idx_init = nullptr) {
  MatchResult r;
  const std::size_t N = std::size_t(X21.width > 0 && X21.height > 0 ? X21.width * X21.height : 0);
  RAYSLAM_CHECK(!idx_init || idx_init->size() == N,
                "match: idx_init has " << (idx_init ? idx_init->size() : 0) << " entries, expected " << N);
  r.idx.resize(N);
  r.valid.resize(N);
  r.p.resize(2 * N);
  MatchWorkspace ws;
  match_into(policy, prm, X11, X21, D11, D21, idx_init ? idx_init->data() : nullptr, r.idx.data(), r.valid.data(),
             r.p.data(), ws);
  for (auto v : r.valid) r.num_valid += v;
  return r;
}

}  // namespace match
}  // namespace rayslam
