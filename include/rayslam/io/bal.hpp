#pragma once
/// \file bal.hpp
/// Bundle Adjustment in the Large files (Agarwal et al., ECCV 2010; the format of Ceres's BAL example):
///   <cameras> <points> <observations>
///   <camera> <point> <x> <y>                       × observations
///   <r₁ r₂ r₃ t₁ t₂ t₃ f k₁ k₂>                    × cameras (angle-axis rotation, translation, focal, radial)
///   <X Y Z>                                        × points
/// whitespace-separated in any layout. The camera maps P = R·X + t to p = −(P_x, P_y)/P_z (it looks down −z), then
/// u = f·(1 + k₁‖p‖² + k₂‖p‖⁴)·p, in pixels from the image centre (y up).
/// read_bal checks every count, index and number (truncation, counts that disagree with the data, NaN, a non-positive
/// focal length, an observation of a missing camera or point: a rayslam::Error naming file:line); write_bal writes
/// atomically (io/atomic_file.hpp), with 17 significant digits so that a round trip is exact.
#include <cmath>
#include <fstream>
#include <iomanip>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "rayslam/core/error.hpp"
#include "rayslam/io/atomic_file.hpp"
#include "rayslam/io/text.hpp"

namespace rayslam {
namespace io {

struct BalCamera {
  Eigen::Vector3d rotation = Eigen::Vector3d::Zero();  ///< angle-axis (Rodrigues) of R
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  double f = 1, k1 = 0, k2 = 0;
};

struct BalObservation {
  int camera = 0, point = 0;
  Eigen::Vector2d uv = Eigen::Vector2d::Zero();
};

struct BalProblem {
  std::vector<BalCamera> cameras;
  std::vector<Eigen::Vector3d> points;
  std::vector<BalObservation> observations;
};

/// The BAL projection of world point X by camera c (no validity check: P_z = 0 gives non-finite pixels).
inline Eigen::Vector2d bal_project(const BalCamera& c, const Eigen::Vector3d& X) {
  const double angle = c.rotation.norm();
  const Eigen::Matrix3d R =
      angle > 0 ? Eigen::AngleAxisd(angle, c.rotation / angle).toRotationMatrix() : Eigen::Matrix3d::Identity();
  const Eigen::Vector3d P = R * X + c.translation;
  const Eigen::Vector2d p = -P.head<2>() / P.z();
  const double r2 = p.squaredNorm();
  return c.f * (1 + c.k1 * r2 + c.k2 * r2 * r2) * p;
}


inline BalProblem read_bal(std::istream& in, const std::string& name = "BAL") {
  detail::NumberCursor cur(in, name);
  constexpr long long kMax = 1LL << 30;
  const int nc = cur.next_index("the camera count", kMax), np = cur.next_index("the point count", kMax);
  const int no = cur.next_index("the observation count", kMax);
  BalProblem bp;
  bp.observations.resize(std::size_t(no));
  for (auto& o : bp.observations) {
    o.camera = cur.next_index("an observation's camera", nc - 1LL);
    o.point = cur.next_index("an observation's point", np - 1LL);
    o.uv.x() = cur.next("an observation's x");
    o.uv.y() = cur.next("an observation's y");
  }
  bp.cameras.resize(std::size_t(nc));
  for (auto& c : bp.cameras) {
    for (int k = 0; k < 3; ++k) c.rotation[k] = cur.next("a camera's rotation");
    for (int k = 0; k < 3; ++k) c.translation[k] = cur.next("a camera's translation");
    c.f = cur.next("a camera's focal length");
    RAYSLAM_CHECK(c.f > 0, cur.where() << ": focal length " << c.f << " is not positive");
    c.k1 = cur.next("a camera's k1");
    c.k2 = cur.next("a camera's k2");
  }
  bp.points.resize(std::size_t(np));
  for (auto& X : bp.points)
    for (int k = 0; k < 3; ++k) X[k] = cur.next("a point's coordinates");
  RAYSLAM_CHECK(cur.at_end(), cur.where() << ": data after the last point (the counts disagree with the data)");
  return bp;
}

inline BalProblem read_bal(const std::string& path) {
  std::ifstream in(path);
  RAYSLAM_CHECK(in, "read_bal: cannot open " << quoted(path));
  return read_bal(in, path);
}

inline void write_bal(std::ostream& os, const BalProblem& bp) {
  os << std::setprecision(17);
  os << bp.cameras.size() << ' ' << bp.points.size() << ' ' << bp.observations.size() << '\n';
  for (const auto& o : bp.observations) os << o.camera << ' ' << o.point << ' ' << o.uv.x() << ' ' << o.uv.y() << '\n';
  for (const auto& c : bp.cameras) {
    for (int k = 0; k < 3; ++k) os << c.rotation[k] << '\n';
    for (int k = 0; k < 3; ++k) os << c.translation[k] << '\n';
    os << c.f << '\n' << c.k1 << '\n' << c.k2 << '\n';
  }
  for (const auto& X : bp.points) os << X.x() << '\n' << X.y() << '\n' << X.z() << '\n';
}

/// Writes `path` atomically (the caller names the file: nothing else is ever overwritten).
inline void write_bal(const std::string& path, const BalProblem& bp) {
  for (const auto& o : bp.observations)
    RAYSLAM_CHECK(o.camera >= 0 && o.camera < int(bp.cameras.size()) && o.point >= 0 && o.point < int(bp.points.size()),
                  "write_bal: an observation of camera " << o.camera << " and point " << o.point << " outside "
                                                         << bp.cameras.size() << " cameras and " << bp.points.size()
                                                         << " points");
  write_file_atomically(path, [&](std::ostream& os) { write_bal(os, bp); });
}

}  // namespace io
}  // namespace rayslam
