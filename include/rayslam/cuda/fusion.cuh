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

/// The host-view fusion's device scratch (Context::workspace): the map and the new prediction.
struct FusionScratch {
  Scratch x, c, xn, cn;
};

/// exec::Cuda through track::fuse (host map and views): upload, update, download the map.
inline void device_fuse_pixels(const Policy& policy, track::FusionOp op, float* X, float* C,
                               const PointmapView<const float>& X_new, const ImageView<const float, 1>& C_new) {
  with_host_views(policy, [&](Context& ctx) {
    const std::size_t N = std::size_t(X_new.width) * X_new.height;
    FusionScratch& ws = ctx.workspace<FusionScratch>();
    float* dX = ws.x.get<float>(3 * N);
    float* dC = ws.c.get<float>(N);
    if (op != track::FusionOp::copy) {  // copy reads nothing of the old map
      ctx.upload(ws.x, X, 3 * N);
      ctx.upload(ws.c, C, N);
    }
    fuse_pixels_device(ctx, op, dX, dC, ctx.upload(ws.xn, X_new), ctx.upload(ws.cn, C_new));
    ctx.download(X, dX, 3 * N);
    ctx.download(C, dC, N);
  });
}

}  // namespace cuda
}  // namespace rayslam
