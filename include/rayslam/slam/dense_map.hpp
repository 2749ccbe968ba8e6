#pragma once
/// \file dense_map.hpp
/// The dense map: keyframe canonical pointmaps moved into the world frame, filtered by average confidence.
#include <cmath>
#include <cstddef>
#include <vector>

#include <Eigen/Core>

#include "rayslam/lie/sim3.hpp"
#include "rayslam/track/fusion.hpp"

namespace rayslam {
namespace slam {

struct DenseMap {
  std::vector<Eigen::Vector3f> points;  ///< world frame
  std::vector<float> conf;              ///< average confidence C/N
  std::vector<Eigen::Vector3f> rgb;     ///< per point in [0, 1] when every contributing keyframe had a colour, else empty
  std::vector<int> keyframe;            ///< source keyframe
  std::vector<int> pixel;               ///< source pixel (u + W·v)
  std::size_t size() const { return points.size(); }
};

/// Appends keyframe k's pixels with finite points and conf > threshold, moved by T_WC.
inline void append_keyframe_points(DenseMap& m, int k, const track::CanonicalMap& map, const std::vector<float>& conf,
                                   const std::vector<float>& rgb, const lie::Sim3d& T_WC, float threshold) {
  const std::size_t N = std::size_t(map.width) * std::size_t(map.height);
  const bool colour = rgb.size() == 3 * N && (m.points.empty() || !m.rgb.empty());
  if (!colour) m.rgb.clear();
  for (std::size_t n = 0; n < N && n < conf.size(); ++n) {
    const float* x = map.X.data() + 3 * n;
    if (!(conf[n] > threshold) || !std::isfinite(x[0]) || !std::isfinite(x[1]) || !std::isfinite(x[2])) continue;
    m.points.push_back(T_WC.act(Eigen::Vector3d(x[0], x[1], x[2])).cast<float>());
    m.conf.push_back(conf[n]);
    m.keyframe.push_back(k);
    m.pixel.push_back(int(n));
    if (colour) m.rgb.emplace_back(rgb[3 * n], rgb[3 * n + 1], rgb[3 * n + 2]);
  }
}

}  // namespace slam
}  // namespace rayslam
