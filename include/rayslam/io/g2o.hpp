#pragma once
/// \file g2o.hpp
/// g2o 3D pose graphs: `VERTEX_SE3:QUAT id x y z qx qy qz qw` and
/// `EDGE_SE3:QUAT a b x y z qx qy qz qw I11 I12 … I66` (the 21 upper-triangular entries of the 6×6 information
/// matrix, order x y z then rotation). Other tags, wrong field counts, non-numbers, non-finite values, duplicate or
/// missing vertices throw rayslam::Error naming file:line. Quaternions are normalised; information matrices are
/// kept as given in the file (PoseGraphFile) and repaired where needed in the graph (to_pose_graph).
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iomanip>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/graph/pose_graph.hpp"
#include "rayslam/io/atomic_file.hpp"
#include "rayslam/io/text.hpp"
#include "rayslam/lie/se3.hpp"

namespace rayslam {
namespace io {

/// Largest accepted information entry: with positions within ±1e12 every χ² term stays far from overflow (real
/// graphs stay below 1e8).
constexpr double kMaxInformation = 1e30;

struct PoseGraphFile {
  struct Edge {
    int a = 0, b = 0;          ///< indices into poses (not the file's ids)
    lie::SE3d Z;               ///< measurement of T_a⁻¹·T_b
    Eigen::Matrix<double, 6, 6> information = Eigen::Matrix<double, 6, 6>::Identity();
  };
  std::vector<int> ids;          ///< the file's vertex ids, in file order
  std::vector<lie::SE3d> poses;  ///< initial values T_W_i
  std::vector<Edge> edges;
};

inline PoseGraphFile parse_g2o(std::istream& in, const std::string& name) {
  PoseGraphFile g;
  std::map<long, int> index;
  struct RawEdge {
    long a, b;
    int line;
    PoseGraphFile::Edge e;
  };
  std::vector<RawEdge> raw;
  std::string line;
  detail::LineReader lines(in, name);
  while (lines.next(line)) {
    const int lineno = lines.line_number();
    if (detail::blank_or_comment(line)) continue;
    std::istringstream ls(line);
    std::string tag;
    ls >> tag;
    const std::vector<double> v = detail::parse_numbers(ls, name + ":" + std::to_string(lineno));
    auto integer = [&](double x, const char* what) {
      RAYSLAM_CHECK(x == std::floor(x) && std::abs(x) <= 2147483647.0,
                    name << ":" << lineno << ": " << what << " '" << x << "' is not an integer id in the 32-bit range");
      return long(x);
    };
    if (tag == "VERTEX_SE3:QUAT") {
      RAYSLAM_CHECK(v.size() == 8, name << ":" << lineno << ": VERTEX_SE3:QUAT needs 8 fields, got " << v.size());
      const long id = integer(v[0], "vertex id");
      RAYSLAM_CHECK(!index.count(id), name << ":" << lineno << ": duplicate vertex id " << id);
      const std::string where = lines.where();
      index[id] = int(g.poses.size());
      g.ids.push_back(int(id));
      g.poses.emplace_back(detail::unit_quaternion(v[7], v[4], v[5], v[6], where),
                           detail::position(v[1], v[2], v[3], where));
    } else if (tag == "EDGE_SE3:QUAT") {
      RAYSLAM_CHECK(v.size() == 30, name << ":" << lineno << ": EDGE_SE3:QUAT needs 30 fields, got " << v.size());
      RawEdge r;
      r.a = integer(v[0], "vertex id");
      r.b = integer(v[1], "vertex id");
      r.line = lineno;
      const std::string where = lines.where();
      r.e.Z = lie::SE3d(detail::unit_quaternion(v[8], v[5], v[6], v[7], where), detail::position(v[2], v[3], v[4], where));
      int k = 9;
      for (int i = 0; i < 6; ++i)
        for (int j = i; j < 6; ++j) {
          RAYSLAM_CHECK(std::abs(v[std::size_t(k)]) <= kMaxInformation,
                        where << ": information entry " << v[std::size_t(k)] << " exceeds " << kMaxInformation
                              << " in magnitude");
          r.e.information(i, j) = r.e.information(j, i) = v[std::size_t(k++)];
        }
      raw.push_back(r);
    } else {
      RAYSLAM_CHECK(false, name << ":" << lineno << ": unsupported tag " << quoted(tag, 40)
                                << " (VERTEX_SE3:QUAT and EDGE_SE3:QUAT are read)");
    }
  }
  for (auto& r : raw) {
    RAYSLAM_CHECK(index.count(r.a) && index.count(r.b),
                  name << ":" << r.line << ": edge " << r.a << "-" << r.b << " refers to a missing vertex");
    RAYSLAM_CHECK(r.a != r.b, name << ":" << r.line << ": edge from vertex " << r.a << " to itself");
    r.e.a = index[r.a];
    r.e.b = index[r.b];
    g.edges.push_back(r.e);
  }
  RAYSLAM_CHECK(!g.poses.empty(), name << ": no vertices");
  return g;
}

inline PoseGraphFile read_g2o(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  RAYSLAM_CHECK(f.good(), "cannot open g2o file " << quoted(path) << ": " << std::strerror(errno));
  return parse_g2o(f, path);
}

/// Writes the file's graph with `poses` for its vertices (each must be finite: what is written can be read back).
inline void write_g2o(std::ostream& out, const PoseGraphFile& g, const std::vector<lie::SE3d>& poses) {
  RAYSLAM_CHECK(poses.size() == g.poses.size(), "write_g2o: " << poses.size() << " poses for " << g.poses.size()
                                                             << " vertices");
  for (std::size_t i = 0; i < poses.size(); ++i)
    RAYSLAM_CHECK(poses[i].translation().allFinite() && poses[i].quaternion().coeffs().allFinite(),
                  "write_g2o: pose of vertex " << g.ids[i] << " is not finite");
  out << std::setprecision(17);
  for (size_t i = 0; i < poses.size(); ++i) {
    const auto t = poses[i].translation();
    const auto q = poses[i].quaternion();
    out << "VERTEX_SE3:QUAT " << g.ids[i] << ' ' << t.x() << ' ' << t.y() << ' ' << t.z() << ' ' << q.x() << ' '
        << q.y() << ' ' << q.z() << ' ' << q.w() << '\n';
  }
  for (const auto& e : g.edges) {
    const auto t = e.Z.translation();
    const auto q = e.Z.quaternion();
    out << "EDGE_SE3:QUAT " << g.ids[e.a] << ' ' << g.ids[e.b] << ' ' << t.x() << ' ' << t.y() << ' ' << t.z() << ' '
        << q.x() << ' ' << q.y() << ' ' << q.z() << ' ' << q.w();
    for (int i = 0; i < 6; ++i)
      for (int j = i; j < 6; ++j) out << ' ' << e.information(i, j);
    out << '\n';
  }
}

/// Writes a g2o file atomically (complete or untouched; write errors are an Error naming the file).
inline void write_g2o(const std::string& path, const PoseGraphFile& g, const std::vector<lie::SE3d>& poses) {
  write_file_atomically(path, [&](std::ostream& out) { write_g2o(out, g, poses); });
}

/// The pose graph of a parsed file: information matrices repaired where needed (graph::sqrt_information) and
/// SE-Sync's isotropic weights computed.
inline graph::PoseGraph to_pose_graph(const PoseGraphFile& f) {
  graph::PoseGraph g;
  g.initial = f.poses;
  for (const auto& e : f.edges) {
    graph::PoseEdge pe;
    pe.a = e.a;
    pe.b = e.b;
    pe.Z = e.Z;
    // The costs reported (χ², SE-Sync) use the information the solver optimises: the repaired one.
    pe.sqrt_information = graph::sqrt_information(e.information, &pe.information, &pe.repaired);
    g.num_repaired += pe.repaired;
    graph::set_isotropic_weights(pe);
    g.edges.push_back(pe);
  }
  return g;
}

}  // namespace io

namespace graph {
/// Deprecated name of io::to_pose_graph.
[[deprecated("use rayslam::io::to_pose_graph")]] inline PoseGraph from_file(const io::PoseGraphFile& f) {
  return io::to_pose_graph(f);
}
}  // namespace graph
}  // namespace rayslam
