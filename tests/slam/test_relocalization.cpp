// Relocalisation on real trajectories (../shared/data, skipped when absent): a loss forced in the middle of the run
// (the network sees nothing for a few frames) must end in a relocalisation that puts every later frame back within
// 1 % of the path; the reasons System gives for its frames; the candidates relocalisation reports.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "rayslam/eval/trajectory_error.hpp"
#include "rayslam/io/trajectory.hpp"
#include "rayslam/residual/models.hpp"
#include "rayslam/slam/system.hpp"
#include "rayslam/synth/network.hpp"

using namespace rayslam;
using lie::SE3d;

namespace {

constexpr int W = 128, H = 96;

std::string data(const std::string& rel) { return std::string(RAYSLAM_SOURCE_DIR) + "/../shared/data/" + rel; }

/// Every `stride`-th pose of a real trajectory, at most n of them; empty when the file is absent.
std::vector<io::StampedPose> real_trajectory(const std::string& rel, int stride, int n) {
  if (!std::ifstream(data(rel)).good()) return {};
  io::TrajectoryReadOptions ro;
  ro.order = io::TimestampOrder::sort_and_dedupe;
  const auto all = io::read_trajectory(data(rel), ro);
  std::vector<io::StampedPose> v;
  for (std::size_t i = 0; i < all.size() && int(v.size()) < n; i += std::size_t(stride)) v.push_back(all[i]);
  return v;
}

/// The network, blind for frames [blind_from, blind_to): every pixel of a prediction that involves such a frame
/// images nothing (NaN, C = Q = 0), as a covered lens or a black frame would give.
struct BlindNetwork {
  synth::Network& net;
  int blind_from, blind_to;

  bool blind(int f) const { return f >= blind_from && f < blind_to; }
  static void blank(ImagePrediction& p) {
    std::fill(p.X.begin(), p.X.end(), std::numeric_limits<float>::quiet_NaN());
    std::fill(p.C.begin(), p.C.end(), 0.f);
    std::fill(p.Q.begin(), p.Q.end(), 0.f);
  }
  ImagePrediction mono(int f) {
    ImagePrediction p = net.mono(f);
    if (blind(f)) blank(p);
    return p;
  }
  PairPrediction pair(int i, int j) {
    PairPrediction p = net.pair(i, j);
    if (blind(i) || blind(j)) blank(p.ii), blank(p.ji);
    return p;
  }
};

/// The configuration of rayslam-demo (the reference's, with the three documented departures unless `reference`).
slam::SystemConfig config(bool reference) {
  slam::SystemConfig cfg;
  cfg.width = W;
  cfg.height = H;
  if (!reference) slam::use_tracking_departures(cfg);
  return cfg;
}

struct Run {
  std::vector<slam::FrameResult> results;
  std::vector<slam::FramePose> poses;
};

Run run_blind(const std::vector<io::StampedPose>& gt, int blind_from, int blind_to, const slam::SystemConfig& cfg) {
  std::vector<Eigen::Vector3d> c;
  std::vector<SE3d> poses;
  for (const auto& p : gt) c.push_back(p.T_WC.translation()), poses.push_back(p.T_WC);
  const synth::Predictor P(synth::Scene::around(c, 1, 2.0), synth::ImagingModel::pinhole(W, H, 0.8 * W),
                           synth::NoiseModel::standard(), 1);
  synth::Network net(P, poses);
  BlindNetwork blind{net, blind_from, blind_to};
  slam::System<BlindNetwork, residual::RayDistance<double>> sys(blind, cfg);
  Run r;
  for (std::size_t f = 0; f < gt.size(); ++f) r.results.push_back(sys.process(int(f), gt[f].timestamp));
  r.poses = sys.frame_poses();
  return r;
}

double path_length(const std::vector<io::StampedPose>& gt) {
  double s = 0;
  for (std::size_t f = 1; f < gt.size(); ++f) s += (gt[f].T_WC.translation() - gt[f - 1].T_WC.translation()).norm();
  return s;
}

/// The forced loss: frames [from, to) blind; every frame before is tracked, the first blind frame is lost for want of
/// matches, the first seeing frame relocalises (or one at most `delay` frames later), and every frame from it on has
/// a pose within 1 % of the path of its ground truth under the Sim(3) alignment of all tracked frames.
void check_forced_loss(const std::string& rel, int stride, int n, int from, int to, bool reference, int delay = 0) {
  const auto gt = real_trajectory(rel, stride, n);
  if (gt.empty()) {
    MESSAGE(data(rel) << " not present: skipped");
    return;
  }
  const std::string what = rel + " at stride " + std::to_string(stride) +
                           (reference ? ", reference configuration" : ", demo configuration");
  INFO(what);
  const Run run = run_blind(gt, from, to, config(reference));
  for (int f = 0; f < from; ++f) REQUIRE(run.results[std::size_t(f)].outcome != slam::FrameOutcome::lost);
  const slam::FrameResult& first = run.results[std::size_t(from)];
  CHECK(first.outcome == slam::FrameOutcome::lost);
  CHECK(first.reason == slam::FrameReason::low_match_frac);
  for (int f = from + 1; f < to; ++f) {
    const slam::FrameResult& r = run.results[std::size_t(f)];
    CHECK(r.outcome == slam::FrameOutcome::lost);
    CHECK((r.reason == slam::FrameReason::no_candidates || r.reason == slam::FrameReason::candidates_rejected));
  }
  // The first seeing frame relocalises (the reference's retrieval may take up to `delay` more frames).
  int back_at = to;
  while (back_at < to + delay && back_at + 1 < int(gt.size()) &&
         run.results[std::size_t(back_at)].outcome == slam::FrameOutcome::lost)
    ++back_at;
  INFO("relocalised at frame " << back_at << ", the view returned at frame " << to);
  const slam::FrameResult& back = run.results[std::size_t(back_at)];
  CHECK(back.outcome == slam::FrameOutcome::relocalized);
  CHECK(back.reason == slam::FrameReason::relocalized);
  REQUIRE(!back.reloc.empty());
  CHECK(std::any_of(back.reloc.begin(), back.reloc.end(),
                    [](const slam::RelocAttempt& a) { return a.verdict == slam::RelocVerdict::accepted; }));
  std::vector<io::StampedPose> est;
  for (const auto& p : run.poses)
    if (p.keyframe >= 0) est.push_back({p.timestamp, SE3d(p.T_WC.so3(), p.T_WC.translation())});
  for (std::size_t f = std::size_t(back_at); f < gt.size(); ++f) CHECK(run.poses[f].keyframe >= 0);
  REQUIRE(int(est.size()) == int(gt.size()) - (back_at - from));
  const auto ate = eval::trajectory_ate(gt, est, eval::Alignment::sim3);
  const double tol = 0.01 * path_length(gt);
  double worst = 0;
  int worst_frame = -1;
  for (std::size_t k = 0; k < ate.association.size(); ++k) {
    const int f = ate.association[k].first;
    if (f >= back_at && ate.errors[k] > worst) worst = ate.errors[k], worst_frame = f;
  }
  INFO("worst error after relocalisation " << worst << " m at frame " << worst_frame << ", 1 % of the path "
                                           << tol << " m; ATE " << ate.error.rmse);
  CHECK(worst < tol);
}

}  // namespace

TEST_CASE("forced loss in the middle of TUM fr1_xyz: relocalisation brings every later frame back within 1 % of "
          "the path") {
  check_forced_loss("trajectories/tum_rgbd/fr1_xyz_groundtruth.txt", 10, 90, 45, 49, false);
}

TEST_CASE("forced loss in the middle of TUM fr1_xyz, reference configuration: retrieval alone relocalises within 10 "
          "frames") {
  check_forced_loss("trajectories/tum_rgbd/fr1_xyz_groundtruth.txt", 10, 90, 45, 49, true, 10);
}

TEST_CASE("forced loss in the middle of EuRoC V1_01: relocalisation brings every later frame back within 1 % of the "
          "path") {
  check_forced_loss("trajectories/euroc/droid_slam_20hz/V1_01_easy.txt", 10, 100, 50, 54, false);
}

TEST_CASE("System's frame reasons: a keyframe names the fraction that fell, a loss its cause") {
  const auto gt = real_trajectory("trajectories/tum_rgbd/fr1_xyz_groundtruth.txt", 10, 60);
  if (gt.empty()) {
    MESSAGE("fr1_xyz not present: skipped");
    return;
  }
  const Run run = run_blind(gt, 40, 42, config(false));
  CHECK(run.results[0].outcome == slam::FrameOutcome::initialized);
  CHECK(run.results[0].reason == slam::FrameReason::none);
  const double threshold = config(false).keyframe_threshold;
  for (const auto& r : run.results) {
    if (r.outcome == slam::FrameOutcome::tracked) CHECK(r.reason == slam::FrameReason::none);
    if (r.outcome == slam::FrameOutcome::new_keyframe) {
      if (r.reason == slam::FrameReason::low_kf_match_frac) CHECK(r.tracking.kf_match_frac < threshold);
      else CHECK((r.reason == slam::FrameReason::low_unique_frac && r.tracking.unique_frac < threshold &&
                  r.tracking.kf_match_frac >= threshold));
    }
  }
  // While blind, the retrieval finds nothing for an empty view; the last keyframe is tried and rejected.
  const auto& blind = run.results[41];
  REQUIRE(blind.outcome == slam::FrameOutcome::lost);
  REQUIRE(!blind.reloc.empty());
  const auto& last = blind.reloc.back();
  CHECK_FALSE(last.retrieved);
  CHECK(last.tracked);
  CHECK(last.verdict != slam::RelocVerdict::accepted);
  CHECK(last.frac_kf == 0.0);
  CHECK(last.frac_frame == 0.0);
}
