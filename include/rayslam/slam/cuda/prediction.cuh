#pragma once
/// \file prediction.cuh
/// Network outputs in device memory, for slam::System under exec::Cuda. A network that runs on the GPU hands over
/// its pointmaps, confidences and descriptors without a round trip through the host: a predictor whose pair()
/// returns DevicePairPrediction (write the network's outputs into it, device to device) makes System match, track
/// and fuse (cuda::ResidentFrontEnd) and match new edges on the device straight from them. The host sees a
/// prediction only where it keeps one: a new keyframe's map and retrieval features (host(), downloaded once).
///
///   DevicePairPrediction p{DeviceImagePrediction(ctx, W, H), DeviceImagePrediction(ctx, W, H)};
///   cudaMemcpyAsync(p.ii.X(), net_X_ii, …, cudaMemcpyDeviceToDevice, ctx.stream());   // C, D, Q likewise
///
/// Layouts are slam::ImagePrediction's (X: H·W·3, C: H·W, D: H·W·24, Q: H·W floats, row-major). System checks every
/// prediction as it does host ones (check_prediction: the same per-pixel test, ImagePrediction::pixel_ok, on the
/// device; the first bad pixel is named). UploadingPredictor turns a host predictor into a device one (the demo's
/// synthetic network).
#include <chrono>
#include <climits>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "rayslam/cuda/match.cuh"
#include "rayslam/cuda/runtime.cuh"
#include "rayslam/slam/config.hpp"
#include "rayslam/slam/edges.hpp"
#include "rayslam/data/dense_matches.hpp"
#include "rayslam/data/prediction.hpp"

namespace rayslam {
namespace cuda {
namespace kernels {

/// The lowest pixel failing ImagePrediction::pixel_ok into *first (atomicMin; INT_MAX: none).
template <int Unused = 0>
__global__ void first_bad_pixel(const float* X, const float* C, const float* D, const float* Q, int N, int* first) {
  const int n = blockIdx.x * blockDim.x + threadIdx.x;
  if (n < N && !slam::ImagePrediction::pixel_ok(X + 3 * std::size_t(n), C[n], Q[n],
                                                 D + std::size_t(slam::ImagePrediction::desc_dim) * n))
    atomicMin(first, n);
}

/// q[n] = √(Q_f[idx[n]] · Q_k[n]) (keyframe.hpp's match_pair and the front end's track).
template <int Unused = 0>
__global__ void match_confidence(const std::int32_t* idx, const float* Q_frame, const float* Q_kf, float* q, int N) {
  const int n = blockIdx.x * blockDim.x + threadIdx.x;
  if (n < N) q[n] = ::rayslam::match_confidence(Q_frame[idx[n]], Q_kf[n]);
}

}  // namespace kernels

/// One image's prediction arrays in device memory (slam::ImagePrediction's layout) and its size.
struct DeviceImageViews {
  const float *X = nullptr, *C = nullptr, *D = nullptr, *Q = nullptr;
  int width = 0, height = 0;
};

/// The matcher's pair for image 1 = a (its own frame) and image 2 = b (in image 1's frame), both W×H: the points, and
/// the descriptors when prm refines. The outputs are the caller's to set.
inline MatchPair<float, float, slam::ImagePrediction::desc_dim> prediction_match_pair(const match::MatchParams& prm,
                                                                                     const DeviceImageViews& a,
                                                                                     const DeviceImageViews& b) {
  constexpr int F = slam::ImagePrediction::desc_dim;
  MatchPair<float, float, F> m;
  m.X11 = PointmapView<const float>(a.X, a.width, a.height);
  m.X21 = PointmapView<const float>(b.X, b.width, b.height);
  if (prm.dilation_max > 0) {
    m.D11 = ImageView<const float, F>(a.D, a.width, a.height);
    m.D21 = ImageView<const float, F>(b.D, b.width, b.height);
  }
  return m;
}

/// One image's prediction in device memory (the context's pool), with a host copy made on first demand.
class DeviceImagePrediction {
 public:
  static constexpr int desc_dim = slam::ImagePrediction::desc_dim;

  DeviceImagePrediction() = default;
  /// Room for a width×height prediction on ctx; the caller writes X(), C(), D(), Q() (ordered with ctx's stream).
  DeviceImagePrediction(Context& ctx, int width, int height) : ctx_(&ctx), w_(width), h_(height) {
    RAYSLAM_CHECK(width >= 1 && height >= 1, "DeviceImagePrediction: size " << width << "x" << height);
    const auto lock = ctx.acquire();
    const std::size_t n = std::size_t(width) * std::size_t(height);
    X_ = PooledBuffer<float>(ctx, 3 * n);
    C_ = PooledBuffer<float>(ctx, n);
    D_ = PooledBuffer<float>(ctx, std::size_t(desc_dim) * n);
    Q_ = PooledBuffer<float>(ctx, n);
  }
  /// A copy of a host prediction (sizes checked; values are checked where System uses it).
  DeviceImagePrediction(Context& ctx, const slam::ImagePrediction& p) : DeviceImagePrediction(ctx, p.width, p.height) {
    const std::size_t n = std::size_t(size());
    RAYSLAM_CHECK(p.X.size() == 3 * n && p.C.size() == n && p.D.size() == std::size_t(desc_dim) * n && p.Q.size() == n,
                  "DeviceImagePrediction: host arrays have sizes X " << p.X.size() << ", C " << p.C.size() << ", D "
                                                                     << p.D.size() << ", Q " << p.Q.size() << " for "
                                                                     << n << " pixels");
    const auto lock = ctx.acquire();
    const cudaStream_t st = ctx.stream();
    RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(X(), p.X.data(), 3 * n * sizeof(float), cudaMemcpyHostToDevice, st));
    RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(C(), p.C.data(), n * sizeof(float), cudaMemcpyHostToDevice, st));
    RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(D(), p.D.data(), desc_dim * n * sizeof(float), cudaMemcpyHostToDevice, st));
    RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(Q(), p.Q.data(), n * sizeof(float), cudaMemcpyHostToDevice, st));
  }

  int width() const { return w_; }
  int height() const { return h_; }
  int size() const { return w_ * h_; }
  float* X() const { return X_.data(); }
  float* C() const { return C_.data(); }
  float* D() const { return D_.data(); }
  float* Q() const { return Q_.data(); }
  PointmapView<const float> points() const { return {X_.data(), w_, h_}; }
  ImageView<const float, 1> conf() const { return {C_.data(), w_, h_}; }
  ImageView<const float, desc_dim> desc() const { return {D_.data(), w_, h_}; }
  ImageView<const float, 1> desc_conf() const { return {Q_.data(), w_, h_}; }
  DeviceImageViews views() const { return {X_.data(), C_.data(), D_.data(), Q_.data(), w_, h_}; }

  Context& context() const {
    RAYSLAM_CHECK(ctx_, "DeviceImagePrediction: empty (made without a context)");
    return *ctx_;
  }
  /// The host copy, downloaded on first use and kept (a new keyframe's map, retrieval features).
  const slam::ImagePrediction& host() const {
    if (host_) return *host_;
    Context& ctx = context();
    auto h = std::make_unique<slam::ImagePrediction>();
    h->width = w_;
    h->height = h_;
    const std::size_t n = std::size_t(size());
    h->X.resize(3 * n);
    h->C.resize(n);
    h->D.resize(std::size_t(desc_dim) * n);
    h->Q.resize(n);
    const auto lock = ctx.acquire();
    const cudaStream_t st = ctx.stream();
    RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(h->X.data(), X(), 3 * n * sizeof(float), cudaMemcpyDeviceToHost, st));
    RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(h->C.data(), C(), n * sizeof(float), cudaMemcpyDeviceToHost, st));
    RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(h->D.data(), D(), desc_dim * n * sizeof(float), cudaMemcpyDeviceToHost, st));
    RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(h->Q.data(), Q(), n * sizeof(float), cudaMemcpyDeviceToHost, st));
    ctx.synchronize();
    host_ = std::move(h);
    return *host_;
  }

 private:
  Context* ctx_ = nullptr;
  int w_ = 0, h_ = 0;
  PooledBuffer<float> X_, C_, D_, Q_;
  mutable std::unique_ptr<slam::ImagePrediction> host_;
};

/// The pair (i, j) in device memory: ii = image i, ji = image j, both in frame i (slam::PairPrediction's meaning).
struct DevicePairPrediction {
  DeviceImagePrediction ii, ji;
  double scale = 1.0;
};

/// check_prediction's device scratch (Context::workspace): the first bad pixel's index.
struct PredictionCheckScratch {
  Scratch first;
};

/// slam::ImagePrediction::check for a device prediction: the size, then ImagePrediction::pixel_ok over every pixel
/// on the device; the first bad pixel is named with check()'s message. Throws rayslam::Error.
inline void check_prediction(const DeviceImagePrediction& p, int expect_w, int expect_h, const std::string& what) {
  RAYSLAM_CHECK(p.width() == expect_w && p.height() == expect_h,
                what << ": prediction is " << p.width() << "x" << p.height() << ", expected " << expect_w << "x"
                     << expect_h);
  Context& ctx = p.context();
  const int N = p.size();
  int bad = INT_MAX;
  with_host_views(ctx, [&](Context& ctx) {
    const cudaStream_t st = ctx.stream();
    Scratch& ws = ctx.workspace<PredictionCheckScratch>().first;
    const int* first = ctx.upload(ws, &bad, 1);
    kernels::first_bad_pixel<><<<blocks_for(N), kThreads, 0, st>>>(p.X(), p.C(), p.D(), p.Q(), N, ws.get<int>(1));
    RAYSLAM_CUDA_CHECK_LAUNCH("check_prediction: first_bad_pixel kernel");
    ctx.download(&bad, first, 1);
  });
  if (bad == INT_MAX) return;
  const slam::ImagePrediction& h = p.host();  // a malformed prediction: the message needs the pixel's values
  const std::size_t k = std::size_t(bad);
  ::rayslam::detail::throw_error(__FILE__, __LINE__,
                                 slam::ImagePrediction::pixel_problem(what, bad % p.width(), bad / p.width(),
                                                                      &h.X[3 * k], h.C[k], h.Q[k]));
}

/// The host copy System needs of a device prediction (argument-dependent twin of slam::host_of).
inline const slam::ImagePrediction& host_of(const DeviceImagePrediction& p) { return p.host(); }

/// A host predictor (mono, pair returning host predictions) whose pairs are uploaded into device predictions — the
/// demo's synthetic network under exec::Cuda. upload_s(): seconds spent uploading (part of System's predictor
/// time, as a GPU network's own output would be).
template <class HostPredictor>
class UploadingPredictor {
 public:
  UploadingPredictor(HostPredictor& p, Context& ctx) : p_(&p), ctx_(&ctx) {}
  slam::ImagePrediction mono(int f) { return p_->mono(f); }
  DevicePairPrediction pair(int i, int j) {
    const slam::PairPrediction h = p_->pair(i, j);
    const auto t0 = std::chrono::steady_clock::now();
    DevicePairPrediction d{DeviceImagePrediction(*ctx_, h.ii), DeviceImagePrediction(*ctx_, h.ji), h.scale};
    {
      const auto lock = ctx_->acquire();
      ctx_->synchronize();
    }
    upload_s_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return d;
  }
  double upload_s() const { return upload_s_; }
  HostPredictor& host() { return *p_; }

 private:
  HostPredictor* p_;
  Context* ctx_;
  double upload_s_ = 0;
};

/// keyframe.hpp's match_pairs for device pair predictions (argument-dependent lookup): every pair matched in one
/// batched launch per stage (match_batch_device), q formed on the device, the edges' arrays downloaded. pairs[k]
/// gives the edge (ij[k].first ← ij[k].second).
inline std::vector<slam::DirectedEdge> match_pairs(const Policy& policy, const slam::SystemConfig& cfg,
                                                   const std::vector<const DevicePairPrediction*>& pairs,
                                                   const std::vector<std::pair<int, int>>& ij,
                                                   match::MatchWorkspace&) {
  RAYSLAM_CHECK(pairs.size() == ij.size(), "match_pairs: " << pairs.size() << " pairs, " << ij.size() << " edges");
  std::vector<slam::DirectedEdge> out(pairs.size());
  if (pairs.empty()) return out;
  std::vector<solve::DenseEdge> edges(pairs.size());
  const int W = pairs[0]->ii.width(), H = pairs[0]->ii.height(), N = W * H;
  for (const auto* p : pairs)
    RAYSLAM_CHECK(p && p->ii.width() == W && p->ii.height() == H && p->ji.width() == W && p->ji.height() == H,
                  "match_pairs: the pairs' images are not all " << W << "x" << H);
  const std::size_t n_px = static_cast<std::size_t>(N), K = pairs.size();
  std::vector<float> psub(2 * n_px * K);
  with_host_views(policy, [&](Context& ctx) {
    const cudaStream_t st = ctx.stream();
    MatchScratch& ws = ctx.workspace<MatchScratch>();
    auto* idx = ws.idx.get<std::int32_t>(K * n_px);
    auto* valid = ws.valid.get<std::uint8_t>(K * n_px);
    float* pd = ws.p.get<float>(2 * K * n_px);
    float* q = ws.q.get<float>(K * n_px);
    std::vector<MatchPair<float, float, slam::ImagePrediction::desc_dim>> batch(K);
    for (std::size_t k = 0; k < K; ++k) {
      auto& m = batch[k] = prediction_match_pair(cfg.matching, pairs[k]->ii.views(), pairs[k]->ji.views());
      m.idx_out = idx + k * n_px;
      m.valid_out = valid + k * n_px;
      m.p_out = pd + 2 * k * n_px;
    }
    match_batch_device(ctx, cfg.matching, batch);
    for (std::size_t k = 0; k < K; ++k) {
      kernels::match_confidence<><<<blocks_for(N), kThreads, 0, st>>>(idx + k * n_px, pairs[k]->ii.Q(),
                                                                      pairs[k]->ji.Q(), q + k * n_px, N);
      RAYSLAM_CUDA_CHECK_LAUNCH("match_pairs: match_confidence kernel");
    }
    for (std::size_t k = 0; k < K; ++k) {
      solve::DenseEdge& e = edges[k];
      e.idx.resize(n_px);
      e.valid.resize(n_px);
      e.q.resize(n_px);
      ctx.download(e.idx.data(), idx + k * n_px, n_px);
      ctx.download(e.valid.data(), valid + k * n_px, n_px);
      ctx.download(e.q.data(), q + k * n_px, n_px);
    }
    if (cfg.subpixel) ctx.download(psub.data(), pd, psub.size());
  });
  for (std::size_t k = 0; k < K; ++k) {
    std::vector<float> pk;
    if (cfg.subpixel)
      pk.assign(psub.begin() + std::ptrdiff_t(2 * k * n_px), psub.begin() + std::ptrdiff_t(2 * (k + 1) * n_px));
    out[k] = slam::finish_edge(std::move(edges[k]), ij[k].first, ij[k].second, std::move(pk), cfg);
  }
  return out;
}

/// keyframe.hpp's match_pair for one device pair prediction (argument-dependent lookup).
inline slam::DirectedEdge match_pair(const Policy& policy, const slam::SystemConfig& cfg, const DevicePairPrediction& p,
                                     int i, int j, match::MatchWorkspace& ws) {
  return std::move(match_pairs(policy, cfg, {&p}, {{i, j}}, ws).front());
}

}  // namespace cuda
}  // namespace rayslam
