#pragma once
/// \file landmarks.hpp
/// Synthetic landmark scenes, the test bed for triangulation, PnP, two-view geometry and bundle adjustment: 3D
/// points on a Scene's surfaces (scene.hpp) and their 2D observations in each camera of a rig (mono, stereo or any
/// multi-camera with extrinsics T_BC) along a trajectory of body poses T_WB — with Gaussian pixel noise and a chosen
/// fraction of outliers (pixels drawn uniformly over the image). A landmark is observed where it projects into the
/// image, in front of the camera and unoccluded by the scene. Host-only, seeded, double precision.
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include <Eigen/Core>

#include "rayslam/camera/camera.hpp"
#include "rayslam/core/error.hpp"
#include "rayslam/lie/se3.hpp"
#include "rayslam/synth/scene.hpp"

namespace rayslam {
namespace synth {

/// One camera of a rig: its model and its pose in the body frame.
template <class Cam>
struct RigCamera {
  Cam camera;
  lie::SE3d T_BC;
};

/// A stereo pair along the body's x axis: the left camera at the body origin, the right one `baseline` metres to
/// its right, both looking along the body's z.
template <class Cam>
std::vector<RigCamera<Cam>> stereo_rig(const Cam& cam, double baseline) {
  return {{cam, lie::SE3d()}, {cam, lie::SE3d(lie::SO3d(), Vec3(baseline, 0, 0))}};
}

struct Landmarks {
  std::vector<Vec3> points;    ///< world frame
  std::vector<Vec3> normals;   ///< the surface normal at each
  std::vector<int> surface;    ///< Scene surface id (0: the room)
};

/// `count` landmarks on the scene's surfaces, each the hit of the ray through a uniformly drawn pixel of a randomly
/// chosen camera of the rig at a randomly chosen pose (so every landmark is seen at least once).
template <class Cam>
Landmarks sample_landmarks(const Scene& scene, const std::vector<lie::SE3d>& T_WB,
                           const std::vector<RigCamera<Cam>>& rig, int count, std::uint64_t seed) {
  static_assert(camera::is_image_camera_v<Cam>, "sample_landmarks: Cam must be an image camera (camera/camera.hpp)");
  RAYSLAM_CHECK(!T_WB.empty() && !rig.empty(), "sample_landmarks: no poses or no cameras");
  RAYSLAM_CHECK(count >= 0, "sample_landmarks: count " << count << " is negative");
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<std::size_t> pick_pose(0, T_WB.size() - 1), pick_cam(0, rig.size() - 1);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  Landmarks lm;
  for (long tries = 0; int(lm.points.size()) < count && tries < 100L * count + 1000; ++tries) {
    const RigCamera<Cam>& rc = rig[pick_cam(rng)];
    const lie::SE3d T_WC = T_WB[pick_pose(rng)] * rc.T_BC;
    const Vec2 uv(unit(rng) * (rc.camera.width - 1), unit(rng) * (rc.camera.height - 1));
    Status st = Status::ok;
    const Vec3 d_c = rc.camera.unproject(uv, &st);
    if (st != Status::ok || !d_c.allFinite()) continue;
    Hit hit;
    const Vec3 d = T_WC.so3().act(d_c);
    if (!scene.cast(T_WC.translation(), d, &hit)) continue;
    lm.points.push_back(T_WC.translation() + hit.t * d);
    lm.normals.push_back(hit.normal);
    lm.surface.push_back(hit.surface);
  }
  return lm;
}

struct Observation {
  int frame = 0, camera = 0, landmark = 0;
  Vec2 uv = Vec2::Zero();  ///< the observed pixel (noisy, or an outlier's random one)
  Vec2 uv_true = Vec2::Zero();
  bool outlier = false;
};

struct ObservationParams {
  double noise_px = 0.0;          ///< σ of the Gaussian pixel noise
  double outlier_fraction = 0.0;  ///< share of observations replaced by a uniform random pixel
  double border = 0.0;            ///< px kept clear at the image edge
  bool occlusion = true;          ///< hide landmarks the scene occludes
  std::uint64_t seed = 1;
};

/// Every visible (frame, camera, landmark) observation, ordered by frame, then camera, then landmark.
template <class Cam>
std::vector<Observation> observe(const Scene& scene, const Landmarks& lm, const std::vector<lie::SE3d>& T_WB,
                                 const std::vector<RigCamera<Cam>>& rig, const ObservationParams& prm) {
  static_assert(camera::is_image_camera_v<Cam>, "observe: Cam must be an image camera (camera/camera.hpp)");
  RAYSLAM_CHECK(prm.noise_px >= 0 && std::isfinite(prm.noise_px), "observe: noise " << prm.noise_px << " px");
  RAYSLAM_CHECK(prm.outlier_fraction >= 0 && prm.outlier_fraction <= 1,
                "observe: outlier fraction " << prm.outlier_fraction << " outside [0, 1]");
  std::mt19937_64 rng(prm.seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<Observation> obs;
  for (std::size_t f = 0; f < T_WB.size(); ++f)
    for (std::size_t c = 0; c < rig.size(); ++c) {
      const Cam& cam = rig[c].camera;
      const lie::SE3d T_WC = T_WB[f] * rig[c].T_BC;
      const lie::SE3d T_CW = T_WC.inverse();
      for (std::size_t k = 0; k < lm.points.size(); ++k) {
        const Vec3 P = T_CW.act(lm.points[k]);
        if (!cam.valid_point(P)) continue;
        const Vec2 uv = cam.project(P);
        if (!uv.allFinite() || !cam.in_image(uv, prm.border)) continue;
        if (prm.occlusion) {
          const Vec3 ray = lm.points[k] - T_WC.translation();
          const double dist = ray.norm();
          Hit hit;
          if (scene.cast(T_WC.translation(), ray / dist, &hit) && hit.t < dist * (1 - 1e-7)) continue;
        }
        Observation o;
        o.frame = int(f), o.camera = int(c), o.landmark = int(k);
        o.uv_true = uv;
        o.outlier = unit(rng) < prm.outlier_fraction;
        o.uv = o.outlier ? Vec2(unit(rng) * (cam.width - 1), unit(rng) * (cam.height - 1))
                         : Vec2(uv + prm.noise_px * Vec2(noise(rng), noise(rng)));
        obs.push_back(o);
      }
    }
  return obs;
}

}  // namespace synth
}  // namespace rayslam
