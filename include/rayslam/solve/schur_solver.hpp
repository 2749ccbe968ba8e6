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
    if (!invert_point_blocks(s, V_inv_)) return false;
    if (fc_ == 0) return true;
    // S is accumulated in contiguous Dc×Dc blocks (each term touches one cache-friendly block), then copied into the
    // sparse matrix once per block.
    blocks_.assign(std::size_t(S_.num_blocks()), Block::Zero());
    for (int a = 0; a < fc_; ++a) blocks_[std::size_t(S_.block_id(a, a))] += s.U(a);
    for (int k = 0; k < s.num_camera_pairs(); ++k)
      blocks_[std::size_t(S_.block_id(s.camera_pair(k).first, s.camera_pair(k).second))] += s.UU(k);
    RAYSLAM_CHECK(term_block_.size() == expected_terms(s), "SchurSolver: factorize() on a structure analyze() did not see");
    std::size_t t = 0;
    for (int q = 0; q < s.free_points(); ++q)
      for (int k1 = s.cross_begin(q); k1 < s.cross_end(q); ++k1) {
        const Eigen::Matrix<double, Dc, 3> Y = s.W(k1).lazyProduct(V_inv_[std::size_t(q)]);
        for (int k2 = k1; k2 < s.cross_end(q); ++k2)  // cameras ascending: the upper triangle and the diagonal
          blocks_[std::size_t(term_block_[t++])].noalias() -= Y.lazyProduct(s.W(k2).transpose());
      }
    S_.clear();
    for (std::size_t id = 0; id < blocks_.size(); ++id) S_.add_block(int(id), blocks_[id]);
    return cameras_.factorize(S_);
  }

  /// δ with H·δ = b (b stacked as the system's δ: free cameras, then free points).
  Eigen::VectorXd solve(const SchurSystem<Dc>& s, const Eigen::VectorXd& b) const {
    const int nc = fc_ * Dc;
    Eigen::VectorXd x(nc + s.free_points() * 3);
    if (fc_ > 0) x.head(nc) = cameras_.solve(S_, reduced_rhs(s, V_inv_, b));
    back_substitute_points(s, V_inv_, b, x);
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

  using Block = Eigen::Matrix<double, Dc, Dc>;
  int fc_ = 0;
  std::vector<int> term_block_;
  std::vector<Block> blocks_;
  BlockSparseSystem<Dc> S_;
  LinearSolver cameras_;
  std::vector<Eigen::Matrix3d> V_inv_;
};

}  // namespace solve
}  // namespace rayslam
