#pragma once
/// \file pose_graph_scene.hpp
/// Synthetic SE(3) pose graphs in the shape of the standard benchmarks, with their ground truth, for tests and
/// benchmarks of starts and solvers:
///  * sphere(levels, per_level): g2o's create_sphere — a robot spiralling down a sphere, odometry between consecutive
///    poses and a loop closure from every pose to the one a level above (sphere2500 is 50 × 50; sphere_bignoise is
///    the same graph with large odometry noise);
///  * torus(windings, per_winding): a robot winding around a torus tube while it goes once around the torus, odometry
///    plus a closure from every pose to the pose one winding before, the last winding closing onto the first (the
///    shape of iSAM's torus3D).
/// Every measurement is the true relative pose perturbed on the right, Z = T_a⁻¹T_b · Exp([δt, δθ]) with δt ~ N(0,
/// σ_t²I), δθ ~ N(0, σ_r²I), and its information the matching g2o information: Ω = diag(I/σ_t², 4I/σ_r²) (g2o's
/// rotation error is the quaternion's vector part, ≈ δθ/2). The initial values are the odometry's composition (dead
/// reckoning, as the files' vertices are), the first pose at the truth.
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/graph/pose_graph.hpp"

namespace rayslam {
namespace synth {

struct PoseGraphScene {
  graph::PoseGraph graph;          ///< measurements, information, and the odometry composition as initial values
  std::vector<lie::SE3d> truth;    ///< the true poses T_W_i
};

struct PoseGraphNoise {
  double translation = 0.05;  ///< σ_t (m)
  double rotation = 0.01;     ///< σ_r (rad)
};

namespace detail {

/// A pose at p whose x axis follows `forward` and whose z axis is as close to `up` as that allows.
inline lie::SE3d pose_facing(const Eigen::Vector3d& p, const Eigen::Vector3d& forward, const Eigen::Vector3d& up) {
  const Eigen::Vector3d x = forward.normalized();
  const Eigen::Vector3d y = up.cross(x).normalized();
  Eigen::Matrix3d R;
  R << x, y, x.cross(y);
  return lie::SE3d(lie::SO3d::from_matrix(R), p);
}

inline PoseGraphScene with_measurements(std::vector<lie::SE3d> truth, const std::vector<std::pair<int, int>>& pairs,
                                        const PoseGraphNoise& noise, std::uint64_t seed) {
  RAYSLAM_CHECK(noise.translation > 0 && noise.rotation > 0 && std::isfinite(noise.translation) &&
                    std::isfinite(noise.rotation),
                "synthetic pose graph: noise sigmas must be positive and finite, not " << noise.translation << " m, "
                                                                                         << noise.rotation << " rad");
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  graph::Mat6 omega = graph::Mat6::Zero();
  omega.topLeftCorner<3, 3>() = Eigen::Matrix3d::Identity() / (noise.translation * noise.translation);
  omega.bottomRightCorner<3, 3>() = 4.0 * Eigen::Matrix3d::Identity() / (noise.rotation * noise.rotation);
  PoseGraphScene s;
  for (const auto& ab : pairs) {
    graph::PoseEdge e;
    e.a = ab.first;
    e.b = ab.second;
    lie::SE3d::Tangent d;
    for (int k = 0; k < 3; ++k) d[k] = noise.translation * n01(rng);
    for (int k = 3; k < 6; ++k) d[k] = noise.rotation * n01(rng);
    e.Z = truth[std::size_t(e.a)].inverse() * truth[std::size_t(e.b)] * lie::SE3d::exp(d);
    e.information = omega;
    e.sqrt_information = graph::sqrt_information(omega, &e.information, &e.repaired);
    graph::set_isotropic_weights(e);
    s.graph.edges.push_back(e);
  }
  // Dead reckoning along the odometry edges (a → a + 1), which every generator lists first.
  const int n = int(truth.size());
  s.graph.initial.assign(truth.size(), truth.front());
  for (int i = 1; i < n; ++i) {
    const graph::PoseEdge& odo = s.graph.edges[std::size_t(i - 1)];
    s.graph.initial[std::size_t(i)] = s.graph.initial[std::size_t(i - 1)] * odo.Z;
  }
  s.truth = std::move(truth);
  return s;
}

}  // namespace detail

/// g2o's create_sphere shape: `levels` rings of `per_level` poses on a sphere of `radius`, odometry i → i+1 and a
/// closure i → i − per_level for every pose below the first ring.
inline PoseGraphScene sphere_graph(int levels, int per_level, double radius, const PoseGraphNoise& noise,
                                   std::uint64_t seed) {
  RAYSLAM_CHECK(levels >= 2 && per_level >= 3 && radius > 0,
                "sphere_graph: needs at least 2 levels of 3 poses and a positive radius, not " << levels << " × "
                                                                                               << per_level << ", r "
                                                                                               << radius);
  std::vector<lie::SE3d> truth;
  const int n = levels * per_level;
  for (int i = 0; i < n; ++i) {
    const double lon = 2 * M_PI * double(i % per_level) / per_level;
    const double lat = M_PI * (double(i) / per_level + 0.5) / (levels + 1) - M_PI / 2;  // a spiral, pole to pole
    const Eigen::Vector3d p = radius * Eigen::Vector3d(std::cos(lat) * std::cos(lon), std::cos(lat) * std::sin(lon),
                                                       std::sin(lat));
    const Eigen::Vector3d east(-std::sin(lon), std::cos(lon), 0.0);
    truth.push_back(detail::pose_facing(p, east, p.normalized()));
  }
  std::vector<std::pair<int, int>> pairs;
  for (int i = 0; i + 1 < n; ++i) pairs.emplace_back(i, i + 1);
  for (int i = per_level; i < n; ++i) pairs.emplace_back(i - per_level, i);
  return detail::with_measurements(std::move(truth), pairs, noise, seed);
}

/// A torus of major radius R and tube radius r: `windings` turns around the tube, `per_winding` poses each, while
/// going once around the major circle; odometry i → i+1 (and n−1 → 0), a closure from every pose to the one a winding
/// before, and the last winding closed onto the first.
inline PoseGraphScene torus_graph(int windings, int per_winding, double R, double r, const PoseGraphNoise& noise,
                                  std::uint64_t seed) {
  RAYSLAM_CHECK(windings >= 3 && per_winding >= 3 && R > r && r > 0,
                "torus_graph: needs at least 3 windings of 3 poses and R > r > 0, not " << windings << " × "
                                                                                        << per_winding << ", R " << R
                                                                                        << ", r " << r);
  const int n = windings * per_winding;
  std::vector<lie::SE3d> truth;
  auto position = [&](double s) {  // s in poses along the path
    const double theta = 2 * M_PI * s / n, phi = 2 * M_PI * s / per_winding;
    return Eigen::Vector3d((R + r * std::cos(phi)) * std::cos(theta), (R + r * std::cos(phi)) * std::sin(theta),
                           r * std::sin(phi));
  };
  for (int i = 0; i < n; ++i) {
    const double theta = 2 * M_PI * double(i) / n;
    const Eigen::Vector3d p = position(i), tube_centre(R * std::cos(theta), R * std::sin(theta), 0.0);
    truth.push_back(detail::pose_facing(p, position(i + 0.01) - position(i - 0.01), p - tube_centre));
  }
  std::vector<std::pair<int, int>> pairs;
  for (int i = 0; i + 1 < n; ++i) pairs.emplace_back(i, i + 1);
  for (int i = per_winding; i < n; ++i) pairs.emplace_back(i - per_winding, i);
  for (int i = n - per_winding; i < n; ++i) pairs.emplace_back(i, (i + per_winding) % n);
  pairs.emplace_back(n - 1, 0);
  return detail::with_measurements(std::move(truth), pairs, noise, seed);
}

}  // namespace synth
}  // namespace rayslam
