#pragma once
/// \file network.hpp
/// synth::Network — a predictor for slam::System (mono(f), pair(i, j)) over a synth::Predictor and the true poses
/// of the caller's frames: the synthetic stand-in for the network. Renders are cached (the last 8 frames), and it is
/// thread-safe, as the system's asynchronous mode needs. Noise seeds depend only on the frame ids, so a run is
/// deterministic.
#include <cstdint>
#include <list>
#include <memory>
#include <mutex>
#include <utility>
#include <vector>

#include "rayslam/data/prediction.hpp"
#include "rayslam/synth/predictor.hpp"

namespace rayslam {
namespace synth {

class Network {
 public:
  Network(const Predictor& p, std::vector<lie::SE3d> poses) : p_(p), poses_(std::move(poses)) {}

  rayslam::ImagePrediction mono(int f) { return p_.predict_mono(pose(f), std::uint64_t(f)); }
  rayslam::PairPrediction pair(int i, int j) {
    const auto ri = render(i), rj = render(j);
    return p_.predict_pair(pose(i), *ri, pose(j), *rj, std::uint64_t(i) * 7919u + std::uint64_t(j) + 1u);
  }
  const lie::SE3d& pose(int f) const {
    RAYSLAM_CHECK(f >= 0 && f < int(poses_.size()), "synth::Network: frame " << f << " out of range");
    return poses_[std::size_t(f)];
  }
  int num_frames() const { return int(poses_.size()); }

 private:
  std::shared_ptr<const Render> render(int f) {
    {
      std::lock_guard<std::mutex> l(m_);
      for (auto it = cache_.begin(); it != cache_.end(); ++it)
        if (it->first == f) {
          cache_.splice(cache_.begin(), cache_, it);
          return cache_.front().second;
        }
    }
    auto r = std::make_shared<const Render>(p_.render(pose(f)));
    std::lock_guard<std::mutex> l(m_);
    cache_.emplace_front(f, r);
    if (cache_.size() > 8) cache_.pop_back();
    return r;
  }
  const Predictor& p_;
  std::vector<lie::SE3d> poses_;
  std::mutex m_;
  std::list<std::pair<int, std::shared_ptr<const Render>>> cache_;
};

}  // namespace synth
}  // namespace rayslam
