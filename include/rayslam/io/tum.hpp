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
#include "rayslam/lie/se3.hpp"

namespace rayslam {
namespace io {

struct StampedPose {
  double timestamp = 0.0;
  lie::SE3d T_WC;
};

/// Parses TUM text from a stream; `name` is used in error messages.
inline std::vector<StampedPose> parse_tum(std::istream& in, const std::string& name) {
  std::vector<StampedPose> out;
  std::string line;
  int lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    std::istringstream ls(line);
    double v[8];
    int n = 0;
    std::string tok;
    while (ls >> tok) {
      RAYSLAM_CHECK(n < 8, name << ":" << lineno << ": expected 8 fields (timestamp tx ty tz qx qy qz qw), got more");
      char* end = nullptr;
      v[n] = std::strtod(tok.c_str(), &end);
      RAYSLAM_CHECK(end && *end == '\0' && !tok.empty(), name << ":" << lineno << ": field " << n + 1 << " '" << tok
                                                              << "' is not a number");
      RAYSLAM_CHECK(std::isfinite(v[n]), name << ":" << lineno << ": field " << n + 1 << " is not finite");
      ++n;
    }
    RAYSLAM_CHECK(n == 8, name << ":" << lineno << ": expected 8 fields (timestamp tx ty tz qx qy qz qw), got " << n);
    const double qn = std::sqrt(v[4] * v[4] + v[5] * v[5] + v[6] * v[6] + v[7] * v[7]);
    RAYSLAM_CHECK(qn > 1e-12, name << ":" << lineno << ": zero quaternion");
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
