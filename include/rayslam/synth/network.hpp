#pragma once
/// \file network.hpp
/// synth::Network — a predictor for slam::System (mono(f), pair(i, j)) over a synth::Predictor and the true poses
/// of the caller's frames: the synthetic stand-in for the network. Renders are cached (the last 8 frames), and it is
/// thread-safe, as the system's asynchronous mode needs; given a thread pool it renders and predicts on it. Noise
/// seeds depend only on the frame ids (not on the pool), so a run is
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
  /// `pool`, when given, renders and predicts on its threads (exec::par; the same numbers as without it). It must
  /// outlive the network and may be the caller's own pool when the caller does not run it concurrently with mono()
  /// or pair() calls (a pool runs one job at a time, so sharing costs waiting, not correctness).
  Network(const Predictor& p, std::vector<lie::SE3d> poses, double units = 1.0, exec::ThreadPool* pool = nullptr)
      : p_(p), poses_(std::move(poses)), units_(units), pool_(pool) {
    RAYSLAM_CHECK(std::isfinite(units) && units > 0, "synth::Network: units " << units << " must be > 0");
  }

  rayslam::ImagePrediction mono(int f) {
    const auto r = render(f);
    rayslam::ImagePrediction p = with_policy([&](const auto& pol) { return p_.predict_mono(pol, *r, std::uint64_t(f)); });
    scale(p);
    return p;
  }
  rayslam::PairPrediction pair(int i, int j) {
    const auto r = renders(i, j);
    rayslam::PairPrediction p = with_policy([&](const auto& pol) {
      return p_.predict_pair(pol, pose(i), *r.first, pose(j), *r.second, std::uint64_t(i) * 7919u + std::uint64_t(j) + 1u);
    });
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
  template <class Fn>
  auto with_policy(Fn&& fn) const -> decltype(fn(exec::seq)) {
    return pool_ ? fn(exec::Par(*pool_)) : fn(exec::seq);
  }
  std::shared_ptr<const Render> cached(int f) {
    std::lock_guard<std::mutex> l(m_);
    for (auto it = cache_.begin(); it != cache_.end(); ++it)
      if (it->first == f) {
        cache_.splice(cache_.begin(), cache_, it);
        return cache_.front().second;
      }
    return nullptr;
  }
  void remember(int f, std::shared_ptr<const Render> r) {
    std::lock_guard<std::mutex> l(m_);
    cache_.emplace_front(f, std::move(r));
    if (cache_.size() > 8) cache_.pop_back();
  }
  std::shared_ptr<const Render> render(int f) {
    if (auto r = cached(f)) return r;
    auto r = std::make_shared<const Render>(with_policy([&](const auto& pol) { return p_.render(pol, pose(f)); }));
    remember(f, r);
    return r;
  }
  /// Both renders of a pair; two missing ones are made side by side, one per thread of the pool.
  std::pair<std::shared_ptr<const Render>, std::shared_ptr<const Render>> renders(int i, int j) {
    std::shared_ptr<const Render> ri = cached(i), rj = cached(j);
    if (!ri && !rj && i != j && pool_ && pool_->size() >= 2) {
      Render out[2];
      const lie::SE3d T[2] = {pose(i), pose(j)};
      exec::Par(*pool_).blocks(2, [&](int, std::ptrdiff_t b, std::ptrdiff_t e) {
        for (std::ptrdiff_t k = b; k < e; ++k) out[k] = p_.render(exec::seq, T[k]);
      });
      ri = std::make_shared<const Render>(std::move(out[0]));
      rj = std::make_shared<const Render>(std::move(out[1]));
      remember(i, ri), remember(j, rj);
    }
    return {ri ? ri : render(i), rj ? rj : render(j)};
  }
  const Predictor& p_;
  std::vector<lie::SE3d> poses_;
  double units_ = 1.0;
  exec::ThreadPool* pool_ = nullptr;
  std::mutex m_;
  std::list<std::pair<int, std::shared_ptr<const Render>>> cache_;
};

}  // namespace synth
}  // namespace rayslam
