#pragma once
/// \file schur_pcg_solver.hpp
/// An iterative linear solver for schur_system.hpp's normal equations, for problems whose reduced camera system is
/// too large to factorise: conjugate gradients on the Schur complement S = U − W·V⁻¹·Wᵀ without forming it
/// ("implicit Schur", Agarwal et al., "Bundle Adjustment in the Large", ECCV 2010, §4), S·v evaluated as
/// U·v − W·(V⁻¹·(Wᵀ·v)), preconditioned by S's block diagonal (block Jacobi: U_a − Σ_p W_ap·V_p⁻¹·W_apᵀ per camera,
/// Ceres's SCHUR_JACOBI). The points are then back-substituted exactly. CG stops at ‖S·x − b‖ ≤ tolerance·‖b‖ or
/// after max_iterations — an inexact step, which the driver's Levenberg–Marquardt gain ratio judges like any other.
#include <cmath>
#include <vector>

#include <Eigen/Core>

#include "rayslam/core/cholesky.hpp"
#include "rayslam/solve/schur_system.hpp"

namespace rayslam {
namespace solve {

struct SchurPcgOptions {
  int max_iterations = 500;
  /// Relative residual of the reduced system. Levenberg–Marquardt needs only a descent step of the right size, not the
  /// exact one: 1e-3 reaches the same optimum as a direct solve in the same number of steps on the benchmark problems
  /// (bench/RESULTS.md), 4× faster than 1e-8.
  double tolerance = 1e-3;
};

template <int Dc>
class SchurPcgSolver {
 public:
  using CameraBlock = Eigen::Matrix<double, Dc, Dc>;
  explicit SchurPcgSolver(SchurPcgOptions opt = {}) : opt_(opt) {}

  void analyze(const SchurSystem<Dc>&) {}

  /// Inverts the point blocks and the preconditioner's camera blocks; false when one is not positive definite.
  bool factorize(const SchurSystem<Dc>& s) {
    if (!invert_point_blocks(s, V_inv_)) return false;
    std::vector<CameraBlock> D(std::size_t(s.free_cameras()));
    for (int a = 0; a < s.free_cameras(); ++a) D[std::size_t(a)] = s.U(a);
    for (int q = 0; q < s.free_points(); ++q)
      for (int k = s.cross_begin(q); k < s.cross_end(q); ++k)
        D[std::size_t(s.cross_camera(k))] -=
            s.W(k).lazyProduct(V_inv_[std::size_t(q)]).lazyProduct(s.W(k).transpose());
    M_inv_.resize(D.size());
    for (std::size_t a = 0; a < D.size(); ++a) {
      if (!spd_inverse(D[a], M_inv_[a])) return false;  // (core/cholesky.hpp: nvcc-safe)
    }
    return true;
  }

  Eigen::VectorXd solve(const SchurSystem<Dc>& s, const Eigen::VectorXd& b) const {
    const int nc = s.free_cameras() * Dc;
    Eigen::VectorXd x(nc + s.free_points() * 3);
    x.head(nc) = conjugate_gradients(s, reduced_rhs(s, V_inv_, b));
    back_substitute_points(s, V_inv_, b, x);
    return x;
  }

  int last_iterations() const { return last_iterations_; }

 private:
  /// S·v without S.
  Eigen::VectorXd apply_S(const SchurSystem<Dc>& s, const Eigen::VectorXd& v) const {
    Eigen::VectorXd out(v.size());
    for (int a = 0; a < s.free_cameras(); ++a)
      out.template segment<Dc>(Dc * a) = s.U(a) * v.template segment<Dc>(Dc * a);
    for (int k = 0; k < s.num_camera_pairs(); ++k) {
      const auto ab = s.camera_pair(k);
      out.template segment<Dc>(Dc * ab.first) += s.UU(k) * v.template segment<Dc>(Dc * ab.second);
      out.template segment<Dc>(Dc * ab.second) += s.UU(k).transpose() * v.template segment<Dc>(Dc * ab.first);
    }
    for (int q = 0; q < s.free_points(); ++q) {
      Eigen::Vector3d t = Eigen::Vector3d::Zero();
      for (int k = s.cross_begin(q); k < s.cross_end(q); ++k)
        t += s.W(k).transpose() * v.template segment<Dc>(Dc * s.cross_camera(k));
      t = V_inv_[std::size_t(q)] * t;
      for (int k = s.cross_begin(q); k < s.cross_end(q); ++k)
        out.template segment<Dc>(Dc * s.cross_camera(k)) -= s.W(k) * t;
    }
    return out;
  }
  Eigen::VectorXd precondition(const Eigen::VectorXd& r) const {
    Eigen::VectorXd z(r.size());
    for (std::size_t a = 0; a < M_inv_.size(); ++a)
      z.template segment<Dc>(Dc * int(a)) = M_inv_[a] * r.template segment<Dc>(Dc * int(a));
    return z;
  }
  Eigen::VectorXd conjugate_gradients(const SchurSystem<Dc>& s, const Eigen::VectorXd& b) const {
    Eigen::VectorXd x = Eigen::VectorXd::Zero(b.size());
    last_iterations_ = 0;
    const double bn = b.norm();
    if (!(bn > 0)) return x;
    Eigen::VectorXd r = b, z = precondition(r), p = z;
    double rz = r.dot(z);
    for (int it = 0; it < opt_.max_iterations; ++it) {
      const Eigen::VectorXd Sp = apply_S(s, p);
      const double pSp = p.dot(Sp);
      if (!(pSp > 0)) break;  // S not positive definite along p (rounding at the end): keep the current x
      const double alpha = rz / pSp;
      x += alpha * p;
      r -= alpha * Sp;
      last_iterations_ = it + 1;
      if (r.norm() <= opt_.tolerance * bn) break;
      z = precondition(r);
      const double rz_new = r.dot(z);
      p = z + (rz_new / rz) * p;
      rz = rz_new;
    }
    return x;
  }

  SchurPcgOptions opt_;
  std::vector<Eigen::Matrix3d> V_inv_;
  std::vector<CameraBlock> M_inv_;
  mutable int last_iterations_ = 0;
};

}  // namespace solve
}  // namespace rayslam
