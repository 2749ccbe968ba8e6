#pragma once
/// \file schur_solver.hpp
/// The linear solver for schur_system.hpp's normal equations by the Schur complement on the points (the reduced
/// camera system of bundle adjustment; Triggs et al., "Bundle Adjustment — A Modern Synthesis", §6.1):
///   S = U − W·V⁻¹·Wᵀ,   S·δc = b_c − W·V⁻¹·b_p,   δp = V⁻¹·(b_p − Wᵀ·δc),
/// V block-diagonal (3×3 per point), so V⁻¹ is per point and S couples exactly the cameras that share a point (or a
/// camera–camera block). S is held in block_sparse.hpp's system and factorised by linear_solver.hpp (CHOLMOD, Eigen's
/// LDLᵀ or dense); its pattern — and the symbolic factorisation — is fixed in analyze().
#include <utility>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "rayslam/solve/block_sparse.hpp"
#include "rayslam/solve/linear_solver.hpp"
#include "rayslam/solve/schur_system.hpp"

namespace rayslam {
namespace solve {

template <int Dc>
class SchurSolver {
 public:
  explicit SchurSolver(LinearSolverKind kind = default_linear_solver()) : cameras_(kind) {}

  void analyze(const SchurSystem<Dc>& s) {
    fc_ = s.free_cameras();
    term_block_.clear();
    if (fc_ == 0) return;
    std::vector<std::pair<int, int>> pairs;
    for (int k = 0; k < s.num_camera_pairs(); ++k) pairs.push_back(s.camera_pair(k));
    for (int q = 0; q < s.free_points(); ++q)
      for (int k1 = s.cross_begin(q); k1 < s.cross_end(q); ++k1)
        for (int k2 = k1 + 1; k2 < s.cross_end(q); ++k2) pairs.push_back({s.cross_camera(k1), s.cross_camera(k2)});
    S_.set_structure(fc_, pairs, std::vector<bool>(std::size_t(fc_), false));
    // The block of S each (point, camera pair) term lands in, in factorize()'s order.
    for (int q = 0; q < s.free_points(); ++q)
      for (int k1 = s.cross_begin(q); k1 < s.cross_end(q); ++k1)
        for (int k2 = k1; k2 < s.cross_end(q); ++k2)
          term_block_.push_back(S_.block_id(s.cross_camera(k1), s.cross_camera(k2)));
    cameras_.analyze(S_);
  }

  /// Forms and factorises S; false when a point block V_p or S is not positive definite (an unobservable point, a
  /// gauge left free).
  bool factorize(const SchurSystem<Dc>& s) {
    V_inv_.resize(std::size_t(s.free_points()));
    for (int q = 0; q < s.free_points(); ++q) {
      const Eigen::LDLT<Eigen::Matrix3d> ldlt(s.V(q));
      if (ldlt.info() != Eigen::Success || !ldlt.isPositive() || !(ldlt.vectorD().array() > 0).all()) return false;
      V_inv_[std::size_t(q)] = ldlt.solve(Eigen::Matrix3d::Identity());
      if (!V_inv_[std::size_t(q)].allFinite()) return false;
    }
    if (fc_ == 0) return true;
    S_.clear();
    for (int a = 0; a < fc_; ++a) S_.add(a, a, s.U(a));
    for (int k = 0; k < s.num_camera_pairs(); ++k) S_.add(s.camera_pair(k).first, s.camera_pair(k).second, s.UU(k));
    RAYSLAM_CHECK(term_block_.size() == expected_terms(s), "SchurSolver: factorize() on a structure analyze() did not see");
    std::size_t t = 0;
    for (int q = 0; q < s.free_points(); ++q)
      for (int k1 = s.cross_begin(q); k1 < s.cross_end(q); ++k1) {
        const Eigen::Matrix<double, Dc, 3> Y = s.W(k1).lazyProduct(V_inv_[std::size_t(q)]);
        for (int k2 = k1; k2 < s.cross_end(q); ++k2)  // cameras ascending: the upper triangle and the diagonal
          S_.add_block(term_block_[t++], -Y.lazyProduct(s.W(k2).transpose()));
      }
    return cameras_.factorize(S_);
  }

  /// δ with H·δ = b (b stacked as the system's δ: free cameras, then free points).
  Eigen::VectorXd solve(const SchurSystem<Dc>& s, const Eigen::VectorXd& b) const {
    const int nc = fc_ * Dc, np = s.free_points() * 3;
    Eigen::VectorXd x(nc + np);
    Eigen::VectorXd rc = b.head(nc);
    for (int q = 0; q < s.free_points(); ++q) {
      const Eigen::Vector3d vb = V_inv_[std::size_t(q)] * b.template segment<3>(nc + 3 * q);
      for (int k = s.cross_begin(q); k < s.cross_end(q); ++k)
        rc.template segment<Dc>(Dc * s.cross_camera(k)) -= s.W(k) * vb;
    }
    if (fc_ > 0) x.head(nc) = cameras_.solve(S_, rc);
    for (int q = 0; q < s.free_points(); ++q) {
      Eigen::Vector3d r = b.template segment<3>(nc + 3 * q);
      for (int k = s.cross_begin(q); k < s.cross_end(q); ++k)
        r -= s.W(k).transpose() * x.template segment<Dc>(Dc * s.cross_camera(k));
      x.template segment<3>(nc + 3 * q) = V_inv_[std::size_t(q)] * r;
    }
    return x;
  }

  /// The reduced camera system of the last factorize() (upper triangle), for inspection and covariances.
  const BlockSparseSystem<Dc>& reduced() const { return S_; }

 private:
  static std::size_t expected_terms(const SchurSystem<Dc>& s) {
    std::size_t n = 0;
    for (int q = 0; q < s.free_points(); ++q) {
      const std::size_t m = std::size_t(s.cross_end(q) - s.cross_begin(q));
      n += m * (m + 1) / 2;
    }
    return n;
  }

  int fc_ = 0;
  std::vector<int> term_block_;
  BlockSparseSystem<Dc> S_;
  LinearSolver cameras_;
  std::vector<Eigen::Matrix3d> V_inv_;
};

}  // namespace solve
}  // namespace rayslam
