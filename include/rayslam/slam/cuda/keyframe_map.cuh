#pragma once
/// \file keyframe_map.cuh
/// A keyframe's canonical map (X, C) and C/N on the device, as the resident front end (front_end.cuh) fuses it. It
/// is handed to the keyframe as its slam::NewerMap, so the host copy is brought back only when something on the
/// host reads it (the backend, the map export, keyframe reuse), not after every fusion. Double-buffered: a fusion
/// writes the spare buffers and swaps them in only once all of its launches succeeded, so a failed one leaves the
/// map (and the keyframe's host counters, restored by the front end) as they were.
#include <cstdint>
#include <utility>
#include <vector>

#include "rayslam/cuda/runtime.cuh"
#include "rayslam/slam/keyframe.hpp"

namespace rayslam {
namespace cuda {

class DeviceKeyframeMap final : public slam::NewerMap {
 public:
  explicit DeviceKeyframeMap(Context& ctx) : ctx_(&ctx) {}

  /// Whether this holds keyframe kf's current map (its uid and map_version) on context ctx.
  bool holds(const slam::Keyframe& kf, const Context& ctx) const {
    return uid_ == kf.uid && version_ == kf.map_version && ctx_ == &ctx;
  }
  /// Uploads kf's host map and C/N (under the context's lock, on its stream) and takes on kf's uid and version.
  void upload(const slam::Keyframe& kf, const std::vector<float>& conf, cudaStream_t st) {
    uid_ = 0;  // not kf's until all three copies are queued
    X_.upload(kf.map.X, st);
    C_.upload(kf.map.C, st);
    conf_.upload(conf, st);
    uid_ = kf.uid;
    version_ = kf.map_version;
  }

  const float* X() const { return X_.data(); }
  const float* C() const { return C_.data(); }
  const float* conf() const { return conf_.data(); }

  /// The spare buffers a fusion of n pixels writes (X: 3n, C and C/N: n).
  float* next_X(std::size_t n) { return X_next_.reserve(3 * n); }
  float* next_C(std::size_t n) { return C_next_.reserve(n); }
  float* next_conf(std::size_t n) { return conf_next_.reserve(n); }
  /// After a fusion's launches: the spare buffers become the map (X and C only where the fusion wrote them), now
  /// kf's map at kf's (bumped) version.
  void commit(const slam::Keyframe& kf, bool wrote_map) {
    if (wrote_map) {
      std::swap(X_, X_next_);
      std::swap(C_, C_next_);
    }
    std::swap(conf_, conf_next_);
    uid_ = kf.uid;
    version_ = kf.map_version;
  }

  /// slam::NewerMap: the map and C/N into kf's host vectors (kf.map_mutex held by the caller), swapped in once all
  /// three arrived (a failed copy leaves them as they were).
  void copy_to_host(slam::Keyframe& kf) override {
    const std::size_t N = std::size_t(kf.map.width) * std::size_t(kf.map.height);
    std::vector<float> X(3 * N), C(N), conf(N);
    with_host_views(*ctx_, [&](Context& ctx) {
      X_.download(X.data(), X.size(), ctx.stream());
      C_.download(C.data(), C.size(), ctx.stream());
      conf_.download(conf.data(), conf.size(), ctx.stream());
    });
    kf.map.X.swap(X);
    kf.map.C.swap(C);
    kf.conf_avg.swap(conf);
  }

 private:
  Context* ctx_;
  DeviceBuffer<float> X_, C_, conf_, X_next_, C_next_, conf_next_;
  std::uint64_t uid_ = 0, version_ = 0;
};

}  // namespace cuda
}  // namespace rayslam
