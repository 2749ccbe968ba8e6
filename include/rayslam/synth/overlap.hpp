#pragma once
/// \file overlap.hpp
/// Ground-truth view overlap on a synthetic scene, to judge a run's losses: was a lost frame's view covered by a
/// keyframe the system already had, so that relocalisation could have succeeded?
///  * view_overlap: the fraction of view b's pixels (on a grid) that view a sees too (Predictor::true_match: in a's
///    image and not occluded there); mutual_view_overlap: the smaller of both directions;
///  * relocalization_delays: for each run of lost frames, the first frame whose view and an earlier keyframe's
///    overlap by at least `min_overlap` both ways, and how many frames later the system had a pose again.
#include <algorithm>
#include <cstddef>
#include <map>
#include <memory>
#include <vector>

#include "rayslam/synth/predictor.hpp"

namespace rayslam {
namespace synth {

/// Fraction of view b's pixels, every `step`-th column and row, that view a also images (in view, not occluded).
inline double view_overlap(const Predictor& P, const lie::SE3d& T_WCa, const Render& ra, const Render& rb,
                           int step = 4) {
  RAYSLAM_CHECK(step >= 1, "view_overlap: step " << step << " must be positive");
  int seen = 0, total = 0;
  for (int v = 0; v < rb.height; v += step)
    for (int u = 0; u < rb.width; u += step) {
      const int n = u + rb.width * v;
      Vec2 uv;
      ++total;
      seen += P.true_match(T_WCa, ra, rb, n, &uv);
    }
  return total ? double(seen) / total : 0.0;
}

/// The overlap both ways: min(view_overlap(a → b), view_overlap(b → a)). Tracking matches the keyframe's pixels into
/// the frame, so a frame can be tracked against a keyframe only when enough of the keyframe's view is in it, not
/// only the frame's view in the keyframe: 300 m down a straight road a frame sees 47 % of its pixels in the first
/// keyframe's view, the distant end of that road, which is 0.5 % of the keyframe (KITTI 00 at stride 20).
inline double mutual_view_overlap(const Predictor& P, const lie::SE3d& T_WCa, const Render& ra, const lie::SE3d& T_WCb,
                                  const Render& rb, int step = 4) {
  return std::min(view_overlap(P, T_WCa, ra, rb, step), view_overlap(P, T_WCb, rb, ra, step));
}

/// One run of lost frames [first, end): `end` is the frame that had a pose again (the number of frames when the run
/// never ended). `overlapping` is the first frame of the run (or after it, up to `end`) whose view and a keyframe's
/// made before `first` overlap by at least the threshold both ways (mutual_view_overlap; −1: none did),
/// `delay` = end − overlapping.
struct LostRun {
  int first = 0, end = 0, overlapping = -1, delay = 0;
  double best_overlap = 0;  ///< the largest mutual overlap of any frame of the run with such a keyframe
};

/// The lost runs of a run: `has_pose[f]` for every frame, `poses[f]` the frames' true poses and `keyframe_frames`
/// the frames the keyframes were made from, in order. Each lost frame is compared with the `nearest` earlier
/// keyframes closest to it in position (renders cached).
inline std::vector<LostRun> relocalization_delays(const Predictor& P, const std::vector<lie::SE3d>& poses,
                                                  const std::vector<bool>& has_pose,
                                                  const std::vector<int>& keyframe_frames, double min_overlap,
                                                  int nearest = 6) {
  RAYSLAM_CHECK(has_pose.size() == poses.size(), "relocalization_delays: " << has_pose.size() << " flags for "
                                                                            << poses.size() << " poses");
  std::map<int, std::shared_ptr<const Render>> renders;
  auto render = [&](int f) {
    auto& r = renders[f];
    if (!r) r = std::make_shared<const Render>(P.render(poses[std::size_t(f)]));
    return r;
  };
  std::vector<LostRun> runs;
  const int n = int(poses.size());
  for (int f = 0; f < n; ++f) {
    if (has_pose[std::size_t(f)] || (f > 0 && !has_pose[std::size_t(f - 1)])) continue;
    renders.clear();  // the keyframes compared with one run are the ones near it
    LostRun run;
    run.first = f;
    run.end = f;
    while (run.end < n && !has_pose[std::size_t(run.end)]) ++run.end;
    std::vector<int> before;
    for (int k : keyframe_frames)
      if (k < f) before.push_back(k);
    for (int g = f; g < run.end && run.overlapping < 0; ++g) {
      std::vector<int> cand = before;
      const Vec3 c = poses[std::size_t(g)].translation();
      const auto dist = [&](int k) { return (poses[std::size_t(k)].translation() - c).squaredNorm(); };
      std::sort(cand.begin(), cand.end(), [&](int a, int b) { return dist(a) < dist(b); });
      if (int(cand.size()) > nearest) cand.resize(std::size_t(nearest));
      const auto rg = render(g);
      for (int k : cand) {
        const double o = mutual_view_overlap(P, poses[std::size_t(k)], *render(k), poses[std::size_t(g)], *rg);
        run.best_overlap = std::max(run.best_overlap, o);
        if (o >= min_overlap && run.overlapping < 0) run.overlapping = g;
      }
    }
    run.delay = run.overlapping >= 0 ? run.end - run.overlapping : 0;
    runs.push_back(run);
  }
  return runs;
}

}  // namespace synth
}  // namespace rayslam
