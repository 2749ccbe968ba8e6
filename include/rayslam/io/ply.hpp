#pragma once
/// \file ply.hpp
/// PLY export of a point cloud (the dense map): binary little-endian or ASCII, `x y z` float and `red green blue`
/// uchar, plus a float `confidence` property when confidences are given. Colour comes from a supplied per-point RGB
/// in [0, 1] (e.g. the keyframe images), else from the confidence through a perceptual ramp (dark blue → yellow over
/// [c_lo, c_hi], the 5th and 95th percentiles by default), else white.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "rayslam/core/error.hpp"
#include "rayslam/io/atomic_file.hpp"

namespace rayslam {
namespace io {

enum class PlyFormat { binary, ascii };

/// A viridis-like ramp, t in [0, 1].
inline Eigen::Vector3f confidence_colour(float t) {
  t = std::min(1.f, std::max(0.f, std::isfinite(t) ? t : 0.f));
  static const float k[5][3] = {{0.267f, 0.005f, 0.329f}, {0.230f, 0.322f, 0.546f}, {0.128f, 0.567f, 0.551f},
                                {0.369f, 0.789f, 0.383f}, {0.993f, 0.906f, 0.144f}};
  const float x = t * 4.f;
  const int i = std::min(3, int(x));
  const float f = x - float(i);
  return Eigen::Vector3f((1 - f) * k[i][0] + f * k[i + 1][0], (1 - f) * k[i][1] + f * k[i + 1][1],
                         (1 - f) * k[i][2] + f * k[i + 1][2]);
}

/// Per-point colours from confidences (percentile-normalised).
inline std::vector<Eigen::Vector3f> confidence_colours(const std::vector<float>& conf) {
  std::vector<Eigen::Vector3f> out;
  if (conf.empty()) return out;
  std::vector<float> s(conf);
  std::sort(s.begin(), s.end());
  const float lo = s[s.size() / 20], hi = s[std::min(s.size() - 1, s.size() * 19 / 20)];
  const float span = hi > lo ? hi - lo : 1.f;
  out.reserve(conf.size());
  for (float c : conf) out.push_back(confidence_colour((c - lo) / span));
  return out;
}

/// Writes points with optional colours (empty: from conf, or white) and optional confidences (empty: none).
inline void write_ply(const std::string& path, const std::vector<Eigen::Vector3f>& points,
                      const std::vector<Eigen::Vector3f>& rgb, const std::vector<float>& conf,
                      PlyFormat format = PlyFormat::binary) {
  RAYSLAM_CHECK(rgb.empty() || rgb.size() == points.size(),
                "write_ply: " << rgb.size() << " colours for " << points.size() << " points");
  RAYSLAM_CHECK(conf.empty() || conf.size() == points.size(),
                "write_ply: " << conf.size() << " confidences for " << points.size() << " points");
  const std::vector<Eigen::Vector3f> colours = !rgb.empty() ? rgb : confidence_colours(conf);
  AtomicFile file(path, std::ios::binary);
  std::ostream& f = file.stream();
  f << "ply\nformat " << (format == PlyFormat::binary ? "binary_little_endian" : "ascii") << " 1.0\n"
    << "comment written by rayslam\nelement vertex " << points.size() << "\n"
    << "property float x\nproperty float y\nproperty float z\n"
    << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  if (!conf.empty()) f << "property float confidence\n";
  f << "end_header\n";
  auto byte = [](float v) {
    return std::uint8_t(std::lround(255.f * std::min(1.f, std::max(0.f, std::isfinite(v) ? v : 0.f))));
  };
  for (std::size_t k = 0; k < points.size(); ++k) {
    const Eigen::Vector3f c = colours.empty() ? Eigen::Vector3f(1, 1, 1) : colours[k];
    const std::uint8_t b[3] = {byte(c.x()), byte(c.y()), byte(c.z())};
    if (format == PlyFormat::ascii) {
      f << points[k].x() << ' ' << points[k].y() << ' ' << points[k].z() << ' ' << int(b[0]) << ' ' << int(b[1]) << ' '
        << int(b[2]);
      if (!conf.empty()) f << ' ' << conf[k];
      f << '\n';
    } else {
      // Little-endian on every platform rayslam targets (x86-64, aarch64); checked at run time below.
      const std::uint16_t probe = 1;
      unsigned char lsb;
      std::memcpy(&lsb, &probe, 1);
      RAYSLAM_CHECK(lsb == 1, "write_ply: binary output needs a little-endian host (use PlyFormat::ascii)");
      f.write(reinterpret_cast<const char*>(points[k].data()), 3 * sizeof(float));
      f.write(reinterpret_cast<const char*>(b), 3);
      if (!conf.empty()) f.write(reinterpret_cast<const char*>(&conf[k]), sizeof(float));
    }
  }
  file.commit();
}

}  // namespace io
}  // namespace rayslam
