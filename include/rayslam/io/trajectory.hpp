#pragma once
/// \file trajectory.hpp
/// Camera trajectories from the common formats, all returned as T_WC with timestamps in seconds:
///  * TUM:   `timestamp tx ty tz qx qy qz qw` (tum.hpp);
///  * EuRoC: `timestamp[ns] px py pz qw qx qy qz [...]`, comma or space separated, qw first, extra columns ignored;
///  * KITTI: 12 numbers per line, the row-major 3×4 [R | t]; timestamps from an optional times file, else the index;
///  * index: `tx ty tz qx qy qz qw` (7 numbers, TUM order without a timestamp); the timestamp is the pose's index.
/// An empty file (no pose) is an error. Timestamp order is checked by check_timestamps(): strictly increasing is
/// required (`strict`, the default of read_trajectory) or restored (`sort_and_dedupe`: stable sort by time, later
/// duplicates dropped; TUM's fr2_desk ground truth has one duplicate stamp).
/// Malformed lines throw rayslam::Error with file:line; rotations are normalised / projected, never rejected for
/// being slightly off.
#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "rayslam/io/tum.hpp"

namespace rayslam {
namespace io {

enum class TrajectoryFormat { automatic, tum, euroc, kitti, index };
enum class TimestampOrder { strict, sort_and_dedupe, as_is };

/// "auto", "tum", "euroc", "kitti" or "index" (command-line spelling); anything else is an Error.
inline TrajectoryFormat trajectory_format_from_string(const std::string& f) {
  if (f == "auto") return TrajectoryFormat::automatic;
  if (f == "tum") return TrajectoryFormat::tum;
  if (f == "euroc") return TrajectoryFormat::euroc;
  if (f == "kitti") return TrajectoryFormat::kitti;
  if (f == "index") return TrajectoryFormat::index;
  throw Error("trajectory format must be auto, tum, euroc, kitti or index, got '" + f + "'");
}

namespace detail {
/// Numbers of one line, commas treated as spaces (EuRoC's csv).
inline std::vector<double> numbers(std::string line, const std::string& where) {
  for (char& c : line)
    if (c == ',') c = ' ';
  return parse_numbers(line, where);
}
inline bool skip(const std::string& line) { return blank_or_comment(line, "#%"); }
/// fn(numbers, "name:line") for every data line of a text stream (comments and blank lines skipped).
template <class Fn>
void for_each_data_line(std::istream& in, const std::string& name, Fn&& fn) {
  std::string line;
  for (int lineno = 1; std::getline(in, line); ++lineno) {
    if (skip(line)) continue;
    const std::string where = name + ":" + std::to_string(lineno);
    fn(numbers(line, where), where);
  }
}
/// The same over a file.
template <class Fn>
void for_each_data_line(const std::string& path, Fn&& fn) {
  std::ifstream f(path);
  RAYSLAM_CHECK(f.good(), "cannot open trajectory file '" << path << "'");
  for_each_data_line(f, path, std::forward<Fn>(fn));
}
}  // namespace detail

/// EuRoC text from a stream (`name` for messages); read_euroc opens a file.
inline std::vector<StampedPose> parse_euroc(std::istream& in, const std::string& name) {
  std::vector<StampedPose> out;
  detail::for_each_data_line(in, name, [&](const std::vector<double>& v, const std::string& where) {
    RAYSLAM_CHECK(v.size() >= 8, where << ": expected at least 8 fields (t[ns] px py pz qw qx qy qz), got " << v.size());
    const Eigen::Quaterniond q(v[4], v[5], v[6], v[7]);
    RAYSLAM_CHECK(q.norm() > 1e-12, where << ": zero quaternion");
    out.push_back({v[0] * 1e-9, lie::SE3d(q, Eigen::Vector3d(v[1], v[2], v[3]))});
  });
  return out;
}
inline std::vector<StampedPose> read_euroc(const std::string& path) {
  std::ifstream f(path);
  RAYSLAM_CHECK(f.good(), "cannot open trajectory file '" << path << "'");
  return parse_euroc(f, path);
}

/// KITTI poses from a stream; `times` (optional) gives one timestamp per pose, else the index is used.
inline std::vector<StampedPose> parse_kitti(std::istream& in, const std::string& name,
                                            const std::vector<double>& times = {}, const std::string& times_name = "") {
  std::vector<StampedPose> out;
  detail::for_each_data_line(in, name, [&](const std::vector<double>& v, const std::string& where) {
    RAYSLAM_CHECK(v.size() == 12, where << ": expected 12 fields (row-major 3x4 [R|t]), got " << v.size());
    RAYSLAM_CHECK(times.empty() || out.size() < times.size(),
                  where << ": more poses than timestamps in '" << times_name << "'");
    Eigen::Matrix<double, 3, 4> m;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) m(r, c) = v[std::size_t(4 * r + c)];
    out.push_back({times.empty() ? double(out.size()) : times[out.size()], lie::SE3d::from_matrix(m)});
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
  std::ifstream f(path);
  RAYSLAM_CHECK(f.good(), "cannot open trajectory file '" << path << "'");
  return parse_kitti(f, path, times, times_path);
}

inline std::vector<StampedPose> parse_index_stamped(std::istream& in, const std::string& name) {
  std::vector<StampedPose> out;
  detail::for_each_data_line(in, name, [&](const std::vector<double>& v, const std::string& where) {
    RAYSLAM_CHECK(v.size() == 7, where << ": expected 7 fields (tx ty tz qx qy qz qw), got " << v.size());
    const Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
    RAYSLAM_CHECK(q.norm() > 1e-12, where << ": zero quaternion");
    out.push_back({double(out.size()), lie::SE3d(q, Eigen::Vector3d(v[0], v[1], v[2]))});
  });
  return out;
}
inline std::vector<StampedPose> read_index_stamped(const std::string& path) {
  std::ifstream f(path);
  RAYSLAM_CHECK(f.good(), "cannot open trajectory file '" << path << "'");
  return parse_index_stamped(f, path);
}

/// Checks (strict) or restores (sort_and_dedupe) strictly increasing timestamps; returns how many poses were dropped
/// as duplicates. `name` is used in messages (the pose index counts data lines from 0).
inline int check_timestamps(std::vector<StampedPose>& traj, const std::string& name, TimestampOrder order) {
  if (order == TimestampOrder::as_is) return 0;
  for (std::size_t k = 0; k < traj.size(); ++k)
    RAYSLAM_CHECK(std::isfinite(traj[k].timestamp), name << ": pose " << k << " has a non-finite timestamp");
  if (order == TimestampOrder::strict) {
    for (std::size_t k = 1; k < traj.size(); ++k) {
      RAYSLAM_CHECK(traj[k].timestamp != traj[k - 1].timestamp,
                    name << ": pose " << k << " repeats timestamp " << traj[k].timestamp
                         << " (use TimestampOrder::sort_and_dedupe to drop duplicates)");
      RAYSLAM_CHECK(traj[k].timestamp > traj[k - 1].timestamp,
                    name << ": pose " << k << " has timestamp " << traj[k].timestamp << " before the previous "
                         << traj[k - 1].timestamp << " (use TimestampOrder::sort_and_dedupe to sort)");
    }
    return 0;
  }
  std::stable_sort(traj.begin(), traj.end(),
                   [](const StampedPose& a, const StampedPose& b) { return a.timestamp < b.timestamp; });
  std::vector<StampedPose> out;
  out.reserve(traj.size());
  for (const auto& p : traj)
    if (out.empty() || p.timestamp != out.back().timestamp) out.push_back(p);
  const int dropped = int(traj.size() - out.size());
  traj.swap(out);
  return dropped;
}

/// Guesses the format from the first data line: 12 numbers → KITTI, a first number > 1e12 (nanoseconds) → EuRoC,
/// 8 numbers → TUM, 7 → index-stamped.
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
    if (v.size() == 7) return TrajectoryFormat::index;
    RAYSLAM_CHECK(false, path << ":" << lineno << ": cannot tell the trajectory format from " << v.size() << " fields");
  }
  RAYSLAM_CHECK(false, "'" << path << "' holds no poses");
  return TrajectoryFormat::tum;
}

/// Reads any supported format; the timestamps are then checked or restored as `order` says, and an empty file is an
/// error. `dropped` (optional) receives the number of duplicate stamps removed by sort_and_dedupe.
inline std::vector<StampedPose> read_trajectory(const std::string& path,
                                                TrajectoryFormat fmt = TrajectoryFormat::automatic,
                                                TimestampOrder order = TimestampOrder::strict, int* dropped = nullptr) {
  if (fmt == TrajectoryFormat::automatic) fmt = detect_format(path);
  std::vector<StampedPose> t;
  switch (fmt) {
    case TrajectoryFormat::euroc: t = read_euroc(path); break;
    case TrajectoryFormat::kitti: t = read_kitti(path); break;
    case TrajectoryFormat::index: t = read_index_stamped(path); break;
    default: t = read_tum(path); break;
  }
  RAYSLAM_CHECK(!t.empty(), "'" << path << "' holds no poses");
  const int d = check_timestamps(t, path, order);
  if (dropped) *dropped = d;
  return t;
}

}  // namespace io
}  // namespace rayslam
