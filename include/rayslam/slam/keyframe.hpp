#pragma once
/// \file keyframe.hpp
/// Keyframes of the SLAM system: the canonical pointmap fused while the keyframe is the current one, its C/N, and
/// the protocol for a map whose newest copy lives elsewhere (a device front end).
/// Included for their users: edges.hpp (DirectedEdge, match_pair, match_pairs) and keyframe_culling.hpp
/// (median_point_distance).
#include <cstdint>
#include <memory>
#include <mutex>
#include <vector>

#include "rayslam/core/uid.hpp"
#include "rayslam/retrieval/descriptor_features.hpp"
#include "rayslam/slam/config.hpp"
#include "rayslam/slam/edges.hpp"
#include "rayslam/slam/keyframe_culling.hpp"
#include "rayslam/solve/dense_backend.hpp"
#include "rayslam/track/fusion.hpp"

namespace rayslam {
namespace slam {

struct Keyframe;

/// A keyframe's map.X, map.C and conf_avg newer than its host copy, held elsewhere (the CUDA front end keeps the
/// map it fuses on the device and hands one of these to the keyframe instead of copying 4 MB back every frame).
class NewerMap {
 public:
  virtual ~NewerMap() = default;
  /// Writes the newer map.X, map.C and conf_avg into kf (sized by kf.map.width/height, whose counters are always
  /// current on the host); the caller holds kf.map_mutex. On failure it throws and stays the newer copy.
  virtual void copy_to_host(Keyframe& kf) = 0;
};

struct Keyframe {
  std::uint64_t uid = next_uid();  ///< process-wide unique (core/uid.hpp), for device copies of the map
  /// Bumped by every change of map/conf_avg after creation: with uid, says whether a device copy is current.
  /// A caller editing the map on the host: lock map_mutex, sync_host(), edit, then bump it.
  std::uint64_t map_version = 0;
  int frame = 0;
  double timestamp = 0;
  track::CanonicalMap map;     ///< canonical pointmap in the keyframe's frame (fused while it is the current one)
  std::vector<float> conf_avg;  ///< C/N, refreshed with the map
  std::vector<float> rgb;       ///< optional colour (H·W·3 in [0, 1]) for the map export
  double median_depth = 0;      ///< median ‖X‖ of the first prediction's confident points (keyframe culling's unit)
  /// Guards map/conf_avg/newer while the keyframe is the front end's current one (asynchronous mode).
  mutable std::mutex map_mutex;
  /// Set while map.X, map.C and conf_avg lag behind a copy held elsewhere (map.width/height and the fusion
  /// counters never lag); sync_host() brings them up to date. Readers of the host map call it first.
  std::shared_ptr<NewerMap> newer;

  /// With map_mutex held: makes map.X, map.C and conf_avg current (a no-op unless `newer` is set).
  void sync_host() {
    if (!newer) return;
    newer->copy_to_host(*this);
    newer.reset();
  }
  /// sync_host() under map_mutex.
  void sync_host_locked() {
    std::lock_guard<std::mutex> lk(map_mutex);
    sync_host();
  }

  void refresh_conf() {
    conf_avg.resize(std::size_t(map.width) * std::size_t(map.height));
    for (std::size_t n = 0; n < conf_avg.size(); ++n) conf_avg[n] = map.average_conf(int(n));
  }
  solve::DenseKeyframe view() const {
    return {{PointmapView<const float>(map.X.data(), map.width, map.height),
             ImageView<const float, 1>(conf_avg.data(), map.width, map.height)},
            uid,
            map_version};
  }
};

/// A keyframe's C/N for a front end that may adopt its lent device map: no sync_host() (syncing would copy it back
/// only to upload it again); the conf is read only when the map is uploaded, when the host copy is current.
inline std::vector<float> keyframe_conf(const Keyframe& kf) {
  std::lock_guard<std::mutex> lk(kf.map_mutex);
  return kf.conf_avg;
}

/// The default retrieval features (retrieval/descriptor_features.hpp), under the name slam:: code knows.
using retrieval::descriptor_features;

}  // namespace slam
}  // namespace rayslam
