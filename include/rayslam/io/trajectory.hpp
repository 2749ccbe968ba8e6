#pragma once
/// \file trajectory.hpp
/// Camera trajectories from the common formats, all returned as T_WC with timestamps in seconds:
///  * TUM:   `timestamp tx ty tz qx qy qz qw` (tum.hpp);
///  * EuRoC: `timestamp[ns] px py pz qw qx qy qz [...]`, comma or space separated, qw first, extra columns ignored;
///  * KITTI: 12 numbers per line, the row-major 3×4 [R | t]; timestamps from an optional times file, else the index.
/// Malformed lines throw rayslam::Error with file:line; rotations are normalised / projected, never rejected for
/// being slightly off.
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "rayslam/io/tum.hpp"

namespace rayslam {
namespace io {

enum class TrajectoryFormat { automatic, tum, euroc, kitti };

namespace detail {
/// Numbers of one line, commas treated as spaces (EuRoC's csv).
inline std::vector<double> numbers(std::string line, const std::string& where) {
  for (char& c : line)
    if (c == ',') c = ' ';
  return parse_numbers(line, where);
}
inline bool skip(const std::string& line) { return blank_or_comment(line, "#%"); }
/// fn(numbers, "file:line") for every data line of a text file (comments and blank lines skipped).
template <class Fn>
void for_each_data_line(const std::string& path, Fn&& fn) {
  std::ifstream f(path);
  RAYSLAM_CHECK(f.good(), "cannot open trajectory file '" << path << "'");
  std::string line;
  for (int lineno = 1; std::getline(f, line); ++lineno) {
    if (skip(line)) continue;
    const std::string where = path + ":" + std::to_string(lineno);
    fn(numbers(line, where), where);
  }
}
}  // namespace detail

inline std::vector<StampedPose> read_euroc(const std::string& path) {
  std::vector<StampedPose> out;
  detail::for_each_data_line(path, [&](const std::vector<double>& v, const std::string& where) {
    RAYSLAM_CHECK(v.size() >= 8, where << ": expected at least 8 fields (t[ns] px py pz qw qx qy qz), got " << v.size());
    const Eigen::Quaterniond q(v[4], v[5], v[6], v[7]);
    RAYSLAM_CHECK(q.norm() > 1e-12, where << ": zero quaternion");
    out.push_back({v[0] * 1e-9, lie::SE3d(q, Eigen::Vector3d(v[1], v[2], v[3]))});
  });
  return out;
}

inline std::vector<StampedPose> read_kitti(const std::string& path, const std::string& times_path = "") {
  std::vector<double> times;
  if (!times_path.empty()) {
    detail::for_each_data_line(times_path, [&](const std::vector<double>& v, const std::string& where) {
      RAYSLAM_CHECK(v.size() == 1, where << ": expected one timestamp");
      times.push_back(v[0]);
    });
  }
  std::vector<StampedPose> out;
  detail::for_each_data_line(path, [&](const std::vector<double>& v, const std::string& where) {
    RAYSLAM_CHECK(v.size() == 12, where << ": expected 12 fields (row-major 3x4 [R|t]), got " << v.size());
    RAYSLAM_CHECK(times.empty() || out.size() < times.size(),
                  where << ": more poses than timestamps in '" << times_path << "'");
    Eigen::Matrix<double, 3, 4> m;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) m(r, c) = v[std::size_t(4 * r + c)];
    out.push_back({times.empty() ? double(out.size()) : times[out.size()], lie::SE3d::from_matrix(m)});
  });
  return out;
}

/// Guesses the format from the first data line: 12 numbers → KITTI, a first number > 1e12 (nanoseconds) → EuRoC,
/// 8 numbers → TUM.
inline TrajectoryFormat detect_format(const std::string& path) {
  std::ifstream f(path);
  RAYSLAM_CHECK(f.good(), "cannot open trajectory file '" << path << "'");
  std::string line;
  for (int lineno = 1; std::getline(f, line); ++lineno) {
    if (detail::skip(line)) continue;
    const auto v = detail::numbers(line, path + ":" + std::to_string(lineno));
    if (v.size() == 12) return TrajectoryFormat::kitti;
    if (v.size() >= 8 && v[0] > 1e12) return TrajectoryFormat::euroc;
    if (v.size() == 8) return TrajectoryFormat::tum;
    RAYSLAM_CHECK(false, path << ":" << lineno << ": cannot tell the trajectory format from " << v.size() << " fields");
  }
  RAYSLAM_CHECK(false, "'" << path << "' holds no poses");
  return TrajectoryFormat::tum;
}

inline std::vector<StampedPose> read_trajectory(const std::string& path,
                                                TrajectoryFormat fmt = TrajectoryFormat::automatic) {
  if (fmt == TrajectoryFormat::automatic) fmt = detect_format(path);
  switch (fmt) {
    case TrajectoryFormat::euroc: return read_euroc(path);
    case TrajectoryFormat::kitti: return read_kitti(path);
    default: return read_tum(path);
  }
}

}  // namespace io
}  // namespace rayslam
