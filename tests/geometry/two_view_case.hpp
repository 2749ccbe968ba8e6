#pragma once
// Random two-view scenes for the two-view tests: the relative pose, the points and their bearings in both views.
#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Core>

#include "rayslam/lie/se3.hpp"

namespace rayslam_test {

using rayslam::lie::SE3d;
using Eigen::Matrix3d;
using Eigen::Vector3d;

/// Two views X₂ = T_21·X₁ (a unit baseline unless `baseline` says otherwise) and n points in front of both,
/// within `half_fov` of camera 1's axis.
struct TwoViewCase {
  SE3d T_21;
  std::vector<Vector3d> X, f1, f2;
};

template <class Rng>
TwoViewCase make_case(Rng& rng, int n, double baseline = 1.0, double half_fov = 0.7) {
  std::uniform_real_distribution<double> u(-1, 1), depth(2, 10);
  TwoViewCase c;
  for (;;) {
    const rayslam::lie::SO3d R = rayslam::lie::SO3d::exp(0.5 * Vector3d(u(rng), u(rng), u(rng)));
    Vector3d t = Vector3d(u(rng), u(rng), u(rng));
    if (t.norm() < 0.1) continue;
    t = baseline * t.normalized();
    c.T_21 = SE3d(R, t);
    break;
  }
  while (int(c.X.size()) < n) {
    Vector3d b(u(rng), u(rng), 1.0);
    if (std::atan(b.head<2>().norm()) > half_fov) continue;
    const Vector3d X = depth(rng) * b.normalized();
    const Vector3d X2 = c.T_21.act(X);
    if (X2.z() < 0.5) continue;  // in front of camera 2 too
    c.X.push_back(X);
    c.f1.push_back(X.normalized());
    c.f2.push_back(X2.normalized());
  }
  return c;
}

inline Matrix3d true_essential(const SE3d& T) {
  Matrix3d tx;
  const Vector3d t = T.translation().normalized();
  tx << 0, -t.z(), t.y(), t.z(), 0, -t.x(), -t.y(), t.x(), 0;
  const Matrix3d E = tx * T.rotation_matrix();
  return E / E.norm();
}

inline double essential_distance(const Matrix3d& a, const Matrix3d& b) {
  const Matrix3d an = a / a.norm(), bn = b / b.norm();
  return std::min((an - bn).norm(), (an + bn).norm());
}

inline double rotation_error(const SE3d& a, const SE3d& b) { return (a.so3().inverse() * b.so3()).log().norm(); }
inline double direction_error(const SE3d& a, const SE3d& b) {
  return (a.translation().normalized() - b.translation().normalized()).norm();
}


/// Points on the plane nᵀ·X₁ = d (n unit, facing camera 1) in front of both views of c's motion, replacing c's points.
template <class Rng>
void put_on_plane(Rng& rng, TwoViewCase& c, int n_points, Vector3d* normal, double* distance, double half_fov = 0.7) {
  std::uniform_real_distribution<double> u(-1, 1), dist(2, 6);
  Vector3d nrm;
  do nrm = Vector3d(u(rng), u(rng), u(rng)).normalized(); while (!(nrm.z() < -0.5));  // the plane faces camera 1
  nrm = -nrm;
  const double d = dist(rng);
  c.X.clear(), c.f1.clear(), c.f2.clear();
  while (int(c.X.size()) < n_points) {
    const Vector3d b = Vector3d(u(rng), u(rng), 1.0).normalized();
    if (std::acos(b.z()) > half_fov || !(nrm.dot(b) > 0.2)) continue;
    const Vector3d X = b * (d / nrm.dot(b));
    const Vector3d X2 = c.T_21.act(X);
    if (X2.z() < 0.5 || X.norm() > 30) continue;
    c.X.push_back(X);
    c.f1.push_back(X.normalized());
    c.f2.push_back(X2.normalized());
  }
  *normal = nrm;
  *distance = d;
}

}  // namespace rayslam_test
