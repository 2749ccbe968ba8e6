#pragma once
/// \file frontend.cuh
/// slam::System's per-frame steps under exec::Cuda with their data kept on the device: the frame's pair prediction
/// is uploaded once (or read where it is: device predictions, prediction.cuh), then matching (from the previous
/// frame's matches), q = √(Q_f[idx]·Q_k), tracking and fusion into the current keyframe's map read it there. The
/// keyframe's map stays resident between frames (keyed by Keyframe::uid and map_version) and only the fused map
/// comes back, so the host copy that the backend, the map export and culling read stays current. The per-pixel
/// arithmetic is the host path's (match_pixel, accumulate_pose_packed, Sim3::act then fuse_pixel, C/N), so both
/// give the same frames.
///
/// The interface is slam::HostFrontEnd's (slam/front_end.hpp); System finds this one through
/// make_resident_front_end(policy) (argument-dependent lookup, slam::front_end_for).
#include <cstdint>
#include <mutex>
#include <utility>
#include <vector>

#include "rayslam/cuda/match.cuh"
#include "rayslam/cuda/prediction.cuh"
#include "rayslam/cuda/runtime.cuh"
#include "rayslam/cuda/track.cuh"
#include "rayslam/slam/config.hpp"
#include "rayslam/slam/keyframe.hpp"
#include "rayslam/slam/prediction.hpp"
#include "rayslam/track/fusion.hpp"

namespace rayslam {
namespace cuda {
namespace kernels {

/// The keyframe's new prediction moved into its frame (x' = T_kf·x in double, then float), fused into the map.
template <int Unused = 0>
__global__ void transform_and_fuse(track::FusionOp op, Sim3Params T_kf, const float* X_new, const float* C_new,
                                   float* X, float* C, int N) {
  const int n = blockIdx.x * blockDim.x + threadIdx.x;
  if (n >= N) return;
  const float* x = X_new + 3 * std::size_t(n);
  const Eigen::Vector3d y = T_kf.get().act(Eigen::Vector3d(double(x[0]), double(x[1]), double(x[2])));
  const float xn[3] = {float(y[0]), float(y[1]), float(y[2])};
  track::fuse_pixel(op, X + 3 * std::size_t(n), C + n, xn, C_new[n]);
}

/// C/N per pixel (CanonicalMap::average_conf).
template <int Unused = 0>
__global__ void average_confidence(const float* C, int count, float* conf, int N) {
  const int n = blockIdx.x * blockDim.x + threadIdx.x;
  if (n < N) conf[n] = count > 0 ? C[n] / float(count) : 0.f;
}

}  // namespace kernels

class ResidentFrontEnd {
 public:
  explicit ResidentFrontEnd(const Policy& policy) : policy_(policy) {}

  /// Matches the keyframe's pixels (Xkf, the keyframe's prediction in the frame's coordinates) into the frame's
  /// (Xff) and tracks T_kf_f from T0 against kf's map with confidence kf_conf; use_init starts the matcher from the
  /// matches kept by keep_matches_as_init(). Host predictions are uploaded first.
  template <class Model, class Loss>
  track::TrackResult track(const slam::SystemConfig& cfg, const Model& model, const Loss& loss,
                           const slam::ImagePrediction& Xff, const slam::ImagePrediction& Xkf, const slam::Keyframe& kf,
                           const std::vector<float>& kf_conf, const lie::Sim3d& T0, bool use_init) {
    RAYSLAM_CHECK(Xkf.width == Xff.width && Xkf.height == Xff.height,
                  "front end: frame " << Xff.width << "x" << Xff.height << ", keyframe prediction " << Xkf.width << "x"
                                      << Xkf.height);
    {
      Context& ctx = policy_.context();
      const auto lock = ctx.acquire();
      frame_.upload(Xff, ctx.stream());
      kf_pred_.upload(Xkf, ctx.stream());
    }
    kf_pred_source_ = Xkf.X.data();
    return track_views(cfg, model, loss, frame_.views(Xff.width, Xff.height), kf_pred_.views(Xff.width, Xff.height),
                       kf, kf_conf, T0, use_init);
  }
  /// The same from device predictions, read in place.
  template <class Model, class Loss>
  track::TrackResult track(const slam::SystemConfig& cfg, const Model& model, const Loss& loss,
                           const DeviceImagePrediction& Xff, const DeviceImagePrediction& Xkf, const slam::Keyframe& kf,
                           const std::vector<float>& kf_conf, const lie::Sim3d& T0, bool use_init) {
    RAYSLAM_CHECK(Xkf.width() == Xff.width() && Xkf.height() == Xff.height(),
                  "front end: frame " << Xff.width() << "x" << Xff.height() << ", keyframe prediction " << Xkf.width()
                                      << "x" << Xkf.height());
    kf_pred_source_ = nullptr;
    return track_views(cfg, model, loss, Xff.views(), Xkf.views(), kf, kf_conf, T0, use_init);
  }

  /// Fuses Xkf moved by T_kf into kf's map on the device (uploading kf's map first unless it is the resident one);
  /// the map and C/N come back into kf.map and kf.conf_avg, under kf.map_mutex.
  void fuse(const slam::SystemConfig& cfg, slam::Keyframe& kf, const slam::ImagePrediction& Xkf,
            const lie::Sim3d& T_kf) {
    if (kf_pred_source_ != Xkf.X.data()) {  // not the prediction track() just uploaded
      Context& ctx = policy_.context();
      const auto lock = ctx.acquire();
      kf_pred_.upload(Xkf, ctx.stream());
    }
    kf_pred_source_ = nullptr;  // consumed: a later prediction may reuse the address
    fuse_views(cfg, kf, kf_pred_.views(Xkf.width, Xkf.height), T_kf,
               [&] { return track::map_score(Xkf.conf(), track::FusionScore::median); });
  }
  void fuse(const slam::SystemConfig& cfg, slam::Keyframe& kf, const DeviceImagePrediction& Xkf,
            const lie::Sim3d& T_kf) {
    // The new confidences' score (a first fusion, best_score) reads the host copy: fetched here, outside the locks.
    if (kf.map.updates == 0 || cfg.fusion == track::FusionMode::best_score) (void)Xkf.host();
    fuse_views(cfg, kf, Xkf.views(), T_kf,
               [&] { return track::map_score(Xkf.host().conf(), track::FusionScore::median); });
  }

  /// The last track()'s matches start the next frame's matcher (System: prev_idx_ = idx_).
  void keep_matches_as_init() {
    std::swap(idx_, prev_);
    have_prev_ = true;
  }
  /// The next match starts from scratch (new keyframe, tracking lost, relocalised).
  void drop_matches_init() { have_prev_ = false; }

 private:
  /// Whether map_X_/map_C_/conf_ hold kf's current map (its uid and version).
  bool map_is_resident(const slam::Keyframe& kf) const { return map_uid_ == kf.uid && map_version_ == kf.map_version; }

  /// One image of a host pair prediction, uploaded.
  struct DeviceImage {
    DeviceBuffer<float> X, C, D, Q;
    void upload(const slam::ImagePrediction& p, cudaStream_t st) {
      X.upload(p.X, st);
      C.upload(p.C, st);
      D.upload(p.D, st);
      Q.upload(p.Q, st);
    }
    DeviceImageViews views(int w, int h) const { return {X.data(), C.data(), D.data(), Q.data(), w, h}; }
  };

  template <class Model, class Loss>
  track::TrackResult track_views(const slam::SystemConfig& cfg, const Model& model, const Loss& loss,
                                 const DeviceImageViews& ff, const DeviceImageViews& kp, const slam::Keyframe& kf,
                                 const std::vector<float>& kf_conf, const lie::Sim3d& T0, bool use_init) {
    const int W = ff.width, H = ff.height, N = W * H;
    RAYSLAM_CHECK(kf.map.width == W && kf.map.height == H && kf_conf.size() == std::size_t(N),
                  "front end: frame " << W << "x" << H << ", keyframe map " << kf.map.width << "x" << kf.map.height
                                      << " with " << kf_conf.size() << " confidences");
    Context& ctx = policy_.context();
    {
      const auto lock = ctx.acquire();
      const cudaStream_t st = ctx.stream();
      if (!map_is_resident(kf)) {
        map_X_.upload(kf.map.X, st);
        map_C_.upload(kf.map.C, st);
        conf_.upload(kf_conf, st);
        map_uid_ = kf.uid;
        map_version_ = kf.map_version;
      }
      idx_.reserve(std::size_t(N));
      valid_.reserve(std::size_t(N));
      q_.reserve(std::size_t(N));
      psub_.reserve(2 * std::size_t(N));
      auto p = prediction_match_pair(cfg.matching, ff, kp);
      p.idx_init = use_init && have_prev_ ? prev_.data() : nullptr;
      p.idx_out = idx_.data();
      p.valid_out = valid_.data();
      p.p_out = psub_.data();
      match_device(ctx, cfg.matching, p);
      kernels::match_confidence<><<<blocks_for(N), kThreads, 0, st>>>(idx_.data(), ff.Q, kp.Q, q_.data(), N);
      RAYSLAM_CUDA_CHECK_LAUNCH("front end: match_confidence kernel");
    }
    track::TrackInput in;
    in.X_frame = PointmapView<const float>(ff.X, W, H);
    in.C_frame = ImageView<const float, 1>(ff.C, W, H);
    in.X_kf = PointmapView<const float>(map_X_.data(), W, H);
    in.C_kf = ImageView<const float, 1>(conf_.data(), W, H);
    in.idx = idx_.data();
    in.valid = valid_.data();
    in.q = q_.data();
    in.p_sub = cfg.subpixel ? psub_.data() : nullptr;
    return track_device(ctx, cfg.tracking, model, loss, in, T0);
  }

  template <class NewScore>
  void fuse_views(const slam::SystemConfig& cfg, slam::Keyframe& kf, const DeviceImageViews& kp, const lie::Sim3d& T_kf,
                  NewScore&& new_score) {
    const int W = kp.width, H = kp.height, N = W * H;
    RAYSLAM_CHECK(kf.map.updates == 0 || (kf.map.width == W && kf.map.height == H),
                  "front end: fusing a " << W << "x" << H << " prediction into a " << kf.map.width << "x"
                                         << kf.map.height << " map");
    Context& ctx = policy_.context();
    std::lock_guard<std::mutex> map_lock(kf.map_mutex);
    const auto lock = ctx.acquire();
    const cudaStream_t st = ctx.stream();
    if (!map_is_resident(kf)) {  // C/N is recomputed below
      map_X_.upload(kf.map.X, st);
      map_C_.upload(kf.map.C, st);
    }
    map_X_.reserve(3 * std::size_t(N));
    map_C_.reserve(std::size_t(N));
    conf_.reserve(std::size_t(N));
    map_uid_ = 0;  // the device map is in flux until the end; a CUDA failure leaves the host map as it was
    const track::CanonicalMap counters{kf.map.width, kf.map.height, {}, {}, kf.map.count, kf.map.updates, kf.map.score};
    try {
      track::detail::fuse_steps(cfg.fusion, kf.map, W, H, new_score, [&](track::FusionOp op) {
        kernels::transform_and_fuse<><<<blocks_for(N), kThreads, 0, st>>>(op, Sim3Params::of(T_kf), kp.X, kp.C,
                                                                          map_X_.data(), map_C_.data(), N);
        RAYSLAM_CUDA_CHECK_LAUNCH("front end: transform_and_fuse kernel");
      });
      kernels::average_confidence<><<<blocks_for(N), kThreads, 0, st>>>(map_C_.data(), kf.map.count, conf_.data(), N);
      RAYSLAM_CUDA_CHECK_LAUNCH("front end: average_confidence kernel");
      // Into staging vectors, swapped in once complete (they then hold the old map: no allocation next frame).
      host_X_.resize(3 * std::size_t(N));
      host_C_.resize(std::size_t(N));
      host_conf_.resize(std::size_t(N));
      map_X_.download(host_X_.data(), host_X_.size(), st);
      map_C_.download(host_C_.data(), host_C_.size(), st);
      conf_.download(host_conf_.data(), host_conf_.size(), st);
      ctx.synchronize();
      kf.map.X.swap(host_X_);
      kf.map.C.swap(host_C_);
      kf.conf_avg.swap(host_conf_);
    } catch (...) {
      kf.map.width = counters.width;
      kf.map.height = counters.height;
      kf.map.count = counters.count;
      kf.map.updates = counters.updates;
      kf.map.score = counters.score;
      throw;
    }
    ++kf.map_version;
    map_uid_ = kf.uid;
    map_version_ = kf.map_version;
  }

  Policy policy_;
  DeviceImage frame_, kf_pred_;
  const float* kf_pred_source_ = nullptr;  ///< host data of the keyframe prediction in kf_pred_ (until fused)
  DeviceBuffer<float> map_X_, map_C_, conf_;  ///< the resident keyframe map and its C/N
  std::uint64_t map_uid_ = 0, map_version_ = 0;
  DeviceBuffer<std::int32_t> idx_, prev_;
  DeviceBuffer<std::uint8_t> valid_;
  DeviceBuffer<float> q_, psub_;
  std::vector<float> host_X_, host_C_, host_conf_;  ///< fuse()'s staging for the map coming back
  bool have_prev_ = false;
};

/// exec::Cuda's resident front end for slam::System (found by argument-dependent lookup).
inline ResidentFrontEnd make_resident_front_end(const Policy& policy) { return ResidentFrontEnd(policy); }

}  // namespace cuda
}  // namespace rayslam
