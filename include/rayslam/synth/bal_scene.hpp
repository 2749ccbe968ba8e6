#pragma once
/// \file bal_scene.hpp
/// Synthetic bundle-adjustment problems in BAL form (io/bal.hpp), at any size: a ring of cameras inside a furnished
/// room (scene.hpp) looking in across it (or out at the walls), landmarks on its surfaces (landmarks.hpp), every visible and unoccluded
/// observation with Gaussian pixel noise and a share of outliers, each landmark's track cut to a feature tracker's
/// length (2 to max_track views), then the start perturbed — poses, points and focal lengths. The truth is kept.
/// Host-only, seeded.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include <Eigen/Core>

#include "rayslam/ba/bal_bundle.hpp"
#include "rayslam/camera/radial_tangential.hpp"
#include "rayslam/core/error.hpp"
#include "rayslam/io/bal.hpp"
#include "rayslam/lie/se3.hpp"
#include "rayslam/synth/landmarks.hpp"
#include "rayslam/synth/scene.hpp"

namespace rayslam {
namespace synth {

struct BalSceneParams {
  int cameras = 50;
  int points = 2000;
  double ring_radius = 1.5;       ///< m; the room is sized to the ring
  bool outwards = false;          ///< cameras look out at the walls (short baselines), or in across the room
  double noise_px = 0.5;          ///< σ of the pixel noise
  double outlier_fraction = 0.0;  ///< share of observations replaced by a uniform random pixel
  int min_track = 2, max_track = 12;  ///< views kept per landmark (min_track … max_track, uniformly; fewer: dropped)
  /// Keep a run of consecutive views (a feature tracker's track along the ring, so each camera shares points with
  /// its neighbours only and the reduced camera system is banded) instead of a random subset of them.
  bool consecutive_tracks = false;
  double f = 500, k1 = -0.05, k2 = 0.005;
  int width = 640, height = 480;
  double pose_sigma = 0.01;   ///< start: rad and m on each pose
  double point_sigma = 0.03;  ///< start: m on each point
  double focal_sigma = 0.01;  ///< start: relative, on each focal length
  bool occlusion = true;
  std::uint64_t seed = 1;
};

struct BalScene {
  io::BalProblem truth;  ///< the true cameras and points, with the (noisy) observations
  io::BalProblem start;  ///< the same observations, cameras and points perturbed
};

inline BalScene make_bal_scene(const BalSceneParams& prm) {
  RAYSLAM_CHECK(prm.cameras >= 2 && prm.points >= 1, "make_bal_scene: " << prm.cameras << " cameras, " << prm.points
                                                                        << " points");
  RAYSLAM_CHECK(prm.min_track >= 2 && prm.max_track >= prm.min_track,
                "make_bal_scene: tracks of " << prm.min_track << " to " << prm.max_track << " views");
  RAYSLAM_CHECK(prm.f > 0 && prm.width > 1 && prm.height > 1, "make_bal_scene: focal length or image size");
  std::mt19937_64 rng(prm.seed);
  std::normal_distribution<double> g(0, 1);
  // The ring: positions on a circle with a gentle height wave, each camera looking along the radius (in or out) with
  // some yaw and pitch jitter.
  std::vector<lie::SE3d> T_WB;
  std::vector<Vec3> centres;
  for (int i = 0; i < prm.cameras; ++i) {
    const double a = 2 * M_PI * i / prm.cameras;
    const Vec3 c(prm.ring_radius * std::cos(a), 0.2 * std::sin(3 * a), prm.ring_radius * std::sin(a));
    const Vec3 z = prm.outwards ? Vec3(std::cos(a), 0, std::sin(a)) : Vec3(-std::cos(a), 0, -std::sin(a));
    const Vec3 y(0, 1, 0), x = y.cross(z);              // y down (the world's y), x completes a right-handed frame
    Eigen::Matrix3d R;
    R << x, y, z;
    const lie::SO3d jitter = lie::SO3d::exp(Vec3(0.05 * g(rng), 0.15 * g(rng), 0.02 * g(rng)));
    T_WB.push_back(lie::SE3d(lie::SO3d::from_matrix(R) * jitter, c));
    centres.push_back(c);
  }
  const Scene scene = Scene::around(centres, prm.seed, 2.0, 8, 6, 0.3);
  const auto cam = camera::RadialTangential<double>::make(prm.f, prm.f, 0.5 * (prm.width - 1), 0.5 * (prm.height - 1),
                                                          prm.k1, prm.k2, 0, 0, 0, prm.width, prm.height);
  const std::vector<RigCamera<camera::RadialTangential<double>>> rig = {{cam, lie::SE3d()}};
  const Landmarks lm = sample_landmarks(scene, T_WB, rig, prm.points, prm.seed + 1);
  ObservationParams op;
  op.noise_px = prm.noise_px, op.outlier_fraction = prm.outlier_fraction, op.occlusion = prm.occlusion;
  op.seed = prm.seed + 2;
  const std::vector<Observation> obs = observe(scene, lm, T_WB, rig, op);
  // Tracks: each landmark's views, cut to min_track … max_track of them (a random subset); landmarks seen fewer
  // times than min_track dropped.
  std::vector<std::vector<int>> views(lm.points.size());
  for (int k = 0; k < int(obs.size()); ++k) views[std::size_t(obs[std::size_t(k)].landmark)].push_back(k);
  BalScene s;
  std::vector<int> index(lm.points.size(), -1);
  for (std::size_t p = 0; p < views.size(); ++p) {
    auto& v = views[p];
    if (int(v.size()) < prm.min_track) {
      v.clear();
      continue;
    }
    const int keep =
        std::min<int>(int(v.size()), std::uniform_int_distribution<int>(prm.min_track, prm.max_track)(rng));
    if (prm.consecutive_tracks) {  // v is in frame order: a window of it, wrapping around the ring
      const int start = std::uniform_int_distribution<int>(0, int(v.size()) - 1)(rng);
      std::rotate(v.begin(), v.begin() + start, v.end());
    } else {
      std::shuffle(v.begin(), v.end(), rng);
    }
    v.resize(std::size_t(keep));
    std::sort(v.begin(), v.end());
    index[p] = int(s.truth.points.size());
    s.truth.points.push_back(lm.points[p]);
  }
  std::vector<int> kept;
  for (const auto& v : views) kept.insert(kept.end(), v.begin(), v.end());
  std::sort(kept.begin(), kept.end());  // by frame, then landmark, as observe() orders them
  for (int k : kept) {
    const Observation& o = obs[std::size_t(k)];
    io::BalObservation b;
    b.camera = o.frame, b.point = index[std::size_t(o.landmark)];
    b.uv = Eigen::Vector2d(o.uv.x() - cam.cx, -(o.uv.y() - cam.cy));
    s.truth.observations.push_back(b);
  }
  for (const auto& T : T_WB) s.truth.cameras.push_back(ba::bal_camera(T.inverse(), prm.f, prm.k1, prm.k2));
  // The start.
  s.start = s.truth;
  for (std::size_t i = 0; i < T_WB.size(); ++i) {
    Eigen::Matrix<double, 6, 1> d;
    for (int k = 0; k < 6; ++k) d[k] = prm.pose_sigma * g(rng);
    const lie::SE3d T = lie::SE3d::exp(d) * T_WB[i].inverse();
    s.start.cameras[i] = ba::bal_camera(T, prm.f * (1 + prm.focal_sigma * g(rng)), prm.k1, prm.k2);
  }
  for (auto& X : s.start.points) X += prm.point_sigma * Vec3(g(rng), g(rng), g(rng));
  return s;
}

}  // namespace synth
}  // namespace rayslam
