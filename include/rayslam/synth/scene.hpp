#pragma once
/// \file scene.hpp
/// Synthetic textured scenes for tests, examples and benchmarks: a closed room (seen from inside) with boxes and
/// spheres, ray-cast from a camera. Surfaces carry a procedural texture from which the descriptors are derived, so
/// the same surface point has the same descriptor in every view. Host-only, double precision.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include <Eigen/Core>

#include "rayslam/core/error.hpp"
#include "rayslam/core/image.hpp"
#include "rayslam/exec/policy.hpp"
#include "rayslam/lie/se3.hpp"
#include "rayslam/synth/sincos.hpp"

namespace rayslam {
namespace synth {

using Vec3 = Eigen::Vector3d;
using Vec2 = Eigen::Vector2d;

/// Pixel ↔ ray for generating images: a pinhole, or an equidistant fisheye (r = f·θ) to show that the uncalibrated
/// mode needs no pinhole. Pixel centres at integer coordinates.
struct ImagingModel {
  enum class Kind { pinhole, fisheye } kind = Kind::pinhole;
  double fx = 400, fy = 400, cx = 255.5, cy = 191.5;
  int width = 512, height = 384;
  double max_theta = 1.6;  ///< fisheye: largest angle from the axis that still images (rad)

  static ImagingModel pinhole(int w, int h, double f) { return {Kind::pinhole, f, f, (w - 1) / 2.0, (h - 1) / 2.0, w, h, 1.6}; }
  static ImagingModel fisheye(int w, int h, double f, double max_theta = 1.6) {
    return {Kind::fisheye, f, f, (w - 1) / 2.0, (h - 1) / 2.0, w, h, max_theta};
  }

  /// Unit ray of pixel (u, v) in the camera frame; false outside the fisheye's field of view.
  bool ray(double u, double v, Vec3* d) const {
    const double x = (u - cx) / fx, y = (v - cy) / fy;
    if (kind == Kind::pinhole) {
      *d = Vec3(x, y, 1.0).normalized();
      return true;
    }
    const double theta = std::sqrt(x * x + y * y);
    if (theta > max_theta) return false;
    const double s = theta > 1e-12 ? std::sin(theta) / theta : 1.0;
    *d = Vec3(x * s, y * s, std::cos(theta));
    return true;
  }
  /// Continuous pixel of a camera-frame point; false when it does not image.
  bool project(const Vec3& X, Vec2* uv) const {
    if (kind == Kind::pinhole) {
      if (X.z() <= 1e-9) return false;
      *uv = Vec2(fx * X.x() / X.z() + cx, fy * X.y() / X.z() + cy);
    } else {
      const double rho = std::hypot(X.x(), X.y());
      const double theta = std::atan2(rho, X.z());
      if (theta > max_theta) return false;
      const double k = rho > 1e-15 ? theta / rho : 1.0 / std::max(X.z(), 1e-300);
      *uv = Vec2(fx * k * X.x() + cx, fy * k * X.y() + cy);
    }
    return uv->x() > -0.5 && uv->y() > -0.5 && uv->x() < width - 0.5 && uv->y() < height - 0.5;
  }
};

struct Hit {
  double t = std::numeric_limits<double>::infinity();  ///< distance along the unit ray
  Vec3 normal = Vec3::Zero();                           ///< unit surface normal, facing the ray origin
  int surface = -1;                                     ///< 0 = room, then boxes, then spheres
};

struct Box {
  Vec3 lo, hi;
};
struct Sphere {
  Vec3 centre;
  double radius;
};

/// 24-dim descriptor field, unit norm by construction: [cos(f_k·p + φ_k), sin(f_k·p + φ_k)]/√12 for 12 frequency
/// vectors — 4 wavelength bands (8, 16, 30, 60 cm), each an orthonormal triad in a random orientation. Then
/// D(x)·D(y) = (1/12)·Σ cos(f_k·(x − y)): shift-invariant, exactly 1 at x = y and isotropic to second order, so
/// the best-scoring pixel is the one nearest the true point.
struct DescriptorField {
  static constexpr int dim = 24;
  Eigen::Matrix<double, 12, 3> freq;
  Eigen::Matrix<double, 12, 1> phase;

  /// `scale` multiplies the wavelengths (Scene::around: texture in proportion to the room).
  explicit DescriptorField(std::uint64_t seed = 7, double scale = 1.0) {
    RAYSLAM_CHECK(std::isfinite(scale) && scale > 0, "DescriptorField: scale " << scale << " must be positive");
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    const double wavelength[4] = {0.08, 0.16, 0.30, 0.60};
    for (int b = 0; b < 4; ++b) {
      const Eigen::Matrix3d R = lie::SO3d::sample_uniform(rng).matrix();
      for (int a = 0; a < 3; ++a) {
        freq.row(3 * b + a) = (2.0 * M_PI / (scale * wavelength[b])) * R.col(a).transpose();
        phase[3 * b + a] = 2.0 * M_PI * u(rng);
      }
    }
  }
  Eigen::Matrix<double, dim, 1> operator()(const Vec3& p) const {
    const Eigen::Matrix<double, 12, 1> a = freq * p + phase;
    Eigen::Matrix<double, dim, 1> d;
    sincos_fast<12>(a.data(), d.data() + 12, d.data());
    return d * (1.0 / std::sqrt(12.0));
  }
};

class Scene {
 public:
  Box room{Vec3(-3, -3, -3), Vec3(3, 3, 3)};
  std::vector<Box> boxes;
  std::vector<Sphere> spheres;
  DescriptorField descriptors{};

  /// Nearest hit of the ray o + t·d (d unit), t > 1e-9.
  bool cast(const Vec3& o, const Vec3& d, Hit* hit) const {
    Hit best;
    // The room, from inside: the exit point of the slab intersection.
    {
      double t_exit = std::numeric_limits<double>::infinity();
      int axis = -1;
      for (int a = 0; a < 3; ++a) {
        if (std::abs(d[a]) < 1e-15) continue;
        const double t = ((d[a] > 0 ? room.hi[a] : room.lo[a]) - o[a]) / d[a];
        if (t < t_exit) {
          t_exit = t;
          axis = a;
        }
      }
      if (axis >= 0 && t_exit > 1e-9) {
        best.t = t_exit;
        best.normal = Vec3::Zero();
        best.normal[axis] = d[axis] > 0 ? -1.0 : 1.0;
        best.surface = 0;
      }
    }
    for (size_t b = 0; b < boxes.size(); ++b) {
      double t0 = -std::numeric_limits<double>::infinity(), t1 = std::numeric_limits<double>::infinity();
      int axis = -1;
      bool miss = false;
      for (int a = 0; a < 3 && !miss; ++a) {
        if (std::abs(d[a]) < 1e-15) {
          miss = o[a] < boxes[b].lo[a] || o[a] > boxes[b].hi[a];
          continue;
        }
        double ta = (boxes[b].lo[a] - o[a]) / d[a], tb = (boxes[b].hi[a] - o[a]) / d[a];
        if (ta > tb) std::swap(ta, tb);
        if (ta > t0) {
          t0 = ta;
          axis = a;
        }
        t1 = std::min(t1, tb);
        miss = t0 > t1;
      }
      if (!miss && axis >= 0 && t0 > 1e-9 && t0 < best.t) {
        best.t = t0;
        best.normal = Vec3::Zero();
        best.normal[axis] = d[axis] > 0 ? -1.0 : 1.0;
        best.surface = 1 + int(b);
      }
    }
    for (size_t s = 0; s < spheres.size(); ++s) {
      const Vec3 oc = o - spheres[s].centre;
      const double bq = oc.dot(d), c = oc.squaredNorm() - spheres[s].radius * spheres[s].radius;
      const double disc = bq * bq - c;
      if (disc < 0) continue;
      const double t = -bq - std::sqrt(disc);
      if (t > 1e-9 && t < best.t) {
        best.t = t;
        best.normal = (oc + t * d).normalized();
        best.surface = 1 + int(boxes.size() + s);
      }
    }
    if (best.surface < 0) return false;
    *hit = best;
    return true;
  }

  /// A room enclosing the camera positions with `margin` metres to spare, furnished with random boxes and spheres
  /// that keep `clearance` metres from every camera position. A room larger than a few metres is furnished and
  /// textured in proportion: the texture wavelengths, the furniture sizes and the clearance are multiplied by
  /// feature_scale(room) (1 up to a 6 m room), so a hall or a street looks to the camera as a room does — the
  /// synthetic network stays scale-invariant, as MASt3R is (predictor.hpp).
  static double feature_scale(const Box& room) {
    const Vec3 e = (room.hi - room.lo).cwiseMax(1e-9);
    return std::max(1.0, std::cbrt(e.x() * e.y() * e.z()) / 6.0);
  }
  static Scene around(const std::vector<Vec3>& cameras, std::uint64_t seed, double margin = 2.0,
                      int n_boxes = 8, int n_spheres = 6, double clearance = 0.6) {
    RAYSLAM_CHECK(!cameras.empty(), "Scene::around: no camera positions");
    Scene sc;
    Vec3 lo = cameras[0], hi = cameras[0];
    for (const auto& c : cameras) {
      RAYSLAM_CHECK(c.allFinite(), "Scene::around: non-finite camera position");
      lo = lo.cwiseMin(c);
      hi = hi.cwiseMax(c);
    }
    sc.room = {lo - Vec3::Constant(margin), hi + Vec3::Constant(margin)};
    const double k = feature_scale(sc.room);
    clearance *= k;
    sc.descriptors = DescriptorField(seed ^ 0x9e3779b97f4a7c15ull, k);
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    auto clear_of_cameras = [&](const Vec3& c, double r) {
      for (const auto& p : cameras)
        if ((p - c).norm() < r + clearance) return false;
      return true;
    };
    const Vec3 ext = sc.room.hi - sc.room.lo;
    for (int tries = 0; int(sc.boxes.size()) < n_boxes && tries < 2000; ++tries) {
      const Vec3 half = k * Vec3(0.15 + 0.35 * u(rng), 0.15 + 0.35 * u(rng), 0.15 + 0.35 * u(rng));
      const Vec3 c = sc.room.lo + ext.cwiseProduct(Vec3(u(rng), u(rng), u(rng)));
      if (clear_of_cameras(c, half.norm())) sc.boxes.push_back({c - half, c + half});
    }
    for (int tries = 0; int(sc.spheres.size()) < n_spheres && tries < 2000; ++tries) {
      const double r = k * (0.15 + 0.35 * u(rng));
      const Vec3 c = sc.room.lo + ext.cwiseProduct(Vec3(u(rng), u(rng), u(rng)));
      if (clear_of_cameras(c, r)) sc.spheres.push_back({c, r});
    }
    return sc;
  }
};

/// Ground-truth render of one camera: per pixel the world point, the range along the ray, the normal and whether
/// the ray hit anything.
struct Render {
  int width = 0, height = 0;
  std::vector<Vec3> world;   ///< hit point in world coordinates
  std::vector<Vec3> ray_c;   ///< unit ray in the camera frame
  std::vector<double> range;  ///< distance camera → hit (∞ for no hit)
  std::vector<double> cos_incidence;  ///< |n·d|
  std::vector<unsigned char> hit;

  static Render of(const Scene& scene, const ImagingModel& cam, const lie::SE3d& T_WC) {
    return of(exec::seq, scene, cam, T_WC);
  }
  /// Rows in parallel under exec::par; every pixel's result is the same under every policy.
  template <class Policy>
  static Render of(const Policy& policy, const Scene& scene, const ImagingModel& cam, const lie::SE3d& T_WC) {
    Render r;
    r.width = cam.width;
    r.height = cam.height;
    const std::size_t n = check_image_size(cam.width, cam.height, "synth::Render");
    r.world.assign(n, Vec3::Zero());
    r.ray_c.assign(n, Vec3::Zero());
    r.range.assign(n, std::numeric_limits<double>::infinity());
    r.cos_incidence.assign(n, 0.0);
    r.hit.assign(n, 0);
    const Eigen::Matrix3d R = T_WC.rotation_matrix();
    const Vec3 o = T_WC.translation();
    policy.blocks(cam.height, [&](int, std::ptrdiff_t v0, std::ptrdiff_t v1) {
      for (int v = int(v0); v < int(v1); ++v) {
        for (int u = 0; u < cam.width; ++u) {
          const int k = u + cam.width * v;
          Vec3 d;
          if (!cam.ray(u, v, &d)) continue;
          r.ray_c[k] = d;
          const Vec3 dw = R * d;
          Hit h;
          if (!scene.cast(o, dw, &h)) continue;
          r.world[k] = o + h.t * dw;
          r.range[k] = h.t;
          r.cos_incidence[k] = std::abs(h.normal.dot(dw));
          r.hit[k] = 1;
        }
      }
    });
    return r;
  }
};

}  // namespace synth
}  // namespace rayslam
