#pragma once
/// \file front_end.cuh
/// slam::System's per-frame steps under exec::Cuda with their data kept on the device: the frame's pair prediction
/// is uploaded once (or read where it is: device predictions, prediction.cuh), then matching (from the previous
/// frame's matches), q = √(Q_f[idx]·Q_k), tracking and fusion into the current keyframe's map read it there. The
/// keyframe's map stays on the device between frames (a DeviceKeyframeMap, keyed by Keyframe::uid and map_version)
/// and nothing comes back per frame: the keyframe holds the device map as its Keyframe::newer, and whatever reads
/// the host copy (the backend, the map export, keyframe reuse) brings it back with Keyframe::sync_host(). The per-pixel
/// arithmetic is the host path's (match_pixel, accumulate_pose_packed, Sim3::act then fuse_pixel, C/N), so both
/// give the same frames.
///
/// The interface is slam::HostFrontEnd's (slam/front_end.hpp); System finds this one through
/// make_resident_front_end(policy) (argument-dependent lookup, slam::front_end_for).
#include <cstdint>
#include <memory>
#include <mutex>
#include <utility>
#include <vector>

#include "rayslam/slam/cuda/keyframe_map.cuh"
#include "rayslam/cuda/match.cuh"
#include "rayslam/slam/cuda/prediction.cuh"
#include "rayslam/cuda/runtime.cuh"
#include "rayslam/cuda/track.cuh"
#include "rayslam/slam/config.hpp"
#include "rayslam/slam/keyframe.hpp"
#include "rayslam/data/prediction.hpp"
#include "rayslam/track/fusion.hpp"

namespace rayslam {
namespace cuda {
namespace kernels {

/// The keyframe's new prediction moved into its frame (x' = T_kf·x in double, then float), fused into the map
/// (X, C) and written to (X_out, C_out).
template <int Unused = 0>
__global__ void transform_and_fuse(track::FusionOp op, Sim3Params T_kf, const float* X_new, const float* C_new,
                                   const float* X, const float* C, float* X_out, float* C_out, int N) {
  const int n = blockIdx.x * blockDim.x + threadIdx.x;
  if (n >= N) return;
  const std::size_t i = 3 * std::size_t(n);
  const float* x = X_new + i;
  const Eigen::Vector3d y = T_kf.get().act(Eigen::Vector3d(double(x[0]), double(x[1]), double(x[2])));
  const float xn[3] = {float(y[0]), float(y[1]), float(y[2])};
  float xm[3] = {0.f, 0.f, 0.f}, cm = 0.f;
  if (op != track::FusionOp::copy) {  // copy reads nothing of the old map (it may not exist yet)
    xm[0] = X[i];
    xm[1] = X[i + 1];
    xm[2] = X[i + 2];
    cm = C[n];
  }
  track::fuse_pixel(op, xm, &cm, xn, C_new[n]);
  X_out[i] = xm[0];
  X_out[i + 1] = xm[1];
  X_out[i + 2] = xm[2];
  C_out[n] = cm;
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
                           const slam::ImagePrediction& Xff, const slam::ImagePrediction& Xkf, slam::Keyframe& kf,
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
                           const DeviceImagePrediction& Xff, const DeviceImagePrediction& Xkf, slam::Keyframe& kf,
                           const std::vector<float>& kf_conf, const lie::Sim3d& T0, bool use_init) {
    RAYSLAM_CHECK(Xkf.width() == Xff.width() && Xkf.height() == Xff.height(),
                  "front end: frame " << Xff.width() << "x" << Xff.height() << ", keyframe prediction " << Xkf.width()
                                      << "x" << Xkf.height());
    kf_pred_source_ = nullptr;
    return track_views(cfg, model, loss, Xff.views(), Xkf.views(), kf, kf_conf, T0, use_init);
  }

  /// Fuses Xkf moved by T_kf into kf's map on the device (uploading kf's map first unless it is there already), under
  /// kf.map_mutex: kf's counters and map_version change at once, its map.X, map.C and conf_avg when next synced
  /// (kf.newer is the device map).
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
  /// Whether map_ holds kf's current map (its uid and version).
  bool map_is_resident(const slam::Keyframe& kf) const { return map_ && map_->holds(kf, policy_.context()); }

  /// Makes map_ hold kf's current map: kept, adopted from kf (a device map handed to it earlier, e.g. a keyframe
  /// tracked again after another), or uploaded from kf's host copy. kf.map_mutex and the context are held by the
  /// caller; conf is kf's C/N.
  void make_resident(slam::Keyframe& kf, const std::vector<float>& conf, cudaStream_t st) {
    if (map_is_resident(kf)) return;
    Context& ctx = policy_.context();
    if (auto d = std::dynamic_pointer_cast<DeviceKeyframeMap>(kf.newer); d && d->holds(kf, ctx)) {
      map_ = std::move(d);
      return;
    }
    // A newer copy that is not a current one of this context's (another context's, or the host map was edited
    // without syncing first): uploading the host copy would lose it.
    RAYSLAM_CHECK(!kf.newer, "front end: keyframe " << kf.uid << " (frame " << kf.frame
                                                    << ") has a newer map that is not this context's current one; "
                                                       "call Keyframe::sync_host() before editing or moving it");
    // A map still lent to an earlier keyframe as its newer copy stays with it; a fresh one takes this keyframe's.
    if (!map_ || map_.use_count() > 1) map_ = std::make_shared<DeviceKeyframeMap>(ctx);
    map_->upload(kf, conf, st);
  }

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
                                 const DeviceImageViews& ff, const DeviceImageViews& kp, slam::Keyframe& kf,
                                 const std::vector<float>& kf_conf, const lie::Sim3d& T0, bool use_init) {
    const int W = ff.width, H = ff.height, N = W * H;
    Context& ctx = policy_.context();
    {
      std::lock_guard<std::mutex> map_lock(kf.map_mutex);  // kf.newer may be synced by the backend meanwhile
      RAYSLAM_CHECK(kf.map.width == W && kf.map.height == H && (kf.newer || kf_conf.size() == std::size_t(N)),
                    "front end: frame " << W << "x" << H << ", keyframe map " << kf.map.width << "x" << kf.map.height
                                        << " with " << kf_conf.size() << " confidences");
      const auto lock = ctx.acquire();
      const cudaStream_t st = ctx.stream();
      make_resident(kf, kf_conf, st);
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
    in.X_kf = PointmapView<const float>(map_->X(), W, H);
    in.C_kf = ImageView<const float, 1>(map_->conf(), W, H);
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
    make_resident(kf, kf.conf_avg, st);
    DeviceKeyframeMap& m = *map_;
    const std::size_t n = std::size_t(N);
    float* X_out = m.next_X(n);
    float* C_out = m.next_C(n);
    float* conf_out = m.next_conf(n);
    // The spare buffers take the result; m and the host counters change only once every launch went through.
    const track::CanonicalMap counters{kf.map.width, kf.map.height, {}, {}, kf.map.count, kf.map.updates, kf.map.score};
    bool wrote = false;
    try {
      track::detail::fuse_steps(cfg.fusion, kf.map, W, H, new_score, [&](track::FusionOp op) {
        kernels::transform_and_fuse<><<<blocks_for(N), kThreads, 0, st>>>(op, Sim3Params::of(T_kf), kp.X, kp.C, m.X(),
                                                                          m.C(), X_out, C_out, N);
        RAYSLAM_CUDA_CHECK_LAUNCH("front end: transform_and_fuse kernel");
        wrote = true;
      });
      kernels::average_confidence<><<<blocks_for(N), kThreads, 0, st>>>(wrote ? C_out : m.C(), kf.map.count, conf_out,
                                                                          N);
      RAYSLAM_CUDA_CHECK_LAUNCH("front end: average_confidence kernel");
    } catch (...) {
      kf.map.width = counters.width;
      kf.map.height = counters.height;
      kf.map.count = counters.count;
      kf.map.updates = counters.updates;
      kf.map.score = counters.score;
      throw;
    }
    ++kf.map_version;
    m.commit(kf, wrote);
    kf.newer = map_;  // the host copy lags from here until kf.sync_host()
  }

  Policy policy_;
  DeviceImage frame_, kf_pred_;
  const float* kf_pred_source_ = nullptr;  ///< host data of the keyframe prediction in kf_pred_ (until fused)
  std::shared_ptr<DeviceKeyframeMap> map_;  ///< the current keyframe's map and C/N (shared with its Keyframe::newer)
  DeviceBuffer<std::int32_t> idx_, prev_;
  DeviceBuffer<std::uint8_t> valid_;
  DeviceBuffer<float> q_, psub_;
  bool have_prev_ = false;
};

/// exec::Cuda's resident front end for slam::System (found by argument-dependent lookup).
inline ResidentFrontEnd make_resident_front_end(const Policy& policy) { return ResidentFrontEnd(policy); }

}  // namespace cuda
}  // namespace rayslam
