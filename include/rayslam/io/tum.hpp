#pragma once
/// \file tum.hpp
/// TUM RGB-D trajectory files: one pose per line, `timestamp tx ty tz qx qy qz qw` (T_WC, camera to world), '#'
/// comments and blank lines ignored. Malformed lines throw rayslam::Error naming file:line; quaternions are
/// normalised (a zero or non-finite one is an error).
#include <cmath>
#include <fstream>
#include <istream>
#include <iomanip>
#include <sstream>
#include <string>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/data/stamped_pose.hpp"
#include "rayslam/io/atomic_file.hpp"
#include "rayslam/io/text.hpp"
#include "rayslam/lie/se3.hpp"

namespace rayslam {
namespace io {



namespace detail {
/// One TUM data line (8 fields) as a pose.
inline StampedPose tum_pose(const std::vector<double>& v, const std::string& where) {
  RAYSLAM_CHECK(v.size() == 8, where << ": expected 8 fields (timestamp tx ty tz qx qy qz qw), got " << v.size());
  return {v[0], lie::SE3d(unit_quaternion(v[7], v[4], v[5], v[6], where), position(v[1], v[2], v[3], where))};
}
}  // namespace detail

/// Parses TUM text from a stream (read once); `name` is used in error messages.
inline std::vector<StampedPose> parse_tum(std::istream& in, const std::string& name) {
  std::vector<StampedPose> out;
  detail::LineReader lines(in, name);
  std::string line;
  while (lines.next(line)) {
    if (detail::blank_or_comment(line)) continue;
    out.push_back(detail::tum_pose(detail::parse_numbers(line, lines.where()), lines.where()));
  }
  return out;
}

inline std::vector<StampedPose> read_tum(const std::string& path) {
  std::ifstream f(path);
  RAYSLAM_CHECK(f.good(), "cannot open trajectory file '" << path << "'");
  return parse_tum(f, path);
}

/// Writes TUM text; the stream's error state is the caller's to check (AtomicFile does).
inline void write_tum(std::ostream& out, const std::vector<StampedPose>& poses) {
  out << std::setprecision(9) << std::fixed;
  for (const auto& p : poses) {
    const auto t = p.T_WC.translation();
    const auto q = p.T_WC.quaternion();
    out << std::setprecision(6) << p.timestamp << std::setprecision(9) << ' ' << t.x() << ' ' << t.y() << ' ' << t.z()
        << ' ' << q.x() << ' ' << q.y() << ' ' << q.z() << ' ' << q.w() << '\n';
  }
}

/// Writes a TUM file atomically (complete or untouched; write errors are an Error naming the file).
inline void write_tum(const std::string& path, const std::vector<StampedPose>& poses) {
  write_file_atomically(path, [&](std::ostream& out) { write_tum(out, poses); });
}

}  // namespace io
}  // namespace rayslam
