#pragma once
/// \file network.hpp
/// synth::Network — a predictor for slam::System (mono(f), pair(i, j)) over a synth::Predictor and the true poses
/// of the caller's frames: the synthetic stand-in for the network. Renders are cached (the last 8 frames), and it is
/// thread-safe, as the system's asynchronous mode needs. Noise seeds depend only on the frame ids, so a run is
/// deterministic. `units` is the length unit of its pointmaps in metres' stead (a network's outputs are up to scale:
/// 0.5 predicts every point at half its metric distance), so that a map built from them is metric only up to a scale.
#include <cmath>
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
  Network(const Predictor& p, std::vector<lie::SE3d> poses, double units = 1.0)
      : p_(p), poses_(std::move(poses)), units_(units) {
    RAYSLAM_CHECK(std::isfinite(units) && units > 0, "synth::Network: units " << units << " must be > 0");
  }

  rayslam::ImagePrediction mono(int f) {
    rayslam::ImagePrediction p = p_.predict_mono(pose(f), std::uint64_t(f));
    scale(p);
    return p;
  }
  rayslam::PairPrediction pair(int i, int j) {
    const auto ri = render(i), rj = render(j);
    rayslam::PairPrediction p =
        p_.predict_pair(pose(i), *ri, pose(j), *rj, std::uint64_t(i) * 7919u + std::uint64_t(j) + 1u);
    scale(p.ii), scale(p.ji);
    return p;
  }
  const lie::SE3d& pose(int f) const {
    RAYSLAM_CHECK(f >= 0 && f < int(poses_.size()), "synth::Network: frame " << f << " out of range");
    return poses_[std::size_t(f)];
  }
  int num_frames() const { return int(poses_.size()); }
  double units() const { return units_; }

 private:
  void scale(rayslam::ImagePrediction& p) const {
    if (units_ != 1.0)
      for (float& x : p.X) x = float(x * units_);
  }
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
  double units_ = 1.0;
  std::mutex m_;
  std::list<std::pair<int, std::shared_ptr<const Render>>> cache_;
};

}  // namespace synth
}  // namespace rayslam
