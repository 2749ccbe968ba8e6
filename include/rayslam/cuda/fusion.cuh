#pragma once
/// \file fusion.cuh
/// Pointmap fusion on the GPU: fusion.hpp's fuse_pixel per pixel. The map's counters and the best_score decision
/// stay in track::fuse (host, shared by every policy); only the per-pixel update runs here.
#include "rayslam/cuda/runtime.cuh"
#include "rayslam/track/fusion.hpp"

namespace rayslam {
namespace cuda {
namespace kernels {

template <int Unused = 0>  // a template, so the header can be included by several translation units
__global__ void fuse_pixels(track::FusionOp op, float* X, float* C, PointmapView<const float> Xn,
                                   ImageView<const float, 1> Cn) {
  const int n = blockIdx.x * blockDim.x + threadIdx.x;
  if (n >= Xn.width * Xn.height) return;
  track::fuse_pixel(op, X + 3 * std::size_t(n), C + n, Xn.at(n), Cn.at(n)[0]);
}

}  // namespace kernels

/// The per-pixel update over device memory: X (3 floats per pixel) and C of the map, the new prediction's views.
/// Asynchronous on ctx's stream.
inline void fuse_pixels_device(Context& ctx, track::FusionOp op, float* X, float* C,
                               const PointmapView<const float>& X_new, const ImageView<const float, 1>& C_new) {
  RAYSLAM_CHECK(X && C && X_new.data && C_new.data, "fuse: null device buffer");
  RAYSLAM_CHECK(C_new.width == X_new.width && C_new.height == X_new.height, "fuse: C_new and X_new differ in size");
  kernels::fuse_pixels<><<<blocks_for(X_new.size()), kThreads, 0, ctx.stream()>>>(op, X, C, X_new, C_new);
  RAYSLAM_CUDA_CHECK_LAUNCH("fuse: fuse_pixels kernel");
}

/// exec::Cuda through track::fuse (host map and views): upload, update, download the map.
inline void device_fuse_pixels(const Policy& policy, track::FusionOp op, float* X, float* C,
                               const PointmapView<const float>& X_new, const ImageView<const float, 1>& C_new) {
  Context& ctx = policy.context();
  const auto lock = ctx.acquire();
  const std::size_t N = std::size_t(X_new.width) * X_new.height;
  const cudaStream_t st = ctx.stream();
  float* dX = ctx.scratch<float>(Slot::fuse_x, 3 * N);
  float* dC = ctx.scratch<float>(Slot::fuse_c, N);
  if (op != track::FusionOp::copy) {
    RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(dX, X, 3 * N * sizeof(float), cudaMemcpyHostToDevice, st));
    RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(dC, C, N * sizeof(float), cudaMemcpyHostToDevice, st));
  }
  fuse_pixels_device(ctx, op, dX, dC, ctx.upload(Slot::fuse_xn, X_new), ctx.upload(Slot::fuse_cn, C_new));
  RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(X, dX, 3 * N * sizeof(float), cudaMemcpyDeviceToHost, st));
  RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(C, dC, N * sizeof(float), cudaMemcpyDeviceToHost, st));
  ctx.synchronize();
}

}  // namespace cuda
}  // namespace rayslam
