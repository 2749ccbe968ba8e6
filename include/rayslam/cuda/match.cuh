#pragma once
/// \file match.cuh
/// Dense matching on the GPU: the ray image (rays, then gradients) and the per-pixel projective LM + descriptor
/// refinement + occlusion test, all through match.hpp's device-callable functions (ray_image_rays,
/// ray_image_gradients, match_pixel), so every pixel gets the numbers the CPU policies compute (up to the float
/// summation order of float-descriptor dot products, which Eigen vectorises on the host).
///
/// match_batch_device matches several pairs in one launch per stage (grid.y = pair), as the backend needs for both
/// directions of every new edge; all views point to device memory. The ray image is built as 9 planes
/// (projective.hpp's RayPlanes), and image 1's descriptors are first rewritten as chunk planes (refine.hpp's
/// ChunkedDescriptors; one read and one write of them per pair): the LM's and the refinement's loads then read
/// contiguous runs where neighbouring pixels have neighbouring matches — L1 wavefronts are what bound the kernel.
#include <cstdint>
#include <vector>

#include "rayslam/cuda/runtime.cuh"
#include "rayslam/match/match.hpp"

namespace rayslam {
namespace cuda {

/// One pair for the batched matcher; every pointer is device memory. D11/D21 may be empty (no refinement);
/// idx_init and p_out may be null.
template <class S, class T, int F>
struct MatchPair {
  PointmapView<const S> X11, X21;
  ImageView<const T, F> D11, D21;
  const std::int32_t* idx_init = nullptr;
  std::int32_t* idx_out = nullptr;
  std::uint8_t* valid_out = nullptr;
  float* p_out = nullptr;
};

namespace kernels {

template <class S, class T, int F>
__global__ void ray_image_rays(const MatchPair<S, T, F>* pairs, float* rays, int N) {
  const int n = blockIdx.x * blockDim.x + threadIdx.x;
  if (n >= N) return;
  const MatchPair<S, T, F>& pr = pairs[blockIdx.y];
  const int W = pr.X11.width;
  match::ray_image_rays(pr.X11, n % W, n / W, match::RayPlanes<float>(rays + std::size_t(blockIdx.y) * N * 9, W, pr.X11.height));
}

template <class S, class T, int F>
__global__ void ray_image_gradients(const MatchPair<S, T, F>* pairs, float* rays, int N) {
  const int n = blockIdx.x * blockDim.x + threadIdx.x;
  if (n >= N) return;
  const MatchPair<S, T, F>& pr = pairs[blockIdx.y];
  const match::RayPlanes<float> img(rays + std::size_t(blockIdx.y) * N * 9, pr.X11.width, pr.X11.height);
  match::ray_image_gradients(img, n % pr.X11.width, n / pr.X11.width);
}

template <class S, class T, int F, bool Aligned16>
__global__ void chunk_descriptors(const MatchPair<S, T, F>* pairs, match::Chunk16* chunks, int N) {
  const int n = blockIdx.x * blockDim.x + threadIdx.x;
  if (n >= N) return;
  constexpr int K = match::ChunkedDescriptors<T, F>::kChunks;
  match::chunk_descriptor<T, F, Aligned16>(pairs[blockIdx.y].D11, n, chunks + std::size_t(blockIdx.y) * N * K);
}

/// chunks: image 1's descriptors of every pair as chunk planes (Chunked), or unused (the pairs' D11 views are read).
template <class S, class T, int F, bool Chunked>
__global__ void match_pixels(const MatchPair<S, T, F>* pairs, const float* rays, const match::Chunk16* chunks, int N,
                             match::MatchParams prm) {
  const int n = blockIdx.x * blockDim.x + threadIdx.x;
  if (n >= N) return;
  const MatchPair<S, T, F>& pr = pairs[blockIdx.y];
  const match::RayPlanes<const float> img(rays + std::size_t(blockIdx.y) * N * 9, pr.X11.width, pr.X11.height);
  if constexpr (Chunked) {
    match::ChunkedDescriptors<T, F> d11;
    if (chunks && pr.D11.data) {
      d11.data = chunks + std::size_t(blockIdx.y) * N * match::ChunkedDescriptors<T, F>::kChunks;
      d11.width = pr.D11.width;
      d11.height = pr.D11.height;
    }
    match::match_pixel<S, T, F>(n, img, pr.X11, pr.X21, d11, pr.D21, pr.idx_init, prm, pr.idx_out, pr.valid_out,
                                pr.p_out);
  } else {
    match::match_pixel<S, T, F>(n, img, pr.X11, pr.X21, pr.D11, pr.D21, pr.idx_init, prm, pr.idx_out, pr.valid_out,
                                pr.p_out);
  }
}

}  // namespace kernels

/// The matcher's device scratch (Context::workspace): the host-view entry point's uploads and outputs, the batch's
/// pair descriptors, ray images and descriptor chunks, and the batched edge matching's confidences (slam/cuda/prediction.cuh).
struct MatchScratch {
  Scratch x11, x21, d11, d21, init, idx, valid, p, rays, pairs, chunks, q;
};

/// Matches `pairs` (host array of descriptors over device memory, all of one size) on ctx's stream. Asynchronous:
/// outputs are ready after ctx.synchronize(). Throws rayslam::Error on inconsistent sizes or a CUDA failure.
template <class S, class T, int F>
void match_batch_device(Context& ctx, const match::MatchParams& prm, const std::vector<MatchPair<S, T, F>>& pairs) {
  if (pairs.empty()) return;
  RAYSLAM_CHECK(prm.max_iter >= 0 && prm.radius >= 0 && prm.dilation_max >= 0,
                "match: max_iter, radius and dilation_max must be non-negative");
  RAYSLAM_CHECK(pairs.size() <= 65535u, "match: at most 65535 pairs per batch, got " << pairs.size());
  const int W = pairs[0].X11.width, H = pairs[0].X11.height, N = W * H;
  RAYSLAM_CHECK(W > 0 && H > 0, "match: empty image");
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    const auto& p = pairs[k];
    RAYSLAM_CHECK(p.X11.data && p.X21.data && p.idx_out && p.valid_out, "match: pair " << k << " has a null buffer");
    RAYSLAM_CHECK(p.X11.width == W && p.X11.height == H && p.X21.width == W && p.X21.height == H,
                  "match: pair " << k << " is not " << W << "x" << H);
    RAYSLAM_CHECK(!p.D11.data || (p.D11.width == W && p.D11.height == H && p.D21.data && p.D21.width == W &&
                                  p.D21.height == H),
                  "match: pair " << k << " descriptors are not " << W << "x" << H);
    RAYSLAM_CHECK(!p.D11.data == !pairs[0].D11.data, "match: pair " << k << " differs from pair 0 in having descriptors");
  }
  const cudaStream_t st = ctx.stream();
  MatchScratch& ws = ctx.workspace<MatchScratch>();
  auto* dpairs = ws.pairs.get<MatchPair<S, T, F>>(pairs.size());
  RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(dpairs, pairs.data(), pairs.size() * sizeof(MatchPair<S, T, F>),
                                     cudaMemcpyHostToDevice, st));
  float* rays = ws.rays.get<float>(pairs.size() * std::size_t(N) * 9);
  const dim3 grid(blocks_for(N), unsigned(pairs.size()));
  kernels::ray_image_rays<S, T, F><<<grid, kThreads, 0, st>>>(dpairs, rays, N);
  RAYSLAM_CUDA_CHECK_LAUNCH("match: ray_image_rays kernel");
  kernels::ray_image_gradients<S, T, F><<<grid, kThreads, 0, st>>>(dpairs, rays, N);
  RAYSLAM_CUDA_CHECK_LAUNCH("match: ray_image_gradients kernel");
  if constexpr ((F * sizeof(T)) % 16 == 0) {
    match::Chunk16* chunks = nullptr;
    if (prm.dilation_max > 0 && pairs[0].D11.data) {  // all pairs have descriptors or none (checked above)
      const std::size_t K = match::ChunkedDescriptors<T, F>::kChunks;
      chunks = ws.chunks.get<match::Chunk16>(pairs.size() * std::size_t(N) * K);
      bool aligned = true;
      for (const auto& p : pairs) aligned = aligned && match::descriptors_aligned16(p.D11);
      if (aligned)
        kernels::chunk_descriptors<S, T, F, true><<<grid, kThreads, 0, st>>>(dpairs, chunks, N);
      else
        kernels::chunk_descriptors<S, T, F, false><<<grid, kThreads, 0, st>>>(dpairs, chunks, N);
      RAYSLAM_CUDA_CHECK_LAUNCH("match: chunk_descriptors kernel");
    }
    kernels::match_pixels<S, T, F, true><<<grid, kThreads, 0, st>>>(dpairs, rays, chunks, N, prm);
  } else {
    kernels::match_pixels<S, T, F, false><<<grid, kThreads, 0, st>>>(dpairs, rays, nullptr, N, prm);
  }
  RAYSLAM_CUDA_CHECK_LAUNCH("match: match_pixels kernel");
}

/// One pair, device memory (see match_batch_device).
template <class S, class T, int F>
void match_device(Context& ctx, const match::MatchParams& prm, const MatchPair<S, T, F>& pair) {
  match_batch_device(ctx, prm, std::vector<MatchPair<S, T, F>>{pair});
}

/// exec::Cuda through match::match_into (host views, already checked there): upload, match, download.
template <class S, class T, int F>
void device_match_into(const Policy& policy, const match::MatchParams& prm, const PointmapView<const S>& X11,
                       const PointmapView<const S>& X21, const ImageView<const T, F>& D11,
                       const ImageView<const T, F>& D21, const std::int32_t* idx_init, std::int32_t* idx_out,
                       std::uint8_t* valid_out, float* p_out) {
  with_host_views(policy, [&](Context& ctx) {
    const std::size_t N = std::size_t(X11.width) * X11.height;
    MatchScratch& ws = ctx.workspace<MatchScratch>();
    MatchPair<S, T, F> p;
    p.X11 = ctx.upload(ws.x11, X11);
    p.X21 = ctx.upload(ws.x21, X21);
    p.D11 = ctx.upload(ws.d11, D11);
    p.D21 = ctx.upload(ws.d21, D21);
    p.idx_init = ctx.upload(ws.init, idx_init, N);
    p.idx_out = ws.idx.get<std::int32_t>(N);
    p.valid_out = ws.valid.get<std::uint8_t>(N);
    p.p_out = p_out ? ws.p.get<float>(2 * N) : nullptr;
    match_device(ctx, prm, p);
    ctx.download(idx_out, p.idx_out, N);
    ctx.download(valid_out, p.valid_out, N);
    if (p_out) ctx.download(p_out, p.p_out, 2 * N);
  });
}

}  // namespace cuda
}  // namespace rayslam
