#pragma once
/// \file trajectory_error.hpp
/// The TUM RGB-D benchmark's trajectory errors (cuvslam_and_eval.md, "TUM ATE/RPE protocol"):
///  * associate(): TUM's associate.py — candidate pairs (ground truth a, estimate b) with |t_a − (t_b + offset)| <
///    max_dt, taken greedily by increasing time difference so that every stamp is used at most once; returned in
///    ground-truth order;
///  * ate(): the absolute trajectory error on the associated positions after a Sim(3) (Umeyama, the usual choice
///    for monocular), SE(3) (Horn) or no alignment: RMSE, mean, median, max of ‖g_k − A·e_k‖ and the scale of A;
///  * rpe(): the relative pose error over associated pairs (k, k + delta): E = (G_k⁻¹G_{k+δ})⁻¹ · (Ê_k⁻¹Ê_{k+δ}),
///    where Ê is the estimate with the ATE alignment's scale applied to its translations (Sim(3) mode; scale 1
///    otherwise); translational (m) and rotational (rad) statistics.
#include <algorithm>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/eval/align.hpp"
#include "rayslam/data/stamped_pose.hpp"

namespace rayslam {
namespace eval {

enum class Alignment { sim3, se3, none };
inline Alignment alignment_from_string(const std::string& s) {
  if (s == "sim3") return Alignment::sim3;
  if (s == "se3") return Alignment::se3;
  if (s == "none") return Alignment::none;
  throw Error("alignment must be sim3, se3 or none, got '" + s + "'");
}

/// Index pairs (ground truth, estimate).
inline std::vector<std::pair<int, int>> associate(const std::vector<rayslam::StampedPose>& gt,
                                                  const std::vector<rayslam::StampedPose>& est, double max_dt = 0.02,
                                                  double offset = 0.0) {
  RAYSLAM_CHECK(max_dt >= 0 && std::isfinite(max_dt) && std::isfinite(offset), "associate: invalid max_dt or offset");
  struct Cand {
    double d;
    int a, b;
  };
  std::vector<Cand> c;
  // Both lists in time order for the window search (the inputs need not be sorted).
  std::vector<int> order_gt(gt.size());
  for (std::size_t i = 0; i < gt.size(); ++i) order_gt[i] = int(i);
  std::sort(order_gt.begin(), order_gt.end(), [&](int x, int y) { return gt[std::size_t(x)].timestamp < gt[std::size_t(y)].timestamp; });
  for (std::size_t b = 0; b < est.size(); ++b) {
    const double t = est[b].timestamp + offset;
    auto lo = std::lower_bound(order_gt.begin(), order_gt.end(), t - max_dt,
                               [&](int a, double v) { return gt[std::size_t(a)].timestamp < v; });
    for (auto it = lo; it != order_gt.end() && gt[std::size_t(*it)].timestamp <= t + max_dt; ++it) {
      const double d = std::abs(gt[std::size_t(*it)].timestamp - t);
      if (d < max_dt || (max_dt == 0 && d == 0)) c.push_back({d, *it, int(b)});
    }
  }
  std::stable_sort(c.begin(), c.end(), [](const Cand& x, const Cand& y) { return x.d < y.d; });
  std::vector<char> used_a(gt.size(), 0), used_b(est.size(), 0);
  std::vector<std::pair<int, int>> out;
  for (const Cand& k : c) {
    if (used_a[std::size_t(k.a)] || used_b[std::size_t(k.b)]) continue;
    used_a[std::size_t(k.a)] = used_b[std::size_t(k.b)] = 1;
    out.emplace_back(k.a, k.b);
  }
  std::sort(out.begin(), out.end(), [&](const std::pair<int, int>& x, const std::pair<int, int>& y) {
    return gt[std::size_t(x.first)].timestamp < gt[std::size_t(y.first)].timestamp;
  });
  return out;
}

struct ErrorStats {
  double rmse = 0, mean = 0, median = 0, max = 0;
};

inline ErrorStats error_stats(std::vector<double> e) {
  ErrorStats s;
  if (e.empty()) return s;
  double s2 = 0;
  for (double v : e) {
    s2 += v * v;
    s.mean += v;
    s.max = std::max(s.max, v);
  }
  s.rmse = std::sqrt(s2 / double(e.size()));
  s.mean /= double(e.size());
  std::sort(e.begin(), e.end());
  const std::size_t n = e.size();
  s.median = n % 2 ? e[n / 2] : 0.5 * (e[n / 2 - 1] + e[n / 2]);
  return s;
}

struct AteResult {
  int pairs = 0;
  ErrorStats error;
  double scale = 1;
  lie::Sim3d alignment;            ///< maps the estimate onto the ground truth
  std::vector<double> errors;      ///< per associated pair
  std::vector<std::pair<int, int>> association;
};

/// The ATE of est against gt; throws rayslam::Error when fewer than 3 pairs associate (alignment needs 3).
inline AteResult trajectory_ate(const std::vector<rayslam::StampedPose>& gt, const std::vector<rayslam::StampedPose>& est,
                                Alignment mode = Alignment::sim3, double max_dt = 0.02) {
  AteResult r;
  r.association = associate(gt, est, max_dt);
  RAYSLAM_CHECK(r.association.size() >= 3 || (mode == Alignment::none && !r.association.empty()),
                "ATE: only " << r.association.size() << " of " << est.size() << " estimated poses associate with the "
                             << gt.size() << " ground-truth poses within " << max_dt << " s");
  std::vector<Eigen::Vector3d> e, g;
  for (const auto& p : r.association) {
    g.push_back(gt[std::size_t(p.first)].T_WC.translation());
    e.push_back(est[std::size_t(p.second)].T_WC.translation());
  }
  if (mode != Alignment::none) r.alignment = align(e, g, mode == Alignment::sim3);
  r.scale = r.alignment.scale();
  for (std::size_t k = 0; k < e.size(); ++k) r.errors.push_back((r.alignment.act(e[k]) - g[k]).norm());
  r.error = error_stats(r.errors);
  r.pairs = int(e.size());
  return r;
}

struct RpeResult {
  int pairs = 0;
  ErrorStats translation;  ///< m
  ErrorStats rotation;     ///< rad
};

/// RPE over associated pairs delta apart (in associated poses); the scale from the ATE alignment in Sim(3) mode.
/// No pair delta apart is an Error (an empty RPE is not a perfect one).
inline RpeResult trajectory_rpe(const std::vector<rayslam::StampedPose>& gt, const std::vector<rayslam::StampedPose>& est,
                                int delta = 1, Alignment mode = Alignment::sim3, double max_dt = 0.02) {
  RAYSLAM_CHECK(delta >= 1, "RPE: delta must be at least 1, got " << delta);
  const auto assoc = associate(gt, est, max_dt);
  double scale = 1.0;
  if (mode == Alignment::sim3) scale = trajectory_ate(gt, est, mode, max_dt).scale;
  std::vector<double> et, er;
  for (std::size_t k = 0; k + std::size_t(delta) < assoc.size(); ++k) {
    const auto& a = assoc[k];
    const auto& b = assoc[k + std::size_t(delta)];
    const lie::SE3d G = gt[std::size_t(a.first)].T_WC.inverse() * gt[std::size_t(b.first)].T_WC;
    lie::SE3d E = est[std::size_t(a.second)].T_WC.inverse() * est[std::size_t(b.second)].T_WC;
    E = lie::SE3d(E.so3(), scale * E.translation());
    const lie::SE3d D = G.inverse() * E;
    et.push_back(D.translation().norm());
    er.push_back(D.so3().log().norm());
  }
  RAYSLAM_CHECK(!et.empty(), "RPE: no pose pair " << delta << " apart among the " << assoc.size()
                                                  << " associated poses (lower the delta)");
  RpeResult r;
  r.pairs = int(et.size());
  r.translation = error_stats(et);
  r.rotation = error_stats(er);
  return r;
}

}  // namespace eval
}  // namespace rayslam
