#pragma once
/// \file svg_plot.hpp
/// A self-contained SVG figure of a trajectory evaluation: the top view (the two ground-truth axes of largest extent)
/// of the ground truth, the aligned estimate and its keyframes, and below it the position error over time.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "rayslam/core/error.hpp"
#include "rayslam/io/atomic_file.hpp"

namespace rayslam {
namespace io {

struct TrajectoryPlot {
  std::string title;
  std::vector<Eigen::Vector3d> gt, est;   ///< associated pairs (est already aligned)
  std::vector<double> time, error;        ///< per pair
  std::vector<Eigen::Vector3d> keyframes; ///< aligned keyframe positions (optional)
};

/// `s` with XML's five special characters escaped (titles carry file names).
inline std::string xml_escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '&': out += "&amp;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&apos;"; break;
      default: out += c;
    }
  }
  return out;
}

inline void write_trajectory_svg(const std::string& path, const TrajectoryPlot& p) {
  RAYSLAM_CHECK(p.gt.size() == p.est.size() && p.time.size() == p.error.size(),
                "write_trajectory_svg: mismatched series");
  AtomicFile file(path);
  std::ostream& f = file.stream();
  const double W = 720, Htop = 520, Hbot = 220, M = 50;
  // Axes of largest ground-truth extent.
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e300), hi = Eigen::Vector3d::Constant(-1e300);
  for (const auto* s : {&p.gt, &p.est, &p.keyframes})
    for (const auto& x : *s)
      if (x.allFinite()) {
        lo = lo.cwiseMin(x);
        hi = hi.cwiseMax(x);
      }
  if (!(hi.x() >= lo.x())) {
    lo.setZero();
    hi.setOnes();
  }
  const Eigen::Vector3d ext = hi - lo;
  int a = 0, b = 1;
  if (ext[2] > ext[a] || ext[2] > ext[b]) (ext[a] < ext[b] ? a : b) = 2;
  if (a > b) std::swap(a, b);
  const double span = std::max({ext[a], ext[b], 1e-9});
  auto X = [&](const Eigen::Vector3d& v) { return M + (v[a] - lo[a]) / span * (W - 2 * M); };
  auto Y = [&](const Eigen::Vector3d& v) { return Htop - M - (v[b] - lo[b]) / span * (Htop - 2 * M); };
  const char* axis = "xyz";
  char buf[256];
  f << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << W << "\" height=\"" << Htop + Hbot
    << "\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  f << "<text x=\"" << M << "\" y=\"24\" font-size=\"15\">" << xml_escape(p.title) << "</text>\n";
  std::snprintf(buf, sizeof buf, "<text x=\"%g\" y=\"%g\">top view: %c (right) / %c (up), %.3g m across</text>\n", M,
                Htop - 14, axis[a], axis[b], span);
  f << buf;
  auto polyline = [&](const std::vector<Eigen::Vector3d>& s, const char* colour, double width) {
    f << "<polyline fill=\"none\" stroke=\"" << colour << "\" stroke-width=\"" << width << "\" points=\"";
    for (const auto& x : s)
      if (x.allFinite()) f << X(x) << ',' << Y(x) << ' ';
    f << "\"/>\n";
  };
  polyline(p.gt, "#444444", 2.0);
  polyline(p.est, "#d62728", 1.2);
  for (const auto& k : p.keyframes)
    if (k.allFinite()) f << "<circle cx=\"" << X(k) << "\" cy=\"" << Y(k) << "\" r=\"3\" fill=\"#1f77b4\"/>\n";
  f << "<text x=\"" << W - 250 << "\" y=\"44\" fill=\"#444444\">ground truth</text><text x=\"" << W - 250
    << "\" y=\"60\" fill=\"#d62728\">estimate (aligned)</text><text x=\"" << W - 250
    << "\" y=\"76\" fill=\"#1f77b4\">keyframes</text>\n";
  // Error over time.
  const double y0 = Htop + Hbot - 30, y1 = Htop + 20;
  double tmin = 0, tmax = 1, emax = 1e-12;
  if (!p.time.empty()) {
    tmin = *std::min_element(p.time.begin(), p.time.end());
    tmax = std::max(tmin + 1e-9, *std::max_element(p.time.begin(), p.time.end()));
  }
  for (double e : p.error)
    if (std::isfinite(e)) emax = std::max(emax, e);
  f << "<line x1=\"" << M << "\" y1=\"" << y0 << "\" x2=\"" << W - M << "\" y2=\"" << y0 << "\" stroke=\"black\"/>\n";
  f << "<polyline fill=\"none\" stroke=\"#d62728\" stroke-width=\"1.2\" points=\"";
  for (std::size_t k = 0; k < p.time.size(); ++k)
    if (std::isfinite(p.error[k]))
      f << M + (p.time[k] - tmin) / (tmax - tmin) * (W - 2 * M) << ',' << y0 - p.error[k] / emax * (y0 - y1) << ' ';
  f << "\"/>\n";
  std::snprintf(buf, sizeof buf, "<text x=\"%g\" y=\"%g\">position error over time (max %.3g m, %.3g s)</text>\n", M,
                y1 - 4, emax, tmax - tmin);
  f << buf << "</svg>\n";
  file.commit();
}

}  // namespace io
}  // namespace rayslam
