#pragma once
/// \file track.cuh
/// Frame-to-keyframe tracking on the GPU. The correspondences are prepared once per call (tracker.hpp's
/// track_correspondence, per keyframe pixel), then every IRLS iteration evaluates all of them on the device
/// (residual::accumulate_pose_packed: the model in double, the robust weights and a thread's share of JᵀWJ in float,
/// as the dense backend does; the same per-correspondence functions as the CPU), reduces them to the 7×7 system in two deterministic passes, and takes the Gauss–Newton step
/// in a one-thread tail of the second pass (track_loop.hpp's track_step, the step every policy takes). The loop's
/// state stays in device memory: iterations are queued in chunks without a host round trip, and the host reads the
/// state (and the preparation's counts) once per chunk — once per call when tracking converges within the first.
#include <math_constants.h>

#include <climits>
#include <cstdint>
#include <vector>

#include "rayslam/core/cast.hpp"
#include "rayslam/cuda/reduce.cuh"
#include "rayslam/cuda/runtime.cuh"
#include "rayslam/track/tracker.hpp"

namespace rayslam {
namespace cuda {

/// A prepared correspondence: source and measurement points (after the model's prepare_*), measurement pixel, q,
/// stored in S (prepared in double either way).
template <class S>
struct PreparedCorrespondence {
  S xs[3], xm[3], um, vm, q;
  RAYSLAM_HD static PreparedCorrespondence make(const Eigen::Vector3d& xs, const Eigen::Vector3d& xm, double um,
                                                double vm, double q) {
    PreparedCorrespondence c;
    for (int d = 0; d < 3; ++d) {
      c.xs[d] = S(xs[d]);
      c.xm[d] = S(xm[d]);
    }
    c.um = S(um);
    c.vm = S(vm);
    c.q = S(q);
    return c;
  }
};
using TrackCorrespondence = PreparedCorrespondence<double>;

/// A Sim(3) by value for kernel arguments.
struct Sim3Params {
  double p[8];
  static Sim3Params of(const lie::Sim3d& T) {
    Sim3Params s;
    for (int k = 0; k < 8; ++k) s.p[k] = T.params()[k];
    return s;
  }
  RAYSLAM_HD lie::Sim3d get() const { return lie::Sim3d(lie::Map<const lie::Sim3d>(p)); }
};

namespace kernels {

/// counts: [0] keyframe pixels with match ∧ q > Q_conf, [1] distinct matched frame pixels, [2] usable, [3] the
/// first pixel whose idx is out of range (INT_MAX: none).
template <class Model>
__global__ void track_prepare(Model model, track::TrackParams prm, track::TrackInput in, int N, unsigned* seen,
                              TrackCorrespondence* corr, std::uint8_t* usable, int* counts) {
  const int n = blockIdx.x * blockDim.x + threadIdx.x;
  bool kf = false, unique = false, use = false;
  if (n < N && in.valid[n]) {
    const int j = in.idx[n];
    if (j < 0 || j >= N) {
      atomicMin(&counts[3], n);
    } else {
      unique = atomicExch(&seen[j], 1u) == 0u;
      kf = in.q[n] > prm.Q_conf;
      Eigen::Vector3d xs, xm;
      double um, vm;
      use = track::track_correspondence(model, prm, in, n, j, xs, xm, um, vm);
      if (use) corr[n] = TrackCorrespondence::make(xs, xm, um, vm, double(in.q[n]));
    }
  }
  if (n < N) usable[n] = use ? 1 : 0;
  const int a = __syncthreads_count(kf), b = __syncthreads_count(unique), c = __syncthreads_count(use);
  if (threadIdx.x == 0) {
    if (a) atomicAdd(&counts[0], a);
    if (b) atomicAdd(&counts[1], b);
    if (c) atomicAdd(&counts[2], c);
  }
}

/// Adds the usable correspondences k = begin, begin + stride, … < n to acc (per thread; then block_sum_to).
template <class Model, class Loss, class A>
__device__ inline void accumulate_correspondences(const Model& model, const Loss& loss, robust::Weighting mode,
                                                  const lie::Sim3d& T, const TrackCorrespondence* corr,
                                                  const std::uint8_t* usable, int begin, int n, int stride,
                                                  residual::PackedNormalEquations7<A>& acc) {
  robust::with_weighting(mode, [&](robust::Weighting m) {
    for (int k = begin; k < n; k += stride) {
      if (!usable[k]) continue;
      const TrackCorrespondence c = corr[k];
      residual::accumulate_pose_packed(model, loss, m, T, Eigen::Vector3d(c.xs[0], c.xs[1], c.xs[2]),
                                       Eigen::Vector3d(c.xm[0], c.xm[1], c.xm[2]), c.um, c.vm, c.q, acc);
    }
  });
}

/// One linearisation at the loop state's pose and robust scale (nothing once the loop is done). With a loss that
/// casts to float (every loss of this library), the backend's mixed precision (backend.cuh): the model and ∂r/∂T in
/// double, the robust weights, rows and a thread's few sums in float (37 registers instead of 74: 128 in all, two
/// blocks per multiprocessor instead of one), the block's and the grid's sums in double.
template <class Model, class Loss>
__global__ void __launch_bounds__(kThreads) track_linearize(Model model, Loss loss, robust::Weighting mode,
                                                             const track::detail::TrackLoop* state,
                                                             const TrackCorrespondence* corr, const std::uint8_t* usable,
                                                             int N, double* partials) {
  if (state->done) return;
  const robust::Scaled<Loss> scaled{loss, typename Loss::Scalar(state->mu2())};
  const int begin = int(blockIdx.x * blockDim.x + threadIdx.x), stride = int(gridDim.x * blockDim.x);
  if constexpr (has_cast<Loss, float>::value) {
    residual::PackedNormalEquations7<float> acc;
    acc.set_zero();
    accumulate_correspondences(model, scaled.template cast<float>(), mode, state->pose(), corr, usable, begin, N,
                               stride, acc);
    double v[37];
    acc.to_array(v);
    block_sum_to<37>(v, partials + std::size_t(blockIdx.x) * 37);
  } else {
    residual::PackedNormalEquations7<double> acc;
    acc.set_zero();
    accumulate_correspondences(model, scaled, mode, state->pose(), corr, usable, begin, N, stride, acc);
    block_sum_to<37>(acc.v, partials + std::size_t(blockIdx.x) * 37);
  }
}

/// The partials summed in block order (sum_partials' sums), then the loop's step on one thread.
template <int Unused = 0>  // a template, so the header can be included by several translation units
__global__ void track_step(track::detail::TrackLoopRules rules, const double* partials, int nparts,
                           track::detail::TrackLoop* state) {
  __shared__ double sum[37];
  if (state->done) return;
  for (int k = threadIdx.x; k < 37; k += blockDim.x) {
    double x = 0.0;
    for (int b = 0; b < nparts; ++b) x += partials[std::size_t(b) * 37 + k];
    sum[k] = x;
  }
  __syncthreads();
  if (threadIdx.x != 0) return;
  residual::PackedNormalEquations7<double> p;
  for (int k = 0; k < 37; ++k) p.v[k] = sum[k];
  track::detail::track_step(rules, p.unpack(), *state);
}

/// |whitened residual rows| at T (NaN where unusable), Model::Dim per correspondence, for the robust-scale start.
template <class Model>
__global__ void track_abs_rows(Model model, Sim3Params Tp, const TrackCorrespondence* corr, const std::uint8_t* usable,
                               int N, double* rows) {
  const int k = blockIdx.x * blockDim.x + threadIdx.x;
  if (k >= N) return;
  double* out = rows + std::size_t(k) * Model::Dim;
  const TrackCorrespondence& c = corr[k];
  const bool ok = usable[k] && track::detail::abs_whitened_rows(model, Tp.get(), Eigen::Vector3d(c.xs[0], c.xs[1], c.xs[2]),
                                                                Eigen::Vector3d(c.xm[0], c.xm[1], c.xm[2]), c.um, c.vm,
                                                                c.q, out);
  if (!ok)
    for (int i = 0; i < Model::Dim; ++i) out[i] = CUDART_NAN;
}

}  // namespace kernels

/// The tracker's device scratch (Context::workspace): the host-view entry point's uploads, the prepared
/// correspondences, their counts, the robust-scale rows and the reduction.
struct TrackScratch {
  Scratch xf, xk, cf, ck, idx, valid, q, psub, seen, corr, usable, status, partials, rows;
};

/// What the host reads back: track_prepare's counts and the loop's state (one copy each way).
struct TrackStatus {
  int counts[4];
  track::detail::TrackLoop loop;
};

namespace detail {

/// The linearisation kernels' grid: enough blocks to fill the device twice, fixed for a given N and device.
inline int reduction_blocks(const Context& ctx, std::ptrdiff_t n) {
  const int want = int(blocks_for(n));
  const int cap = 2 * ctx.sm_count();
  return want < cap ? want : cap;
}

/// Linearisations queued before the host first looks at the loop's state, and after that per look.
constexpr int kFirstChunk = 4, kLaterChunk = 8;

template <class Model, class Loss>
track::TrackResult track_on_device(Context& ctx, const track::TrackParams& prm, const Model& model, const Loss& loss,
                                   const track::TrackInput& in, const lie::Sim3d& T_init) {
  const int W = in.X_kf.width, H = in.X_kf.height, N = W * H;
  const cudaStream_t st = ctx.stream();
  TrackScratch& ws = ctx.workspace<TrackScratch>();
  unsigned* seen = ws.seen.get<unsigned>(std::size_t(N));
  auto* corr = ws.corr.get<TrackCorrespondence>(std::size_t(N));
  auto* usable = ws.usable.get<std::uint8_t>(std::size_t(N));
  TrackStatus* dstatus = ws.status.get<TrackStatus>(1);
  TrackStatus* hstatus = ctx.pinned<TrackStatus>(1);
  *hstatus = TrackStatus{{0, 0, 0, INT_MAX}, track::detail::TrackLoop::start(T_init, 1.0, prm.max_iters)};
  RAYSLAM_CUDA_CHECK(cudaMemsetAsync(seen, 0, std::size_t(N) * sizeof(unsigned), st));
  RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(dstatus, hstatus, sizeof(TrackStatus), cudaMemcpyHostToDevice, st));
  kernels::track_prepare<Model>
      <<<blocks_for(N), kThreads, 0, st>>>(model, prm, in, N, seen, corr, usable, dstatus->counts);
  RAYSLAM_CUDA_CHECK_LAUNCH("track: track_prepare kernel");
  auto read_status = [&] {
    RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(hstatus, dstatus, sizeof(TrackStatus), cudaMemcpyDeviceToHost, st));
    ctx.synchronize();
  };
  // The preparation's verdicts, once its counts are on the host: a bad index throws, too few matches is a status
  // (the iterations queued meanwhile are then discarded).
  track::TrackResult res;
  res.T_kf = T_init;
  auto counts_fail = [&] {
    const int* hc = hstatus->counts;
    if (hc[3] != INT_MAX) {
      const int bad = hc[3];
      std::int32_t j = 0;
      RAYSLAM_CUDA_CHECK(cudaMemcpy(&j, in.idx + bad, sizeof(j), cudaMemcpyDeviceToHost));
      RAYSLAM_CHECK(false, "track: idx[" << bad << "] = " << j << " is outside the frame (" << N << " pixels)");
    }
    res.kf_match_frac = double(hc[0]) / N;
    res.unique_frac = double(hc[1]) / N;
    res.match_frac = double(hc[2]) / N;
    if (res.match_frac < prm.min_match_frac || hc[2] == 0) {
      res.status = Status::too_few_matches;
      return true;
    }
    return false;
  };

  if (prm.anneal_robust_scale) {  // μ₀ from the rows at T_init: the counts and the rows come back first
    read_status();
    if (counts_fail()) return res;
    double* rows = ws.rows.get<double>(std::size_t(N) * Model::Dim);
    kernels::track_abs_rows<Model><<<blocks_for(N), kThreads, 0, st>>>(model, Sim3Params::of(T_init), corr, usable, N, rows);
    RAYSLAM_CUDA_CHECK_LAUNCH("track: track_abs_rows kernel");
    std::vector<double> a(std::size_t(N) * Model::Dim);
    ctx.download(a.data(), rows, a.size());
    ctx.synchronize();
    hstatus->loop = track::detail::TrackLoop::start(T_init, track::detail::anneal_start(a), prm.max_iters);
    RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(&dstatus->loop, &hstatus->loop, sizeof(track::detail::TrackLoop),
                                       cudaMemcpyHostToDevice, st));
  }

  const int nb = reduction_blocks(ctx, N);
  double* partials = ws.partials.get<double>(std::size_t(nb) * 37);
  const track::detail::TrackLoopRules rules = track::detail::loop_rules(prm);
  // At most max_iters steps plus the initial-cost linearisation of the graduated scale.
  int left = prm.max_iters + (hstatus->loop.initial_pending ? 1 : 0), chunk = kFirstChunk;
  bool counted = prm.anneal_robust_scale;
  while (true) {
    for (int k = 0; k < chunk && left > 0; ++k, --left) {
      kernels::track_linearize<Model, Loss>
          <<<nb, kThreads, 0, st>>>(model, loss, prm.weighting, &dstatus->loop, corr, usable, N, partials);
      RAYSLAM_CUDA_CHECK_LAUNCH("track: track_linearize kernel");
      kernels::track_step<><<<1, 64, 0, st>>>(rules, partials, nb, &dstatus->loop);
      RAYSLAM_CUDA_CHECK_LAUNCH("track: track_step kernel");
    }
    read_status();
    if (!counted) {
      counted = true;
      if (counts_fail()) return res;
    }
    if (hstatus->loop.done || left <= 0) break;
    chunk = kLaterChunk;
  }
  track::detail::finish_track(hstatus->loop, T_init, res);
  return res;
}

}  // namespace detail

/// Tracks with every view of `in` over device memory (sizes as track::track requires). Synchronous; serialised on ctx.
template <class Model, class Loss>
track::TrackResult track_device(Context& ctx, const track::TrackParams& prm, const Model& model, const Loss& loss,
                                const track::TrackInput& in, const lie::Sim3d& T_init) {
  track::detail::check_track_arguments(prm, in, T_init);
  const auto lock = ctx.acquire();
  return detail::track_on_device(ctx, prm, model, loss, in, T_init);
}

/// exec::Cuda through track::track (host views): upload, track on the device, return the result.
template <class Model, class Loss>
track::TrackResult device_track(const Policy& policy, const track::TrackParams& prm, const Model& model,
                                const Loss& loss, const track::TrackInput& in, const lie::Sim3d& T_init) {
  track::detail::check_track_arguments(prm, in, T_init);
  return with_host_views(policy, [&](Context& ctx) {
    const std::size_t N = std::size_t(in.X_kf.width) * in.X_kf.height;
    TrackScratch& ws = ctx.workspace<TrackScratch>();
    track::TrackInput d;
    d.X_frame = ctx.upload(ws.xf, in.X_frame);
    d.X_kf = ctx.upload(ws.xk, in.X_kf);
    d.C_frame = ctx.upload(ws.cf, in.C_frame);
    d.C_kf = ctx.upload(ws.ck, in.C_kf);
    d.idx = ctx.upload(ws.idx, in.idx, N);
    d.valid = ctx.upload(ws.valid, in.valid, N);
    d.q = ctx.upload(ws.q, in.q, N);
    d.p_sub = ctx.upload(ws.psub, in.p_sub, 2 * N);
    return detail::track_on_device(ctx, prm, model, loss, d, T_init);
  });
}

}  // namespace cuda
}  // namespace rayslam
