#pragma once
/// \file bundler.hpp
/// Bundler's bundle files (Snavely et al., "Photo Tourism", 2006; `bundle.out`, v0.3):
///   # Bundle file v0.3
///   <cameras> <points>
///   <f k₁ k₂> <R: 3 rows> <t>                      × cameras (f = 0: a camera Bundler did not register)
///   <X Y Z> <r g b> <n> <camera key x y> × n       × points
/// The camera is BAL's (io/bal.hpp; BAL's files come from Bundler): P = R·X + t, looking down −z, pixels from the
/// image centre with y up. read_bundler checks every count, index and number and that each registered camera's R is
/// a rotation (to 1e-6; a rayslam::Error naming file:line otherwise), and that no view names an unregistered
/// camera; write_bundler writes atomically (io/atomic_file.hpp) with 17 significant digits. bal_from_bundler and
/// update_bundler move cameras and points between the two forms (an unregistered camera becomes an identity camera
/// with f = 1 and no observations).
#include <cmath>
#include <fstream>
#include <iomanip>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "rayslam/core/error.hpp"
#include "rayslam/io/atomic_file.hpp"
#include "rayslam/io/bal.hpp"
#include "rayslam/io/text.hpp"

namespace rayslam {
namespace io {

struct BundlerCamera {
  double f = 0, k1 = 0, k2 = 0;
  Eigen::Matrix3d R = Eigen::Matrix3d::Zero();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  bool registered() const { return f > 0; }
};

struct BundlerView {
  int camera = 0, key = 0;
  Eigen::Vector2d uv = Eigen::Vector2d::Zero();
};

struct BundlerPoint {
  Eigen::Vector3d X = Eigen::Vector3d::Zero();
  Eigen::Vector3i color = Eigen::Vector3i::Zero();
  std::vector<BundlerView> views;
};

struct BundlerFile {
  std::vector<BundlerCamera> cameras;
  std::vector<BundlerPoint> points;
};

inline BundlerFile read_bundler(std::istream& in, const std::string& name = "bundle.out") {
  detail::NumberCursor cur(in, name);
  std::string header;
  RAYSLAM_CHECK(cur.next_line(header), name << ": empty file");
  RAYSLAM_CHECK(header.rfind("# Bundle file v0.3", 0) == 0,
                name << ":1: not a Bundler v0.3 file (header " << quoted(header) << ")");
  constexpr long long kMax = 1LL << 30;
  const int nc = cur.next_index("the camera count", kMax), np = cur.next_index("the point count", kMax);
  BundlerFile b;
  b.cameras.resize(std::size_t(nc));
  for (auto& c : b.cameras) {
    c.f = cur.next("a camera's focal length");
    c.k1 = cur.next("a camera's k1");
    c.k2 = cur.next("a camera's k2");
    RAYSLAM_CHECK(c.f >= 0, cur.where() << ": focal length " << c.f << " is negative");
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < 3; ++k) c.R(r, k) = cur.next("a camera's rotation");
    for (int k = 0; k < 3; ++k) c.t[k] = cur.next("a camera's translation");
    if (c.registered())
      RAYSLAM_CHECK((c.R.transpose() * c.R - Eigen::Matrix3d::Identity()).norm() < 1e-6 && c.R.determinant() > 0,
                    cur.where() << ": a registered camera's R is not a rotation");
  }
  b.points.resize(std::size_t(np));
  for (auto& p : b.points) {
    for (int k = 0; k < 3; ++k) p.X[k] = cur.next("a point's coordinates");
    for (int k = 0; k < 3; ++k) p.color[k] = cur.next_index("a point's colour", 255);
    const int nv = cur.next_index("a point's view count", nc);
    p.views.resize(std::size_t(nv));
    for (auto& v : p.views) {
      v.camera = cur.next_index("a view's camera", nc - 1LL);
      RAYSLAM_CHECK(b.cameras[std::size_t(v.camera)].registered(),
                    cur.where() << ": a view of camera " << v.camera << ", which Bundler did not register (f = 0)");
      v.key = cur.next_index("a view's key", kMax);
      v.uv.x() = cur.next("a view's x");
      v.uv.y() = cur.next("a view's y");
    }
  }
  RAYSLAM_CHECK(cur.at_end(), cur.where() << ": data after the last point (the counts disagree with the data)");
  return b;
}

inline BundlerFile read_bundler(const std::string& path) {
  std::ifstream in(path);
  RAYSLAM_CHECK(in, "read_bundler: cannot open " << quoted(path));
  return read_bundler(in, path);
}

inline void write_bundler(std::ostream& os, const BundlerFile& b) {
  os << "# Bundle file v0.3\n" << std::setprecision(17);
  os << b.cameras.size() << ' ' << b.points.size() << '\n';
  for (const auto& c : b.cameras) {
    os << c.f << ' ' << c.k1 << ' ' << c.k2 << '\n';
    for (int r = 0; r < 3; ++r) os << c.R(r, 0) << ' ' << c.R(r, 1) << ' ' << c.R(r, 2) << '\n';
    os << c.t.x() << ' ' << c.t.y() << ' ' << c.t.z() << '\n';
  }
  for (const auto& p : b.points) {
    os << p.X.x() << ' ' << p.X.y() << ' ' << p.X.z() << '\n';
    os << p.color.x() << ' ' << p.color.y() << ' ' << p.color.z() << '\n';
    os << p.views.size();
    for (const auto& v : p.views) os << ' ' << v.camera << ' ' << v.key << ' ' << v.uv.x() << ' ' << v.uv.y();
    os << '\n';
  }
}

/// Writes `path` atomically (the caller names the file: nothing else is ever overwritten).
inline void write_bundler(const std::string& path, const BundlerFile& b) {
  for (const auto& p : b.points)
    for (const auto& v : p.views)
      RAYSLAM_CHECK(v.camera >= 0 && v.camera < int(b.cameras.size()),
                    "write_bundler: a view of camera " << v.camera << " outside " << b.cameras.size());
  write_file_atomically(path, [&](std::ostream& os) { write_bundler(os, b); });
}

/// The BAL problem of a bundle file: cameras in order (angle-axis from R), points in order, one observation per view.
inline BalProblem bal_from_bundler(const BundlerFile& b) {
  BalProblem bp;
  for (const auto& c : b.cameras) {
    BalCamera bc;
    if (c.registered()) {
      const Eigen::AngleAxisd aa(c.R);
      bc.rotation = aa.angle() * aa.axis();
      bc.translation = c.t;
      bc.f = c.f, bc.k1 = c.k1, bc.k2 = c.k2;
    }  // else: the identity camera with f = 1 (no view names it)
    bp.cameras.push_back(bc);
  }
  for (std::size_t p = 0; p < b.points.size(); ++p) {
    bp.points.push_back(b.points[p].X);
    for (const auto& v : b.points[p].views) bp.observations.push_back({v.camera, int(p), v.uv});
  }
  return bp;
}

/// `b` with the registered cameras and the points of `bp` (a solved bal_from_bundler(b)); views and colours kept.
inline void update_bundler(BundlerFile& b, const BalProblem& bp) {
  RAYSLAM_CHECK(bp.cameras.size() == b.cameras.size() && bp.points.size() == b.points.size(),
                "update_bundler: " << bp.cameras.size() << " cameras and " << bp.points.size() << " points for "
                                   << b.cameras.size() << " and " << b.points.size());
  for (std::size_t i = 0; i < b.cameras.size(); ++i) {
    if (!b.cameras[i].registered()) continue;
    const BalCamera& c = bp.cameras[i];
    const double angle = c.rotation.norm();
    b.cameras[i].R = angle > 0 ? Eigen::AngleAxisd(angle, c.rotation / angle).toRotationMatrix()
                               : Eigen::Matrix3d::Identity();
    b.cameras[i].t = c.translation;
    b.cameras[i].f = c.f, b.cameras[i].k1 = c.k1, b.cameras[i].k2 = c.k2;
  }
  for (std::size_t p = 0; p < b.points.size(); ++p) b.points[p].X = bp.points[p];
}

}  // namespace io
}  // namespace rayslam
