#pragma once
/// Random bundle-adjustment problems for the policy tests (CPU and GPU): poses along a path looking at points
/// ahead, optionally a two-sensor rig, random weights, repeated (camera, point) observations, outliers (so robust
/// losses use both branches), pinned cameras and points; and a comparison of two Schur systems.
#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Core>

#include "rayslam/ba/bundle_problem.hpp"
#include "rayslam/lie/se3.hpp"
#include "rayslam/lie/so3.hpp"
#include "rayslam/solve/schur_system.hpp"

namespace rayslam_test {

template <class Cam>
struct RandomBundle {
  int poses = 0;
  rayslam::ba::BundleState<Cam> x;
  std::vector<rayslam::ba::Observation> obs;
  std::vector<bool> fixed_cameras, fixed_points;
  std::vector<rayslam::lie::SE3d> T_CB;  ///< empty: no rig
};

/// `cam`: the model every image starts from (perturbed per image when `vary_cameras`).
template <class Cam>
RandomBundle<Cam> random_bundle(std::mt19937_64& rng, const Cam& cam, bool rig, bool vary_cameras) {
  using namespace rayslam;
  std::uniform_real_distribution<double> u(-1, 1), depth(3, 8), unit(0, 1);
  std::normal_distribution<double> g(0, 1);
  RandomBundle<Cam> b;
  b.poses = std::uniform_int_distribution<int>(2, 7)(rng);
  const int P = std::uniform_int_distribution<int>(5, 40)(rng);
  const int S = rig ? 2 : 1;
  if (rig)
    for (int s = 0; s < S; ++s)
      b.T_CB.push_back(lie::SE3d(lie::SO3d::exp(0.05 * Eigen::Vector3d(u(rng), u(rng), u(rng))),
                                 Eigen::Vector3d(0.1 * s + 0.01 * u(rng), 0.01 * u(rng), 0.01 * u(rng))));
  for (int c = 0; c < b.poses; ++c) {
    const lie::SE3d T_WC(lie::SO3d::exp(0.05 * Eigen::Vector3d(u(rng), u(rng), u(rng))),
                         Eigen::Vector3d(0.3 * c + 0.05 * u(rng), 0.05 * u(rng), 0.05 * u(rng)));
    b.x.T_CW.push_back(T_WC.inverse());
    for (int s = 0; s < S; ++s) {
      Cam m = cam;
      if (vary_cameras) {
        auto p = m.params();
        for (int i = 0; i < p.size(); ++i) p[i] *= 1 + 0.01 * u(rng);
        m.set_params(p);
      }
      b.x.cameras.push_back(m);
    }
  }
  for (int p = 0; p < P; ++p)
    b.x.X.push_back(Eigen::Vector3d(2 * u(rng) + 0.15 * b.poses, 1.5 * u(rng), depth(rng)));
  for (int c = 0; c < b.poses; ++c)
    for (int s = 0; s < S; ++s)
      for (int p = 0; p < P; ++p) {
        if (unit(rng) < 0.35) continue;
        const int repeats = unit(rng) < 0.1 ? 2 : 1;
        for (int r = 0; r < repeats; ++r) {
          Eigen::Vector3d Pc = b.x.T_CW[std::size_t(c)].act(b.x.X[std::size_t(p)]);
          if (rig) Pc = b.T_CB[std::size_t(s)].act(Pc);
          const Cam& m = b.x.cameras[std::size_t(c * S + s)];
          if (!m.valid_point(Pc)) continue;
          const double noise = unit(rng) < 0.1 ? 20.0 : 0.7;
          rayslam::ba::Observation o;
          o.camera = c, o.point = p, o.sensor = s;
          o.uv = m.project(Pc) + noise * Eigen::Vector2d(g(rng), g(rng));
          o.weight = 0.5 + 1.5 * unit(rng);
          b.obs.push_back(o);
        }
      }
  // Evaluate away from the truth: the residuals and the robust weights are then all non-trivial.
  for (int c = 0; c < b.poses; ++c) {
    Eigen::Matrix<double, 6, 1> d;
    for (int k = 0; k < 6; ++k) d[k] = 0.01 * g(rng);
    b.x.T_CW[std::size_t(c)] = lie::SE3d::exp(d) * b.x.T_CW[std::size_t(c)];
  }
  for (auto& X : b.x.X) X += 0.03 * Eigen::Vector3d(g(rng), g(rng), g(rng));
  b.fixed_cameras.assign(std::size_t(b.poses), false);
  b.fixed_points.assign(std::size_t(P), false);
  for (int c = 0; c < b.poses; ++c) b.fixed_cameras[std::size_t(c)] = c == 0 || unit(rng) < 0.15;
  for (int p = 0; p < P; ++p) b.fixed_points[std::size_t(p)] = unit(rng) < 0.15;
  return b;
}

/// The largest difference between two systems of one structure (U, V, W and g), relative to the largest entry.
template <int Dc>
double system_difference(const rayslam::solve::SchurSystem<Dc>& a, const rayslam::solve::SchurSystem<Dc>& b) {
  double diff = 0, scale = 0;
  auto take = [&](const auto& x, const auto& y) {
    diff = std::max(diff, (x - y).cwiseAbs().maxCoeff());
    scale = std::max(scale, x.cwiseAbs().maxCoeff());
  };
  for (int i = 0; i < a.free_cameras(); ++i) take(a.U(i), b.U(i));
  for (int q = 0; q < a.free_points(); ++q) {
    take(a.V(q), b.V(q));
    for (int k = a.cross_begin(q); k < a.cross_end(q); ++k) take(a.W(k), b.W(k));
  }
  if (a.dim() > 0) take(a.g(), b.g());
  return scale > 0 ? diff / scale : diff;
}

}  // namespace rayslam_test
