#pragma once
/// \file backend.cuh
/// The dense backend's linearisation on the GPU: every directed edge's normal equations at the current poses in
/// one launch (grid.y = edge), through dense_backend.hpp's dense_edge_correspondence and
/// residual::accumulate_pose_packed, then one block per edge sums its partials in order and forms the world-pose
/// blocks H_m = MᵀHM, g_m = Mᵀg (residual::edge_blocks) — the 14×14 block [[H_m, −H_m], [−H_m, H_m]] and the
/// gradient (−g_m, g_m) of the pair. 58 numbers per edge come back; the sparse solve stays with the host's
/// linear solver (CHOLMOD), which the measured sizes (≤ a few hundred keyframes × 7) favour.
///
/// Precision: when the loss provides cast<float>() (every loss of this library does), the correspondences are
/// prepared in double (as on the CPU) and stored in float (the pointmaps they come from are float); per
/// correspondence P = T·X_s, the model (residual, Jacobian, √information) and ∂r/∂T are evaluated in double, then
/// the robust weights, the weighted rows and their rank-one updates in float (residual::accumulate_pose_packed into
/// PackedNormalEquations7<float>); a thread sums at most kPerThread correspondences in float, and everything after
/// that (block, edge, H_m = MᵀHM) is summed in double. On the CPU tests' problems that keeps H within ~3e-8
/// relative and the Gauss–Newton step within ~1e-6 relative of all-double (the issue allows 1e-4 on blocks), with
/// fewer registers and half the memory traffic. A loss without cast<float>() is evaluated all in double.
#include <algorithm>
#include <cstdint>
#include <memory>
#include <type_traits>
#include <typeinfo>
#include <utility>
#include <vector>

#include "rayslam/core/cast.hpp"
#include "rayslam/cuda/reduce.cuh"
#include "rayslam/cuda/runtime.cuh"
#include "rayslam/cuda/track.cuh"
#include "rayslam/solve/dense_backend.hpp"

namespace rayslam {
namespace cuda {

/// One directed edge (i ← j) over device memory, in the data layer's views: the keyframes' canonical maps and C/N,
/// and the edge's matches (one entry per pixel of j; p_sub may be null).
struct DeviceEdgeView {
  int i = 0, j = 0;
  KeyframeView kf_i, kf_j;
  DenseMatchesView matches;
};

/// Per edge: T_ij and M = Adj(T_WC_i⁻¹) (row-major 7×7).
struct EdgePoses {
  Sim3Params T_ij;
  double M[49];
};

constexpr int kEdgeOut = 58;  ///< per edge: H_m (49, row-major), g_m (7), cost, rows

/// A prepared correspondence rounded to float, for the float linearisation (36 bytes instead of 72).
using EdgeCorrespondenceF = PreparedCorrespondence<float>;

/// True when the backend accumulates with Loss in float (the loss provides cast<float>()).
template <class Loss>
constexpr bool linearizes_in_float = has_cast<Loss, float>::value;

/// Correspondences per thread and linearisation at most (with enough blocks to fill the device): bounds the float
/// partial sums' rounding.
constexpr int kPerThread = 32;

namespace kernels {

/// Pose-independent preparation, once per linearizer: pixel k of edge e → its correspondence (points after the
/// model's prepare_*, measurement pixel, q) and a usable flag, at corr[e·stride + k].
template <class Model, class Corr>
__global__ void edge_prepare(Model model, float C_conf, float Q_conf, const DeviceEdgeView* edges, std::size_t stride,
                             Corr* corr, std::uint8_t* usable) {
  const DeviceEdgeView e = edges[blockIdx.y];
  const int k = blockIdx.x * blockDim.x + threadIdx.x;
  const int N = e.kf_j.X.width * e.kf_j.X.height;
  if (k >= N) return;
  Eigen::Vector3d xs, xm;
  double um, vm;
  const bool use = solve::dense_edge_correspondence(model, C_conf, Q_conf, e.kf_i, e.kf_j, e.matches, k, xs, xm, um, vm);
  const std::size_t o = std::size_t(blockIdx.y) * stride + std::size_t(k);
  usable[o] = use ? 1 : 0;
  if (use) corr[o] = Corr::make(xs, xm, um, vm, double(e.matches.q[k]));
}

/// Per iteration: edge blockIdx.y's prepared correspondences at its T_ij into one partial per block.
template <class Model, class Loss, int MinBlocks>
__global__ void __launch_bounds__(kThreads, MinBlocks) edge_linearize(Model model, Loss loss, robust::Weighting mode,
                                                                       const int* sizes, const EdgePoses* poses,
                                                                       std::size_t stride,
                                                                       const TrackCorrespondence* corr,
                                                                       const std::uint8_t* usable, double* partials) {
  const std::size_t e = blockIdx.y;
  residual::PackedNormalEquations7<double> acc;
  acc.set_zero();
  accumulate_correspondences(model, loss, mode, poses[e].T_ij.get(), corr + e * stride, usable + e * stride,
                             blockIdx.x * blockDim.x + threadIdx.x, sizes[e], gridDim.x * blockDim.x, acc);
  block_sum_to<37>(acc.v, partials + (e * gridDim.x + blockIdx.x) * 37);
}

/// The mixed form of edge_linearize: the model in double, LossF the loss's float cast, the correspondences stored
/// in float; the thread's float sums go to the block reduction in double.
template <class Model, class LossF, int MinBlocks>
__global__ void __launch_bounds__(kThreads, MinBlocks)
    edge_linearize_float(Model model, LossF loss, robust::Weighting mode, const int* sizes, const EdgePoses* poses,
                         std::size_t stride, const EdgeCorrespondenceF* corr, const std::uint8_t* usable,
                         double* partials) {
  const std::size_t e = blockIdx.y;
  const lie::Sim3d T = poses[e].T_ij.get();
  residual::PackedNormalEquations7<float> acc;
  acc.set_zero();
  const EdgeCorrespondenceF* c = corr + e * stride;
  const std::uint8_t* u = usable + e * stride;
  robust::with_weighting(mode, [&](robust::Weighting m) {
    for (int k = int(blockIdx.x * blockDim.x + threadIdx.x); k < sizes[e]; k += int(gridDim.x * blockDim.x)) {
      if (!u[k]) continue;
      const EdgeCorrespondenceF x = c[k];
      residual::accumulate_pose_packed(model, loss, m, T, Eigen::Vector3d(x.xs[0], x.xs[1], x.xs[2]),
                                       Eigen::Vector3d(x.xm[0], x.xm[1], x.xm[2]), double(x.um), double(x.vm),
                                       double(x.q), acc);
    }
  });
  double v[37];
  acc.to_array(v);
  block_sum_to<37>(v, partials + (e * gridDim.x + blockIdx.x) * 37);
}

template <int Unused = 0>  // a template, so the header can be included by several translation units
__global__ void edge_finalize(const double* partials, int nparts, const EdgePoses* poses, double* out) {
  __shared__ double s[37];
  const std::size_t e = blockIdx.x;
  for (int k = threadIdx.x; k < 37; k += blockDim.x) {
    double x = 0.0;
    for (int b = 0; b < nparts; ++b) x += partials[(e * nparts + b) * 37 + k];
    s[k] = x;
  }
  __syncthreads();
  if (threadIdx.x != 0) return;
  residual::PackedNormalEquations7<double> p;
  for (int k = 0; k < 37; ++k) p.v[k] = s[k];
  Eigen::Matrix<double, 7, 7> M;
  for (int r = 0; r < 7; ++r)
    for (int c = 0; c < 7; ++c) M(r, c) = poses[e].M[7 * r + c];
  const residual::EdgeBlocks<double> b = residual::edge_blocks(p.unpack(), M);
  double* o = out + e * kEdgeOut;
  for (int r = 0; r < 7; ++r)
    for (int c = 0; c < 7; ++c) o[7 * r + c] = b.Hm(r, c);
  for (int r = 0; r < 7; ++r) o[49 + r] = b.gm[r];
  o[56] = b.cost;
  o[57] = double(b.rows);
}

}  // namespace kernels

/// The linearizer's per-call device scratch (Context::workspace): the edges' poses, the blocks' partial sums and
/// the finalised blocks.
struct EdgeScratch {
  Scratch poses, partials, out;
};

/// Linearises a fixed set of edges at any poses. Built over device views (edge_views) or, through
/// device_dense_linearizer, over host keyframes and edges it uploads once and owns. The prepared correspondences
/// take 37 bytes per pixel per edge of device memory in float (58 edges at 512×384: 0.42 GB), 73 in double.
class DenseLinearizer {
 public:
  /// min_blocks_per_sm: the linearisation kernel's register budget (sm_90). 1: without spilling (double: 186
  /// registers, one 256-thread block per SM; mixed: 128, two blocks); 2: capped for more resident warps (double:
  /// ≤ 128, two blocks; mixed: ≤ 80, three blocks), with some spilling.
  DenseLinearizer(Context& ctx, const solve::DenseBackendParams& prm, std::vector<DeviceEdgeView> edges,
                  int min_blocks_per_sm = 1)
      : ctx_(&ctx), prm_(prm), edges_(std::move(edges)), min_blocks_(min_blocks_per_sm) {
    RAYSLAM_CHECK(min_blocks_ == 1 || min_blocks_ == 2, "cuda dense linearizer: min_blocks_per_sm must be 1 or 2");
    int maxN = 0;
    for (const auto& e : edges_) {
      const KeyframeView &ki = e.kf_i, &kj = e.kf_j;
      RAYSLAM_CHECK(ki.X.data && kj.X.data && ki.C.data && kj.C.data && e.matches.has_index() && e.matches.valid && e.matches.q,
                    "cuda dense linearizer: edge (" << e.i << ", " << e.j << ") has a null buffer");
      RAYSLAM_CHECK(kj.C.width == kj.X.width && kj.C.height == kj.X.height && ki.C.width == ki.X.width &&
                        ki.C.height == ki.X.height,
                    "cuda dense linearizer: edge (" << e.i << ", " << e.j << ") confidences differ in size");
      maxN = std::max(maxN, kj.X.size());
      sizes_.push_back(kj.X.size());
    }
    maxN_ = maxN;
    RAYSLAM_CHECK(edges_.size() <= 65535u, "cuda dense linearizer: at most 65535 edges, got " << edges_.size());
    // Blocks per edge: at most kPerThread correspondences per thread, and the device filled about twice over by all
    // edges together; at least one, at most one thread per pixel.
    const int E = int(edges_.size() ? edges_.size() : 1);
    const std::int64_t per_block = std::int64_t(kThreads) * kPerThread;
    const int by_rounding = int((std::int64_t(maxN) + per_block - 1) / per_block);
    bpe_ = std::max(1, std::min(int(blocks_for(maxN)), std::max(by_rounding, (2 * ctx.sm_count() + E - 1) / E)));
    const auto lock = ctx.acquire();
    // Pooled device memory (the context's stream-ordered pool keeps it between optimisations): a linearizer per
    // optimisation then costs no cudaMalloc and no synchronising cudaFree, the prepared correspondences included.
    dedges_ = PooledBuffer<DeviceEdgeView>(ctx, std::max<std::size_t>(edges_.size(), 1));
    dsizes_ = PooledBuffer<int>(ctx, std::max<std::size_t>(sizes_.size(), 1));
    dedges_.upload(edges_, ctx.stream());
    dsizes_.upload(sizes_, ctx.stream());
  }
  DenseLinearizer(DenseLinearizer&&) = default;

  int blocks_per_edge() const { return bpe_; }
  std::size_t num_edges() const { return edges_.size(); }

  /// Blocks of every edge (in construction order) at the world poses T_WC.
  template <class Model, class Loss>
  std::vector<residual::EdgeBlocks<double>> linearize(const Model& model, const Loss& loss,
                                                      const std::vector<lie::Sim3d>& T_WC) const {
    static_assert(std::is_same<typename Model::Scalar, double>::value, "the backend evaluates models in double");
    const std::size_t E = edges_.size();
    std::vector<residual::EdgeBlocks<double>> out(E);
    if (E == 0) return out;
    std::vector<EdgePoses> poses(E);
    for (std::size_t k = 0; k < E; ++k) {
      const auto& e = edges_[k];
      RAYSLAM_CHECK(e.i >= 0 && e.j >= 0 && std::size_t(e.i) < T_WC.size() && std::size_t(e.j) < T_WC.size(),
                    "cuda dense linearizer: edge (" << e.i << ", " << e.j << ") outside " << T_WC.size() << " poses");
      const lie::Sim3d Ti_inv = T_WC[std::size_t(e.i)].inverse();
      poses[k].T_ij = Sim3Params::of(Ti_inv * T_WC[std::size_t(e.j)]);
      const Eigen::Matrix<double, 7, 7> M = Ti_inv.Adj();
      for (int r = 0; r < 7; ++r)
        for (int c = 0; c < 7; ++c) poses[k].M[7 * r + c] = M(r, c);
    }
    Context& ctx = *ctx_;
    const auto lock = ctx.acquire();
    const cudaStream_t st = ctx.stream();
    EdgeScratch& ws = ctx.workspace<EdgeScratch>();
    const EdgePoses* dposes = ctx.upload(ws.poses, poses.data(), E);
    double* partials = ws.partials.get<double>(E * std::size_t(bpe_) * 37);
    double* dout = ws.out.get<double>(E * kEdgeOut);
    const dim3 grid{static_cast<unsigned>(bpe_), static_cast<unsigned>(E)};
    const std::size_t stride = std::size_t(maxN_);
    // The kernel instance for the register budget (min_blocks_), then one launch.
    if constexpr (linearizes_in_float<Loss>) {
      const auto lf = loss.template cast<float>();
      using LF = std::decay_t<decltype(lf)>;
      const auto* corr = prepare<Model, EdgeCorrespondenceF>(model);
      const auto kernel = min_blocks_ == 2 ? &kernels::edge_linearize_float<Model, LF, 3>
                                           : &kernels::edge_linearize_float<Model, LF, 2>;
      kernel<<<grid, kThreads, 0, st>>>(model, lf, prm_.weighting, dsizes_.data(), dposes, stride, corr,
                                        usable_.data(), partials);
    } else {
      const auto* corr = prepare<Model, TrackCorrespondence>(model);
      const auto kernel =
          min_blocks_ == 2 ? &kernels::edge_linearize<Model, Loss, 2> : &kernels::edge_linearize<Model, Loss, 1>;
      kernel<<<grid, kThreads, 0, st>>>(model, loss, prm_.weighting, dsizes_.data(), dposes, stride, corr,
                                        usable_.data(), partials);
    }
    RAYSLAM_CUDA_CHECK_LAUNCH("dense backend: edge_linearize kernel");
    kernels::edge_finalize<><<<unsigned(E), 64, 0, st>>>(partials, bpe_, dposes, dout);
    RAYSLAM_CUDA_CHECK_LAUNCH("dense backend: edge_finalize kernel");
    double* h = ctx.pinned<double>(E * kEdgeOut);
    ctx.download(h, dout, E * kEdgeOut);
    ctx.synchronize();
    for (std::size_t k = 0; k < E; ++k) {
      const double* o = h + k * kEdgeOut;
      for (int r = 0; r < 7; ++r)
        for (int c = 0; c < 7; ++c) out[k].Hm(r, c) = o[7 * r + c];
      for (int r = 0; r < 7; ++r) out[k].gm[r] = o[49 + r];
      out[k].cost = o[56];
      out[k].rows = int(o[57]);
    }
    return out;
  }

  /// Device copies this linearizer holds (shared with the context's ResidentStore, or from its pool); kept alive
  /// with it.
  std::vector<std::shared_ptr<const void>>& owned() { return owned_; }

 private:
  /// The pose-independent correspondences of every edge (evaluated in the model's scalar, stored as Corr), prepared
  /// at the first linearisation and again whenever the model or the storage changes (models are compared byte for
  /// byte: they are small trivially copyable structs). Called under the lock.
  template <class Model, class Corr>
  const Corr* prepare(const Model& model) const {
    static_assert(std::is_trivially_copyable<Model>::value, "device residual models must be trivially copyable");
    const unsigned char* b = reinterpret_cast<const unsigned char*>(&model);
    std::vector<unsigned char> key(b, b + sizeof(Model));
    Corr* corr = reinterpret_cast<Corr*>(corr_.data());
    if (prepared_ && key == model_key_ && model_type_ && *model_type_ == typeid(Model) && corr_type_ &&
        *corr_type_ == typeid(Corr))
      return corr;
    const std::size_t total = edges_.size() * std::size_t(maxN_);
    if (corr_.capacity() < total * sizeof(Corr)) corr_ = PooledBuffer<unsigned char>(*ctx_, total * sizeof(Corr));
    if (usable_.capacity() < total) usable_ = PooledBuffer<std::uint8_t>(*ctx_, total);
    corr = reinterpret_cast<Corr*>(corr_.data());
    const cudaStream_t st = ctx_->stream();
    kernels::edge_prepare<Model, Corr><<<dim3(blocks_for(maxN_), unsigned(edges_.size())), kThreads, 0, st>>>(
        model, prm_.C_conf, prm_.Q_conf, dedges_.data(), std::size_t(maxN_), corr, usable_.data());
    RAYSLAM_CUDA_CHECK_LAUNCH("dense backend: edge_prepare kernel");
    model_key_ = std::move(key);
    model_type_ = &typeid(Model);
    corr_type_ = &typeid(Corr);
    prepared_ = true;
    return corr;
  }

  Context* ctx_;
  solve::DenseBackendParams prm_;
  std::vector<DeviceEdgeView> edges_;
  PooledBuffer<DeviceEdgeView> dedges_;
  std::vector<int> sizes_;
  PooledBuffer<int> dsizes_;
  std::vector<std::shared_ptr<const void>> owned_;
  int bpe_ = 1, maxN_ = 0, min_blocks_ = 1;
  // The prepared correspondences (mutable: linearize() is logically const and prepares on first use).
  mutable PooledBuffer<unsigned char> corr_;  // TrackCorrespondence or EdgeCorrespondenceF (the pool aligns for both)
  mutable PooledBuffer<std::uint8_t> usable_;
  mutable std::vector<unsigned char> model_key_;
  mutable const std::type_info* model_type_ = nullptr;
  mutable const std::type_info* corr_type_ = nullptr;
  mutable bool prepared_ = false;
};

/// exec::Cuda through solve::optimize_dense / dense_marginal_covariances: the keyframes the active edges use and the
/// edges' arrays on the device for all iterations. Keyframes and edges with a uid (System's do) stay in the context's
/// ResidentStore between optimisations and are uploaded only when new or changed (a keyframe's version); the store
/// then keeps what this optimisation uses and lets the rest go. Those without one are read in place where they are
/// (packed) memory of the context's device — a GPU caller's tensors — and otherwise copied for this optimisation
/// into the context's pool.
inline DenseLinearizer device_dense_linearizer(const Policy& policy, const solve::DenseBackendParams& prm,
                                               const std::vector<solve::DenseKeyframe>& kfs,
                                               const std::vector<const solve::DenseEdge*>& active) {
  Context& ctx = policy.context();
  std::vector<std::shared_ptr<const void>> owned;
  std::vector<KeyframeView> dk(kfs.size());
  std::vector<bool> need(kfs.size(), false);
  for (const auto* e : active) need[std::size_t(e->i)] = need[std::size_t(e->j)] = true;
  std::vector<DeviceEdgeView> views;
  views.reserve(active.size());
  enum Kind : int { kf_X, kf_C, edge_idx, edge_valid, edge_q, edge_p_sub, edge_idx64 };
  with_host_views(ctx, [&](Context& ctx) {
    const cudaStream_t st = ctx.stream();
    ResidentStore& store = ctx.resident();
    // Device memory for `bytes` filled by fill(pointer): the store's kept copy under (kind, uid, version) when
    // uid ≠ 0, else one for this optimisation from the context's stream-ordered pool (no cudaMalloc, and no cudaFree
    // waiting for the device when it goes).
    auto copy = [&](int kind, std::uint64_t uid, std::uint64_t version, std::size_t bytes,
                    const auto& fill) -> const unsigned char* {
      if (uid != 0) {
        ResidentStore::Buffer b = store.get(kind, uid, version, bytes, fill);
        owned.push_back(b);
        return b->data();
      }
      auto b = std::make_shared<PooledBuffer<unsigned char>>(ctx, bytes);
      fill(b->data());
      owned.push_back(b);
      return b->data();
    };
    // Unkept views of this device's memory (a GPU caller's tensors) are read in place: no copy.
    auto put_bytes = [&](int kind, std::uint64_t uid, const void* src, std::size_t bytes) -> const void* {
      if (bytes == 0 || !src) return nullptr;
      if (uid == 0 && device_readable(ctx, src)) return src;
      return copy(kind, uid, 0, bytes, [&](unsigned char* d) {
        RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(d, src, bytes, cudaMemcpyDefault, st));  // host or device memory
      });
    };
    auto put = [&](int kind, std::uint64_t uid, const auto& v) -> const void* {
      return put_bytes(kind, uid, v.data(), v.size() * sizeof(v[0]));
    };
    auto put_view = [&](int kind, const solve::DenseKeyframe& k, const auto& v) {
      using V = std::decay_t<decltype(v)>;
      using T = std::remove_const_t<typename V::Element>;
      const std::size_t row = std::size_t(v.width) * V::channels;
      if (k.uid == 0 && std::size_t(v.row_stride) == row && device_readable(ctx, v.data))
        return ImageView<const T, V::channels>(v.data, v.width, v.height);  // packed device memory: in place
      const unsigned char* d = copy(kind, k.uid, k.version, row * std::size_t(v.height) * sizeof(T),
                                    [&](unsigned char* dst) {
        RAYSLAM_CUDA_CHECK(cudaMemcpy2DAsync(dst, row * sizeof(T), v.data, std::size_t(v.row_stride) * sizeof(T),
                                             row * sizeof(T), std::size_t(v.height), cudaMemcpyDefault, st));
      });
      return ImageView<const T, V::channels>(reinterpret_cast<const T*>(d), v.width, v.height);
    };
    for (std::size_t k = 0; k < kfs.size(); ++k) {
      if (!need[k]) continue;
      kfs[k].C.check("dense backend: keyframe confidence", kfs[k].X.width, kfs[k].X.height);
      dk[k] = {put_view(kf_X, kfs[k], kfs[k].X), put_view(kf_C, kfs[k], kfs[k].C)};
    }
    for (const auto* e : active) {
      DeviceEdgeView v;
      v.i = e->i;
      v.j = e->j;
      v.kf_i = dk[std::size_t(e->i)];
      v.kf_j = dk[std::size_t(e->j)];
      if (e->is_view()) {  // caller memory: one entry per pixel of keyframe j
        const std::size_t N = std::size_t(kfs[std::size_t(e->j)].X.size());
        const DenseMatchesView& m = e->external;
        v.matches.idx = static_cast<const std::int32_t*>(put_bytes(edge_idx, e->uid, m.idx, N * sizeof(std::int32_t)));
        v.matches.idx64 = static_cast<const std::int64_t*>(put_bytes(edge_idx64, e->uid, m.idx64, N * sizeof(std::int64_t)));
        v.matches.valid = static_cast<const std::uint8_t*>(put_bytes(edge_valid, e->uid, m.valid, N));
        v.matches.q = static_cast<const float*>(put_bytes(edge_q, e->uid, m.q, N * sizeof(float)));
        v.matches.p_sub = static_cast<const float*>(put_bytes(edge_p_sub, e->uid, m.p_sub, 2 * N * sizeof(float)));
      } else {
        v.matches.idx = static_cast<const std::int32_t*>(put(edge_idx, e->uid, e->idx));
        v.matches.valid = static_cast<const std::uint8_t*>(put(edge_valid, e->uid, e->valid));
        v.matches.q = static_cast<const float*>(put(edge_q, e->uid, e->q));
        v.matches.p_sub = static_cast<const float*>(put(edge_p_sub, e->uid, e->p_sub));
      }
      views.push_back(v);
    }
    store.keep_only_used();
  });  // the linearizer's constructor takes the lock itself
  DenseLinearizer lin(ctx, prm, std::move(views));
  lin.owned() = std::move(owned);
  return lin;
}

}  // namespace cuda
}  // namespace rayslam
