#pragma once
/// \file trajectory.hpp
/// Camera trajectories from the common formats, all returned as T_WC with timestamps in seconds:
///  * TUM:   `timestamp tx ty tz qx qy qz qw` (tum.hpp);
///  * EuRoC: `timestamp[ns] px py pz qw qx qy qz [...]`, comma or space separated, qw first, extra columns ignored;
///  * KITTI: 12 numbers per line, the row-major 3×4 [R | t]; timestamps from an optional times file, else the index;
///  * index: `tx ty tz qx qy qz qw` (7 numbers, TUM order without a timestamp); the timestamp is the pose's index.
/// Every reader makes one pass over its stream (pipes and FIFOs work). `automatic` decides at the first data line:
/// 12 numbers → KITTI, 7 → index, more than 8 with a nanosecond-size first field → EuRoC, 8 → TUM, unless a header
/// comment above names the columns (EuRoC's "[ns]"/"q_RS_w", TUM's "qx qy qz qw"); 8 numbers with a nanosecond-size
/// stamp and no such header is refused (EuRoC or TUM with ns stamps?). The format used is reported
/// (TrajectoryReadInfo). An empty file (no pose) is an error, and so is more than TrajectoryReadOptions::max_poses.
/// Timestamp order is checked by check_timestamps(): strictly increasing is required (`strict`, the default of
/// read_trajectory) or restored (`sort_and_dedupe`: stable sort by time, later duplicates dropped; TUM's fr2_desk
/// ground truth has one duplicate stamp).
/// Malformed lines throw rayslam::Error with file:line; rotations are normalised / projected, never rejected for
/// being slightly off; positions beyond ±1e12 are refused.
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iomanip>
#include <new>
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

/// How read_trajectory / parse_trajectory read: the format (automatic: detected from the first data line and the
/// header comment above it), the timestamp order, KITTI's optional times file, and the most poses accepted (more
/// is an Error before memory runs out: ≈ 64 bytes a pose).
struct TrajectoryReadOptions {
  TrajectoryFormat format = TrajectoryFormat::automatic;
  TimestampOrder order = TimestampOrder::strict;
  std::string kitti_times;            ///< KITTI: a file of one timestamp per pose (empty: the index)
  std::size_t max_poses = 10000000;   ///< 10⁷ poses: a day at 100 Hz, ≈ 0.7 GB

};

/// What a read found: the format used (the detected one under automatic) and the duplicates dropped.
struct TrajectoryReadInfo {
  TrajectoryFormat format = TrajectoryFormat::tum;
  int dropped = 0;
};

inline const char* to_string(TrajectoryFormat f) {
  switch (f) {
    case TrajectoryFormat::automatic: return "auto";
    case TrajectoryFormat::tum: return "tum";
    case TrajectoryFormat::euroc: return "euroc";
    case TrajectoryFormat::kitti: return "kitti";
    case TrajectoryFormat::index: return "index";
  }
  return "unknown";
}

namespace detail {
/// Numbers of one line, commas treated as spaces (EuRoC's csv).
inline std::vector<double> numbers(std::string line, const std::string& where) {
  for (char& c : line)
    if (c == ',') c = ' ';
  return parse_numbers(line, where);
}
inline bool skip(const std::string& line) { return blank_or_comment(line, "#%"); }

inline StampedPose euroc_pose(const std::vector<double>& v, const std::string& where) {
  RAYSLAM_CHECK(v.size() >= 8, where << ": expected at least 8 fields (t[ns] px py pz qw qx qy qz), got " << v.size());
  return {v[0] * 1e-9, lie::SE3d(unit_quaternion(v[4], v[5], v[6], v[7], where), position(v[1], v[2], v[3], where))};
}
inline StampedPose index_pose(const std::vector<double>& v, std::size_t index, const std::string& where) {
  RAYSLAM_CHECK(v.size() == 7, where << ": expected 7 fields (tx ty tz qx qy qz qw), got " << v.size());
  return {double(index), lie::SE3d(unit_quaternion(v[6], v[3], v[4], v[5], where), position(v[0], v[1], v[2], where))};
}
inline StampedPose kitti_pose(const std::vector<double>& v, double stamp, const std::string& where) {
  RAYSLAM_CHECK(v.size() == 12, where << ": expected 12 fields (row-major 3x4 [R|t]), got " << v.size());
  Eigen::Matrix<double, 3, 4> m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = v[std::size_t(4 * r + c)];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      RAYSLAM_CHECK(std::abs(m(r, c)) <= 1e3, where << ": rotation entry " << m(r, c) << " is not a rotation's");
  position(m(0, 3), m(1, 3), m(2, 3), where);
  return {stamp, lie::SE3d::from_matrix(m)};
}

/// The format a header comment names: EuRoC's columns ("[ns]", "q_RS_w") or TUM's ("tx ty tz qx qy qz qw").
inline TrajectoryFormat format_from_header(const std::string& comment) {
  if (comment.find("[ns]") != std::string::npos || comment.find("q_RS_w") != std::string::npos)
    return TrajectoryFormat::euroc;
  if (comment.find("qx qy qz qw") != std::string::npos) return TrajectoryFormat::tum;
  return TrajectoryFormat::automatic;
}

/// The format of the first data line `v` (`header`: what the comments above it named). A nanosecond-size first field
/// with exactly 8 fields is either EuRoC (qw first) or TUM with nanosecond stamps: without a header saying which,
/// that guess is refused.
inline TrajectoryFormat detect_from_line(const std::vector<double>& v, TrajectoryFormat header, const std::string& where) {
  if (v.size() == 12) return TrajectoryFormat::kitti;
  if (v.size() == 7) return TrajectoryFormat::index;
  if (v.size() > 8 && v[0] > 1e12) return TrajectoryFormat::euroc;
  if (v.size() == 8) {
    if (header != TrajectoryFormat::automatic) return header;
    RAYSLAM_CHECK(v[0] <= 1e12, where << ": 8 fields with a nanosecond-size timestamp: EuRoC (qw first) or TUM "
                                         "with nanosecond stamps (qw last)? Name the format (--format euroc|tum)");
    return TrajectoryFormat::tum;
  }
  RAYSLAM_CHECK(false, where << ": cannot tell the trajectory format from " << v.size()
                             << " fields (TUM 8, EuRoC >= 8, KITTI 12, index 7)");
  return TrajectoryFormat::tum;
}

/// Parses one stream, read once, in `fmt` (automatic: detected at the first data line).
inline std::vector<StampedPose> parse_any(std::istream& in, const std::string& name, TrajectoryFormat fmt,
                                          std::size_t max_poses, const std::vector<double>& times,
                                          const std::string& times_name, TrajectoryFormat* used) {
  std::vector<StampedPose> out;
  LineReader lines(in, name);
  std::string line;
  TrajectoryFormat header = TrajectoryFormat::automatic;
  try {
    while (lines.next(line)) {
      if (skip(line)) {
        if (out.empty() && fmt == TrajectoryFormat::automatic && header == TrajectoryFormat::automatic)
          header = format_from_header(line);
        continue;
      }
      const std::string where = lines.where();
      const std::vector<double> v = numbers(line, where);
      if (fmt == TrajectoryFormat::automatic) fmt = detect_from_line(v, header, where);
      RAYSLAM_CHECK(out.size() < max_poses, where << ": more than " << max_poses
                                                  << " poses (TrajectoryReadOptions::max_poses)");
      switch (fmt) {
        case TrajectoryFormat::euroc: out.push_back(euroc_pose(v, where)); break;
        case TrajectoryFormat::index: out.push_back(index_pose(v, out.size(), where)); break;
        case TrajectoryFormat::kitti:
          RAYSLAM_CHECK(times.empty() || out.size() < times.size(),
                        where << ": more poses than timestamps in '" << times_name << "'");
          out.push_back(kitti_pose(v, times.empty() ? double(out.size()) : times[out.size()], where));
          break;
        default: out.push_back(tum_pose(v, where)); break;
      }
    }
  } catch (const std::bad_alloc&) {  // below the pose limit but above the memory: an Error, not a crash
    out = std::vector<StampedPose>();
    RAYSLAM_CHECK(false, lines.where() << ": out of memory after " << lines.line_number()
                                       << " lines (lower TrajectoryReadOptions::max_poses or read in parts)");
  }
  if (used) *used = fmt;
  return out;
}

inline std::ifstream open_trajectory(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  RAYSLAM_CHECK(f.good(), "cannot open trajectory file " << quoted(path) << ": " << std::strerror(errno));
  return f;
}

/// One timestamp per data line.
inline std::vector<double> read_times(const std::string& path) {
  std::vector<double> times;
  std::ifstream f = open_trajectory(path);
  LineReader lines(f, path);
  std::string line;
  while (lines.next(line)) {
    if (skip(line)) continue;
    const auto v = numbers(line, lines.where());
    RAYSLAM_CHECK(v.size() == 1, lines.where() << ": expected one timestamp");
    times.push_back(v[0]);
  }
  return times;
}
}  // namespace detail

/// EuRoC text from a stream (`name` for messages); read_euroc opens a file.
inline std::vector<StampedPose> parse_euroc(std::istream& in, const std::string& name) {
  return detail::parse_any(in, name, TrajectoryFormat::euroc, TrajectoryReadOptions{}.max_poses, {}, "", nullptr);
}
inline std::vector<StampedPose> read_euroc(const std::string& path) {
  std::ifstream f = detail::open_trajectory(path);
  return parse_euroc(f, path);
}

/// KITTI poses from a stream; `times` (optional) gives one timestamp per pose, else the index is used.
inline std::vector<StampedPose> parse_kitti(std::istream& in, const std::string& name,
                                            const std::vector<double>& times = {}, const std::string& times_name = "") {
  return detail::parse_any(in, name, TrajectoryFormat::kitti, TrajectoryReadOptions{}.max_poses, times, times_name,
                           nullptr);
}

inline std::vector<StampedPose> read_kitti(const std::string& path, const std::string& times_path = "") {
  const std::vector<double> times = times_path.empty() ? std::vector<double>{} : detail::read_times(times_path);
  std::ifstream f = detail::open_trajectory(path);
  return parse_kitti(f, path, times, times_path);
}

inline std::vector<StampedPose> parse_index_stamped(std::istream& in, const std::string& name) {
  return detail::parse_any(in, name, TrajectoryFormat::index, TrajectoryReadOptions{}.max_poses, {}, "", nullptr);
}
inline std::vector<StampedPose> read_index_stamped(const std::string& path) {
  std::ifstream f = detail::open_trajectory(path);
  return parse_index_stamped(f, path);
}

/// Checks (strict) or restores (sort_and_dedupe) strictly increasing timestamps; returns how many poses were dropped
/// as duplicates. `name` is used in messages (the pose index counts data lines from 0; stamps printed to the ns).
inline int check_timestamps(std::vector<StampedPose>& traj, const std::string& name, TimestampOrder order) {
  if (order == TimestampOrder::as_is) return 0;
  for (std::size_t k = 0; k < traj.size(); ++k)
    RAYSLAM_CHECK(std::isfinite(traj[k].timestamp), name << ": pose " << k << " has a non-finite timestamp");
  if (order == TimestampOrder::strict) {
    for (std::size_t k = 1; k < traj.size(); ++k) {
      RAYSLAM_CHECK(traj[k].timestamp != traj[k - 1].timestamp,
                    name << ": pose " << k << " repeats timestamp " << std::fixed << std::setprecision(9)
                         << traj[k].timestamp << " (use TimestampOrder::sort_and_dedupe to drop duplicates)");
      RAYSLAM_CHECK(traj[k].timestamp > traj[k - 1].timestamp,
                    name << ": pose " << k << " has timestamp " << std::fixed << std::setprecision(9)
                         << traj[k].timestamp << " before the previous " << traj[k - 1].timestamp
                         << " (use TimestampOrder::sort_and_dedupe to sort)");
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

/// Any supported format from a stream, read once (pipes and FIFOs included); the timestamps are then checked or
/// restored as `opt.order` says, and no pose is an error. `info` (optional) receives the format used and the
/// duplicates dropped.
inline std::vector<StampedPose> parse_trajectory(std::istream& in, const std::string& name,
                                                 const TrajectoryReadOptions& opt, TrajectoryReadInfo* info = nullptr) {
  const std::vector<double> times =
      opt.kitti_times.empty() ? std::vector<double>{} : detail::read_times(opt.kitti_times);
  TrajectoryFormat used = opt.format;
  std::vector<StampedPose> t = detail::parse_any(in, name, opt.format, opt.max_poses, times, opt.kitti_times, &used);
  RAYSLAM_CHECK(!t.empty(), quoted(name) << " holds no poses");
  const int d = check_timestamps(t, name, opt.order);
  if (info) *info = {used, d};
  return t;
}

inline std::vector<StampedPose> read_trajectory(const std::string& path, const TrajectoryReadOptions& opt,
                                                TrajectoryReadInfo* info = nullptr) {
  std::ifstream f = detail::open_trajectory(path);
  return parse_trajectory(f, path, opt, info);
}

/// The format of a file's first data line (opens the file; prefer read_trajectory's info, which reads once).
inline TrajectoryFormat detect_format(const std::string& path) {
  std::ifstream f = detail::open_trajectory(path);
  detail::LineReader lines(f, path);
  std::string line;
  TrajectoryFormat header = TrajectoryFormat::automatic;
  while (lines.next(line)) {
    if (detail::skip(line)) {
      if (header == TrajectoryFormat::automatic) header = detail::format_from_header(line);
      continue;
    }
    return detail::detect_from_line(detail::numbers(line, lines.where()), header, lines.where());
  }
  RAYSLAM_CHECK(false, quoted(path) << " holds no poses");
  return TrajectoryFormat::tum;
}

/// Reads any supported format (see TrajectoryReadOptions); `dropped` (optional) receives the number of duplicate
/// stamps removed by sort_and_dedupe.
inline std::vector<StampedPose> read_trajectory(const std::string& path,
                                                TrajectoryFormat fmt = TrajectoryFormat::automatic,
                                                TimestampOrder order = TimestampOrder::strict, int* dropped = nullptr) {
  TrajectoryReadOptions opt;
  opt.format = fmt;
  opt.order = order;
  TrajectoryReadInfo info;
  auto t = read_trajectory(path, opt, &info);
  if (dropped) *dropped = info.dropped;
  return t;
}

}  // namespace io
}  // namespace rayslam
