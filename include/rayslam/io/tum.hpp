#pragma once
/// \file tum.hpp
/// TUM RGB-D trajectory files: one pose per line, `timestamp tx ty tz qx qy qz qw` (T_WC, camera to world), '#'
/// comments and blank lines ignored. Malformed lines throw rayslam::Error naming file:line; quaternions are
/// normalised (a zero or non-finite one is an error).
#include <cmath>
#include <fstream>
#include <iomanip>
#include <sstream>
#include <string>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/data/stamped_pose.hpp"
#include "rayslam/io/text.hpp"
#include "rayslam/lie/se3.hpp"

namespace rayslam {
namespace io {



/// Parses TUM text from a stream; `name` is used in error messages.
inline std::vector<StampedPose> parse_tum(std::istream& in, const std::string& name) {
  std::vector<StampedPose> out;
  std::string line;
  for (int lineno = 1; std::getline(in, line); ++lineno) {
    if (detail::blank_or_comment(line)) continue;
    const std::string where = name + ":" + std::to_string(lineno);
    const std::vector<double> v = detail::parse_numbers(line, where);
    RAYSLAM_CHECK(v.size() == 8, where << ": expected 8 fields (timestamp tx ty tz qx qy qz qw), got " << v.size());
    const double qn = std::sqrt(v[4] * v[4] + v[5] * v[5] + v[6] * v[6] + v[7] * v[7]);
    RAYSLAM_CHECK(qn > 1e-12, where << ": zero quaternion");
    StampedPose p;
    p.timestamp = v[0];
    p.T_WC = lie::SE3d(Eigen::Quaterniond(v[7], v[4], v[5], v[6]), Eigen::Vector3d(v[1], v[2], v[3]));
    out.push_back(p);
  }
  return out;
}

inline std::vector<StampedPose> read_tum(const std::string& path) {
  std::ifstream f(path);
  RAYSLAM_CHECK(f.good(), "cannot open trajectory file '" << path << "'");
  return parse_tum(f, path);
}

inline void write_tum(std::ostream& out, const std::vector<StampedPose>& poses) {
  out << std::setprecision(9) << std::fixed;
  for (const auto& p : poses) {
    const auto t = p.T_WC.translation();
    const auto q = p.T_WC.quaternion();
    out << std::setprecision(6) << p.timestamp << std::setprecision(9) << ' ' << t.x() << ' ' << t.y() << ' ' << t.z()
        << ' ' << q.x() << ' ' << q.y() << ' ' << q.z() << ' ' << q.w() << '\n';
  }
}

}  // namespace io
}  // namespace rayslam
