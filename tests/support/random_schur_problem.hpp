#pragma once
// A random two-kind (cameras and points) normal-equations problem, written both into a SchurSystem and into a dense
// H and g over the same free variables: random cameras, points, observations (1–4 per point, repeats allowed),
// camera–camera couplings, pinned variables, and a prior on every variable (H positive definite).
#include <algorithm>
#include <random>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "rayslam/solve/schur_system.hpp"

namespace rayslam_test {

/// A random problem written both into a SchurSystem and into a dense H and g over the same free variables.
template <int Dc>
struct RandomSchurProblem {
  rayslam::solve::SchurSystem<Dc> sys;
  Eigen::MatrixXd H;
  Eigen::VectorXd g;
};

/// Up to max_cameras cameras and max_points points.
template <int Dc = 6>
RandomSchurProblem<Dc> make_problem(std::mt19937_64& rng, int max_cameras = 8, int max_points = 30) {
  std::uniform_int_distribution<int> nc(1, max_cameras), np(0, max_points);
  std::uniform_real_distribution<double> unit(0, 1);
  const int C = nc(rng), P = np(rng);
  std::vector<bool> fc(static_cast<std::size_t>(C)), fp(static_cast<std::size_t>(P));
  for (int i = 0; i < C; ++i) fc[std::size_t(i)] = unit(rng) < 0.2;
  for (int p = 0; p < P; ++p) fp[std::size_t(p)] = unit(rng) < 0.1;
  // Observations: each point seen by 1-4 random cameras (repeats allowed); a few camera-camera factors.
  std::vector<std::pair<int, int>> obs, cpairs;
  for (int p = 0; p < P; ++p) {
    const int k = std::uniform_int_distribution<int>(1, 4)(rng);
    for (int j = 0; j < k; ++j) obs.push_back({std::uniform_int_distribution<int>(0, C - 1)(rng), p});
  }
  for (int k = 0; k < C / 2; ++k)
    cpairs.push_back({std::uniform_int_distribution<int>(0, C - 1)(rng), std::uniform_int_distribution<int>(0, C - 1)(rng)});
  RandomSchurProblem<Dc> rp;
  rp.sys.set_structure(C, P, obs, cpairs, fc, fp);
  const int n = rp.sys.dim();
  rp.H = Eigen::MatrixXd::Zero(n, n);
  rp.g = Eigen::VectorXd::Zero(n);
  auto dense_add = [&](int vi, int vj, const Eigen::MatrixXd& M) {  // variables (cameras, then points)
    const int a = rp.sys.offset(vi), b = rp.sys.offset(vj);
    if (a < 0 || b < 0) return;
    rp.H.block(a, b, M.rows(), M.cols()) += M;
  };
  // Each observation: a 2-row residual on (camera, point) with a random Jacobian, as H = JᵀJ, g = Jᵀr.
  for (const auto& o : obs) {
    const Eigen::Matrix<double, 2, Dc> Jc = Eigen::Matrix<double, 2, Dc>::Random();
    const Eigen::Matrix<double, 2, 3> Jp = Eigen::Matrix<double, 2, 3>::Random();
    const Eigen::Vector2d r = Eigen::Vector2d::Random();
    rp.sys.add_cameras(o.first, o.first, Jc.transpose() * Jc);
    rp.sys.add_point(o.second, Jp.transpose() * Jp);
    rp.sys.add_cross(o.first, o.second, Jc.transpose() * Jp);
    rp.sys.add_camera_gradient(o.first, Jc.transpose() * r);
    rp.sys.add_point_gradient(o.second, Jp.transpose() * r);
    dense_add(o.first, o.first, Jc.transpose() * Jc);
    dense_add(C + o.second, C + o.second, Jp.transpose() * Jp);
    dense_add(o.first, C + o.second, Jc.transpose() * Jp);
    dense_add(C + o.second, o.first, Jp.transpose() * Jc);
    const int a = rp.sys.offset(o.first), b = rp.sys.offset(C + o.second);
    if (a >= 0) rp.g.template segment<Dc>(a) += Jc.transpose() * r;
    if (b >= 0) rp.g.template segment<3>(b) += Jp.transpose() * r;
  }
  // Camera-camera factors (a relative-pose-like 6-row residual on two cameras).
  for (const auto& cp : cpairs) {
    if (cp.first == cp.second) continue;
    const Eigen::Matrix<double, 6, Dc> A = Eigen::Matrix<double, 6, Dc>::Random(), B = Eigen::Matrix<double, 6, Dc>::Random();
    rp.sys.add_cameras(cp.first, cp.first, A.transpose() * A);
    rp.sys.add_cameras(cp.second, cp.second, B.transpose() * B);
    rp.sys.add_cameras(cp.first, cp.second, A.transpose() * B);
    dense_add(cp.first, cp.first, A.transpose() * A);
    dense_add(cp.second, cp.second, B.transpose() * B);
    dense_add(cp.first, cp.second, A.transpose() * B);
    dense_add(cp.second, cp.first, B.transpose() * A);
  }
  // Priors on every variable make H positive definite (a camera or point seen once is then still determined).
  for (int i = 0; i < C; ++i) {
    rp.sys.add_cameras(i, i, 0.1 * Eigen::Matrix<double, Dc, Dc>::Identity());
    dense_add(i, i, 0.1 * Eigen::MatrixXd::Identity(Dc, Dc));
  }
  for (int p = 0; p < P; ++p) {
    rp.sys.add_point(p, 0.1 * Eigen::Matrix3d::Identity());
    dense_add(C + p, C + p, 0.1 * Eigen::MatrixXd::Identity(3, 3));
  }
  return rp;
}

/// Levenberg–Marquardt's damping on odd trials (λ from the trial number), applied to the system and to a copy of the
/// dense H alike; returns that H (undamped on even trials).
template <int Dc>
Eigen::MatrixXd damp_on_odd_trials(RandomSchurProblem<Dc>& rp, int trial) {
  Eigen::MatrixXd H = rp.H;
  if (trial % 2) {
    const double lambda = 1e-3 * (1 + trial % 7);
    rp.sys.damp(lambda);
    for (int k = 0; k < H.rows(); ++k) H(k, k) += lambda * std::max(H(k, k), 1e-6);
  }
  return H;
}

}  // namespace rayslam_test
