// Synthetic landmark scenes: points on the scene's surfaces, their observations in a mono or stereo rig along a real
// trajectory — exact projections without noise, visibility (in the image, in front, unoccluded), the outlier share,
// the stereo geometry, and PnP recovering every frame's pose from them.
#include <doctest/doctest.h>

#include <cmath>
#include <string>
#include <vector>

#include "rayslam/camera/camera.hpp"
#include "rayslam/core/error.hpp"
#include "rayslam/geometry/absolute_pose.hpp"
#include "rayslam/io/trajectory.hpp"
#include "rayslam/synth/landmarks.hpp"

using namespace rayslam;

namespace {

/// Every 20th pose of TUM fr1_xyz (a circle when the shared data is absent).
std::vector<lie::SE3d> trajectory() {
  std::vector<lie::SE3d> T;
  try {
    const auto traj = io::read_trajectory(std::string(RAYSLAM_SOURCE_DIR) +
                                              "/../shared/data/trajectories/tum_rgbd/fr1_xyz_groundtruth.txt",
                                          io::TrajectoryReadOptions{});
    for (std::size_t i = 0; i < traj.size() && T.size() < 30; i += 20) T.push_back(traj[i].T_WC);
  } catch (const Error&) {
    for (int i = 0; i < 30; ++i)
      T.push_back(lie::SE3d(lie::SO3d::exp(Eigen::Vector3d(0, 0.05 * i, 0)), Eigen::Vector3d(0.3 * std::sin(0.05 * i), 0, 0)));
  }
  return T;
}

std::vector<Eigen::Vector3d> centres(const std::vector<lie::SE3d>& T) {
  std::vector<Eigen::Vector3d> c;
  for (const auto& t : T) c.push_back(t.translation());
  return c;
}

}  // namespace

TEST_CASE("landmarks: noise-free observations are exact projections of visible, unoccluded points") {
  const auto T_WB = trajectory();
  const synth::Scene scene = synth::Scene::around(centres(T_WB), 3);
  const auto cam = camera::RadialTangential<double>::make(458, 457, 367, 248, -0.28, 0.07, 2e-4, 2e-5, 0.0, 752, 480);
  const auto rig = synth::stereo_rig(cam, 0.11);
  const synth::Landmarks lm = synth::sample_landmarks(scene, T_WB, rig, 800, 5);
  REQUIRE(lm.points.size() == 800);
  synth::ObservationParams op;
  const auto obs = synth::observe(scene, lm, T_WB, rig, op);
  REQUIRE(obs.size() > 800);
  std::vector<int> seen(lm.points.size(), 0);
  int bad = 0, stereo_pairs = 0, bad_stereo = 0;
  for (std::size_t k = 0; k < obs.size(); ++k) {
    const auto& o = obs[k];
    seen[std::size_t(o.landmark)] = 1;
    const lie::SE3d T_WC = T_WB[std::size_t(o.frame)] * rig[std::size_t(o.camera)].T_BC;
    const Eigen::Vector3d P = T_WC.inverse().act(lm.points[std::size_t(o.landmark)]);
    const Eigen::Vector3d ray = lm.points[std::size_t(o.landmark)] - T_WC.translation();
    synth::Hit hit;
    const bool unoccluded = scene.cast(T_WC.translation(), ray.normalized(), &hit) && hit.t > ray.norm() * (1 - 1e-6);
    bad += o.outlier || (o.uv - cam.project(P)).norm() > 1e-9 || !cam.in_image(o.uv) || !(P.z() > 0) || !unoccluded;
    // The right camera of a pair sees the same landmark with a positive disparity (rectified in body axes).
    if (o.camera == 1 && k > 0) {
      for (std::size_t j = k; j-- > 0 && obs[j].frame == o.frame;)
        if (obs[j].camera == 0 && obs[j].landmark == o.landmark) {
          ++stereo_pairs;
          const Eigen::Vector3d PL = T_WB[std::size_t(o.frame)].inverse().act(lm.points[std::size_t(o.landmark)]);
          bad_stereo += std::abs((PL - P).x() - 0.11) > 1e-12 || std::abs((PL - P).y()) > 1e-12;
          break;
        }
    }
  }
  CHECK(bad == 0);
  CHECK(stereo_pairs > 100);
  CHECK(bad_stereo == 0);
  int never = 0;
  for (int s : seen) never += !s;
  CHECK(never == 0);  // each landmark was sampled from a view that sees it
}

TEST_CASE("landmarks: the outlier share and the noise are as asked, PnP recovers every frame from them") {
  const auto T_WB = trajectory();
  const synth::Scene scene = synth::Scene::around(centres(T_WB), 4);
  const auto cam = camera::Pinhole<double>::make(525, 525, 319.5, 239.5, 640, 480);
  const std::vector<synth::RigCamera<camera::Pinhole<double>>> rig{{cam, lie::SE3d()}};
  const synth::Landmarks lm = synth::sample_landmarks(scene, T_WB, rig, 1500, 6);
  synth::ObservationParams op;
  op.noise_px = 0.5;
  op.outlier_fraction = 0.3;
  op.seed = 9;
  const auto obs = synth::observe(scene, lm, T_WB, rig, op);
  double n_out = 0, sq = 0, n_in = 0;
  for (const auto& o : obs) {
    n_out += o.outlier;
    if (!o.outlier) sq += (o.uv - o.uv_true).squaredNorm(), ++n_in;
  }
  const double share = n_out / double(obs.size());
  CHECK(std::abs(share - 0.3) < 4 * std::sqrt(0.3 * 0.7 / double(obs.size())));
  CHECK(std::sqrt(sq / (2 * n_in)) == doctest::Approx(0.5).epsilon(0.05));
  // PnP per frame: every pose within 0.2° and 1 cm, and the flagged outliers rejected.
  std::vector<std::vector<Eigen::Vector3d>> X(T_WB.size());
  std::vector<std::vector<Eigen::Vector2d>> uv(T_WB.size());
  for (const auto& o : obs) X[std::size_t(o.frame)].push_back(lm.points[std::size_t(o.landmark)]), uv[std::size_t(o.frame)].push_back(o.uv);
  int failed = 0;
  for (std::size_t f = 0; f < T_WB.size(); ++f) {
    geometry::AbsolutePoseParams prm;
    prm.ransac.threshold = 2.0;
    const geometry::AbsolutePose r = geometry::estimate_pose(cam, uv[f], X[f], prm);
    const lie::SE3d T_CW = T_WB[f].inverse();
    const double rot = (r.T_CW.so3().inverse() * T_CW.so3()).log().norm() * 180 / M_PI;
    const double pos = (r.T_CW.inverse().translation() - T_WB[f].translation()).norm();
    failed += r.status != Status::ok || rot > 0.2 || pos > 0.01;
  }
  CHECK(failed == 0);
}

TEST_CASE("landmarks: bad arguments are errors") {
  const auto T_WB = trajectory();
  const synth::Scene scene = synth::Scene::around(centres(T_WB), 4);
  const auto cam = camera::Pinhole<double>::make(525, 525, 319.5, 239.5, 640, 480);
  const std::vector<synth::RigCamera<camera::Pinhole<double>>> rig{{cam, lie::SE3d()}};
  CHECK_THROWS_AS(synth::sample_landmarks(scene, T_WB, rig, -1, 1), Error);
  CHECK_THROWS_AS(synth::sample_landmarks(scene, {}, rig, 10, 1), Error);
  const synth::Landmarks lm = synth::sample_landmarks(scene, T_WB, rig, 10, 1);
  synth::ObservationParams op;
  op.outlier_fraction = 1.5;
  CHECK_THROWS_AS(synth::observe(scene, lm, T_WB, rig, op), Error);
  op.outlier_fraction = 0;
  op.noise_px = std::nan("");
  CHECK_THROWS_AS(synth::observe(scene, lm, T_WB, rig, op), Error);
}
