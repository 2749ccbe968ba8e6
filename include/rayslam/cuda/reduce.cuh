#pragma once
/// \file reduce.cuh
/// Deterministic block reductions of per-thread accumulators of K doubles (PackedNormalEquations7: K = 37).
/// Each block writes one partial; sum_partials adds a segment's partials in index order. For a fixed launch
/// geometry the result is bitwise reproducible from run to run (no atomics on values).
#include "rayslam/cuda/runtime.cuh"

namespace rayslam {
namespace cuda {

/// Sums v[0..K) over the block (blockDim.x a multiple of 32, ≤ 1024) into out[0..K) (written by thread 0's warp).
/// Warp shuffles first, then one shared-memory row per warp.
template <int K>
__device__ inline void block_sum_to(double (&v)[K], double* out) {
  __shared__ double warp_sums[32][K];
  const int lane = threadIdx.x & 31, warp = threadIdx.x >> 5, nwarps = blockDim.x >> 5;
#pragma unroll
  for (int k = 0; k < K; ++k) {
    double x = v[k];
#pragma unroll
    for (int off = 16; off > 0; off >>= 1) x += __shfl_down_sync(0xffffffffu, x, off);
    if (lane == 0) warp_sums[warp][k] = x;
  }
  __syncthreads();
  if (warp == 0) {
    for (int k = lane; k < K; k += 32) {
      double s = 0.0;
      for (int w = 0; w < nwarps; ++w) s += warp_sums[w][k];
      out[k] = s;
    }
  }
  __syncthreads();
}

namespace kernels {

/// out[seg·K + k] = Σ_b partials[(seg·nparts + b)·K + k], b in order; one block per segment.
template <int K>
__global__ void sum_partials(const double* partials, int nparts, double* out) {
  const std::size_t seg = blockIdx.x;
  for (int k = threadIdx.x; k < K; k += blockDim.x) {
    double s = 0.0;
    for (int b = 0; b < nparts; ++b) s += partials[(seg * nparts + b) * K + k];
    out[seg * K + k] = s;
  }
}

}  // namespace kernels
}  // namespace cuda
}  // namespace rayslam
