#pragma once
/// \file array_kernels.cuh
/// Kernels over arrays already in device memory, for callers that hold tensors on the GPU (the Python package's
/// CUDA path): the match steps of match/steps.hpp (the LM from float starts, refinement of int32/int64 matches)
/// and batched Lie-group operations on rows with any strides and broadcast batch dimensions. Every thread runs the
/// same device-callable function as the CPU policies. Asynchronous on the context's stream (holding its lock for the
/// launch); the caller synchronises.
#include <cstdint>

#include "rayslam/cuda/lie_batch.hpp"
#include "rayslam/cuda/runtime.cuh"
#include "rayslam/lie.hpp"
#include "rayslam/match/projective.hpp"
#include "rayslam/match/refine.hpp"
#include "rayslam/match/steps.hpp"

namespace rayslam {
namespace cuda {

namespace kernels {

/// Img: ImageView<const float, 9> (interleaved) or match::RayPlanes<const float>.
template <class Img>
__global__ void project_rays(match::MatchParams prm, Img rays, const float* q, const float* p_init, long long count,
                             float* p_out, std::uint8_t* conv) {
  const long long n = blockIdx.x * (long long)blockDim.x + threadIdx.x;
  if (n < count) match::project_ray_at(n, prm, rays, q, p_init, p_out, conv);
}

/// The interleaved ray image → its 9 planes, one thread per pixel.
template <int Unused = 0>
__global__ void ray_planes(ImageView<const float, 9> in, match::RayPlanes<float> out) {
  const long long n = blockIdx.x * (long long)blockDim.x + threadIdx.x;
  if (n >= (long long)in.width * in.height) return;
  const int u = int(n % in.width), v = int(n / in.width);
  const float* r = in.at(u, v);
#pragma unroll
  for (int c = 0; c < 9; ++c) out.at(u, v, c) = r[c];
}

/// Image1: ImageView<const T, 24> (interleaved) or match::ChunkedDescriptors<T, 24> (chunk planes).
template <class T, class Index, class Image1>
__global__ void refine_matches(match::MatchParams prm, Image1 D11, const T* D21, const Index* p_in, long long count,
                               Index* p_out) {
  const long long n = blockIdx.x * (long long)blockDim.x + threadIdx.x;
  if (n < count) match::refine_match_at<T, 24>(n, prm, D11, D21, p_in, p_out);
}

/// Image 1's interleaved descriptors → chunk planes (refine.hpp), one thread per pixel.
template <class T, bool Aligned16>
__global__ void chunk_image(ImageView<const T, 24> D, match::Chunk16* planes) {
  const long long n = blockIdx.x * (long long)blockDim.x + threadIdx.x;
  if (n < (long long)D.width * D.height) match::chunk_descriptor<T, 24, Aligned16>(D, int(n), planes);
}

/// One thread per batch item (rayslam/lie/batch.hpp: the same function the host runs per item).
template <template <class> class G, class S>
__global__ void lie_batch(LieBatch b) {
  const long long i = blockIdx.x * (long long)blockDim.x + threadIdx.x;
  if (i < b.count) lie::lie_batch_item<G, S>(b, i);
}

}  // namespace kernels

inline unsigned blocks_for_count(long long n) { return unsigned((n + kThreads - 1) / kThreads); }

/// refine_matches_device's scratch (Context::workspace): image 1's descriptors as chunk planes.
struct RefineScratch {
  Scratch chunks;
};
/// project_rays_device's scratch: the ray image as 9 planes.
struct ProjectScratch {
  Scratch planes;
};

/// match::project_rays_into over device memory.
inline void project_rays_device(Context& ctx, const match::MatchParams& prm, const ImageView<const float, 9>& rays,
                                const float* q, const float* p_init, long long count, float* p_out,
                                std::uint8_t* converged_out) {
  match::detail::check_lm_params(prm, "project_rays (device)");
  RAYSLAM_CHECK(count == 0 || (rays.data && q && p_init && p_out && converged_out), "project_rays: null device array");
  if (count == 0) return;
  const auto lock = ctx.acquire();
  const cudaStream_t st = ctx.stream();
  const long long pixels = (long long)rays.width * rays.height;
  if (pixels == 0) {
    kernels::project_rays<<<blocks_for_count(count), kThreads, 0, st>>>(prm, rays, q, p_init, count, p_out,
                                                                        converged_out);
    RAYSLAM_CUDA_CHECK_LAUNCH("project_rays kernel");
    return;
  }
  // The ray image re-laid as 9 planes first (one read and one write of it), as the matcher builds it (match.cuh):
  // a warp's bilinear samples then read one contiguous run per channel instead of 36-byte strides.
  const match::RayPlanes<float> planes(ctx.workspace<ProjectScratch>().planes.get<float>(9 * std::size_t(pixels)),
                                       rays.width, rays.height);
  kernels::ray_planes<><<<blocks_for_count(pixels), kThreads, 0, st>>>(rays, planes);
  RAYSLAM_CUDA_CHECK_LAUNCH("project_rays: ray_planes kernel");
  kernels::project_rays<<<blocks_for_count(count), kThreads, 0, st>>>(prm, match::RayPlanes<const float>(planes), q,
                                                                      p_init, count, p_out, converged_out);
  RAYSLAM_CUDA_CHECK_LAUNCH("project_rays kernel");
}

/// match::refine_matches_into over device memory (24-channel float or half descriptors, int32 or int64 matches).
template <class T, class Index>
void refine_matches_device(Context& ctx, const match::MatchParams& prm, const ImageView<const T, 24>& D11,
                           const T* D21, const Index* p_in, long long count, Index* p_out) {
  RAYSLAM_CHECK(prm.radius >= 0 && prm.dilation_max >= 0, "refine_matches: radius and dilation_max must be non-negative");
  RAYSLAM_CHECK(count == 0 || (D11.data && D21 && p_in && p_out), "refine_matches: null device array");
  if (count == 0) return;
  const auto lock = ctx.acquire();
  const cudaStream_t st = ctx.stream();
  const long long pixels = (long long)D11.width * D11.height;
  if (prm.dilation_max == 0 || pixels == 0) {  // no candidate is scored: nothing to re-lay
    kernels::refine_matches<T, Index><<<blocks_for_count(count), kThreads, 0, st>>>(prm, D11, D21, p_in, count, p_out);
    RAYSLAM_CUDA_CHECK_LAUNCH("refine_matches kernel");
    return;
  }
  // Image 1 re-laid as chunk planes first (one read and one write of it), as the matcher does (match.cuh): the
  // candidates' loads of neighbouring threads then fall in contiguous runs.
  match::Chunk16* planes = ctx.workspace<RefineScratch>().chunks.get<match::Chunk16>(
      std::size_t(pixels) * match::ChunkedDescriptors<T, 24>::kChunks);
  match::ChunkedDescriptors<T, 24> chunked;
  chunked.data = planes;
  chunked.width = D11.width;
  chunked.height = D11.height;
  if (match::descriptors_aligned16(D11))
    kernels::chunk_image<T, true><<<blocks_for_count(pixels), kThreads, 0, st>>>(D11, planes);
  else
    kernels::chunk_image<T, false><<<blocks_for_count(pixels), kThreads, 0, st>>>(D11, planes);
  RAYSLAM_CUDA_CHECK_LAUNCH("refine_matches: chunk_image kernel");
  kernels::refine_matches<T, Index><<<blocks_for_count(count), kThreads, 0, st>>>(prm, chunked, D21, p_in, count,
                                                                                  p_out);
  RAYSLAM_CUDA_CHECK_LAUNCH("refine_matches kernel");
}

/// One batched group operation over device memory.
inline void lie_batch_device(Context& ctx, const LieBatch& b) {
  RAYSLAM_CHECK(lie::lie_batch_valid(b), "lie batch: group " << int(b.group) << ", operation " << int(b.op) << ", "
                                                               << b.ndim << " batch dimensions (at most 8): out of range");
  if (b.count == 0) return;
  const auto lock = ctx.acquire();
  const unsigned g = blocks_for_count(b.count);
  const cudaStream_t st = ctx.stream();
  auto launch = [&](auto s) {
    using S = decltype(s);
    switch (b.group) {
      case LieBatch::so3: kernels::lie_batch<lie::SO3, S><<<g, kThreads, 0, st>>>(b); break;
      case LieBatch::se3: kernels::lie_batch<lie::SE3, S><<<g, kThreads, 0, st>>>(b); break;
      case LieBatch::sim3: kernels::lie_batch<lie::Sim3, S><<<g, kThreads, 0, st>>>(b); break;
    }
  };
  if (b.is_double)
    launch(double());
  else
    launch(float());
  RAYSLAM_CUDA_CHECK_LAUNCH("lie batch kernel");
}

}  // namespace cuda
}  // namespace rayslam
