#pragma once
/// \file block_sparse.hpp
/// Block-sparse normal equations H·δ = −g over variables of D degrees of freedom (7 for Sim(3), 6 for SE(3)).
///
/// The structure (which blocks exist, which variables are pinned for the gauge) is set once; assembly then writes
/// straight into the values of an upper-triangular Eigen::SparseMatrix through precomputed offsets, so the sparsity
/// pattern — and the linear solver's symbolic factorisation — is reused while the structure is unchanged.
#include <algorithm>
#include <unordered_map>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include "rayslam/core/error.hpp"

namespace rayslam {
namespace solve {

template <int D>
class BlockSparseSystem {
 public:
  using Block = Eigen::Matrix<double, D, D>;
  using Vec = Eigen::Matrix<double, D, 1>;

  /// n variables; `pairs` the (i, j) couplings (any order, duplicates allowed); `fixed[i]` pins variable i.
  void set_structure(int n, const std::vector<std::pair<int, int>>& pairs, const std::vector<bool>& fixed) {
    RAYSLAM_CHECK(n > 0, "BlockSparseSystem: need at least one variable");
    RAYSLAM_CHECK(int(fixed.size()) == n, "BlockSparseSystem: fixed has " << fixed.size() << " entries for " << n);
    col_of_.assign(std::size_t(n), -1);
    int free = 0;
    for (int i = 0; i < n; ++i)
      if (!fixed[std::size_t(i)]) col_of_[std::size_t(i)] = free++;
    free_ = free;
    blocks_.clear();
    block_index_.clear();
    block_index_.reserve(std::size_t(free) + pairs.size());
    auto add_block = [&](int bi, int bj) {  // free block columns, bi ≤ bj
      const long long key = (long long)bi * (free + 1) + bj;
      if (block_index_.emplace(key, int(blocks_.size())).second) blocks_.push_back({bi, bj, {}});
    };
    for (int i = 0; i < free; ++i) add_block(i, i);
    pair_blocks_.clear();
    pair_blocks_.reserve(pairs.size());
    for (const auto& p : pairs) {
      RAYSLAM_CHECK(p.first >= 0 && p.first < n && p.second >= 0 && p.second < n,
                    "BlockSparseSystem: pair (" << p.first << ", " << p.second << ") outside " << n << " variables");
      const int a = col_of_[std::size_t(p.first)], b = col_of_[std::size_t(p.second)];
      PairBlocks pb;
      pb.ii = a;  // diagonal block i has id i
      pb.jj = b;
      pb.swap = a > b;
      if (a >= 0 && b >= 0 && a != b) {
        add_block(std::min(a, b), std::max(a, b));
        pb.ij = block_index_.at((long long)std::min(a, b) * (free + 1) + std::max(a, b));
      }
      pair_blocks_.push_back(pb);
    }
    // The compressed upper triangle, built directly: block column bj holds its blocks (bi ≤ bj) in row order, each
    // column c of a block its rows bi·D … bi·D + D − 1 (a diagonal block: up to the diagonal, which ends the column).
    std::vector<std::vector<std::pair<int, int>>> column_blocks(static_cast<std::size_t>(free));  // (bi, id)
    for (int id = 0; id < int(blocks_.size()); ++id)
      column_blocks[std::size_t(blocks_[std::size_t(id)].bj)].emplace_back(blocks_[std::size_t(id)].bi, id);
    const int N = free * D;
    H_.resize(N, N);  // compressed, every column empty
    int* outer = H_.outerIndexPtr();
    outer[0] = 0;
    for (int bj = 0; bj < free; ++bj) {
      auto& list = column_blocks[std::size_t(bj)];
      std::sort(list.begin(), list.end());
      const int above = int(list.size()) - 1;  // off-diagonal blocks above the diagonal one
      for (int c = 0; c < D; ++c) outer[bj * D + c + 1] = outer[bj * D + c] + above * D + c + 1;
    }
    H_.resizeNonZeros(outer[N]);
    int* inner = H_.innerIndexPtr();
    for (int bj = 0; bj < free; ++bj)
      for (int c = 0; c < D; ++c) {
        int k = outer[bj * D + c];
        for (const auto& bl : column_blocks[std::size_t(bj)]) {
          blocks_[std::size_t(bl.second)].offset[c] = k;
          const int last = bl.first == bj ? c : D - 1;
          for (int r = 0; r <= last; ++r) inner[k++] = bl.first * D + r;
        }
      }
    std::fill(H_.valuePtr(), H_.valuePtr() + H_.nonZeros(), 0.0);
    diag_.resize(std::size_t(free) * D);
    for (int col = 0; col < free * D; ++col) diag_[std::size_t(col)] = H_.outerIndexPtr()[col + 1] - 1;
    g_.setZero(free * D);
  }

  int num_free() const { return free_; }
  int dim() const { return free_ * D; }
  /// Column block of variable i, or −1 when it is pinned.
  int column(int i) const { return col_of_[std::size_t(i)]; }
  /// First row of variable i in the stacked step δ, or −1 when it is pinned.
  int offset(int i) const {
    const int c = column(i);
    return c < 0 ? -1 : D * c;
  }

  void clear() {
    std::fill(H_.valuePtr(), H_.valuePtr() + H_.nonZeros(), 0.0);
    g_.setZero();
  }

  /// H_ij += M (M is the block coupling variable i's rows with variable j's columns). Pinned variables are skipped.
  void add(int i, int j, const Block& M) {
    const int a = column(i), b = column(j);
    if (a < 0 || b < 0) return;
    if (a == b) {
      const Entry& e = blocks_[std::size_t(block_index_.at((long long)a * (free_ + 1) + a))];
      for (int c = 0; c < D; ++c)
        for (int r = 0; r <= c; ++r) H_.valuePtr()[e.offset[c] + r] += M(r, c);
      return;
    }
    const bool swap = a > b;
    const Entry& e = blocks_[std::size_t(block_index_.at((long long)std::min(a, b) * (free_ + 1) + std::max(a, b)))];
    for (int c = 0; c < D; ++c)
      for (int r = 0; r < D; ++r) H_.valuePtr()[e.offset[c] + r] += swap ? M(c, r) : M(r, c);
  }
  int num_blocks() const { return int(blocks_.size()); }
  /// For repeated assembly into one block without the lookup: the id of the block of free columns (a, b), a ≤ b,
  /// which must be in the structure.
  int block_id(int a, int b) const {
    const auto it = block_index_.find((long long)a * (free_ + 1) + b);
    RAYSLAM_CHECK(a <= b && it != block_index_.end(), "BlockSparseSystem: no block (" << a << ", " << b << ")");
    return it->second;
  }
  /// The free columns (a, b), a ≤ b, of block `id`.
  std::pair<int, int> block_columns(int id) const {
    const Entry& e = blocks_[std::size_t(id)];
    return {e.bi, e.bj};
  }
  /// The block of `id` += M (M: the lower column's rows, the higher column's columns; a diagonal block's upper
  /// triangle is read).
  void add_block(int id, const Block& M) {
    const Entry& e = blocks_[std::size_t(id)];
    for (int c = 0; c < D; ++c)
      for (int r = 0; r < (e.bi == e.bj ? c + 1 : D); ++r) H_.valuePtr()[e.offset[c] + r] += M(r, c);
  }

  /// Pair k of set_structure's `pairs`, (i, j): H_ii += Hii, H_jj += Hjj and H_ij += Hij (i's rows, j's columns),
  /// through the blocks found when the structure was set (no lookups); pinned variables are skipped, and i = j adds
  /// Hii + Hjj + Hij + Hijᵀ to the one diagonal block.
  void add_pair(int k, const Block& Hii, const Block& Hjj, const Block& Hij) {
    const PairBlocks& p = pair_blocks_[std::size_t(k)];
    if (p.ii >= 0 && p.ii == p.jj) {
      add_block(p.ii, Hii + Hjj + Hij + Hij.transpose());
      return;
    }
    if (p.ii >= 0) add_block(p.ii, Hii);
    if (p.jj >= 0) add_block(p.jj, Hjj);
    if (p.ij < 0) return;
    const Entry& e = blocks_[std::size_t(p.ij)];
    for (int c = 0; c < D; ++c)
      for (int r = 0; r < D; ++r) H_.valuePtr()[e.offset[c] + r] += p.swap ? Hij(c, r) : Hij(r, c);
  }

  void add_gradient(int i, const Vec& v) {
    const int a = column(i);
    if (a >= 0) g_.template segment<D>(a * D) += v;
  }

  /// Adds λ·max(diag, floor) to the diagonal (Levenberg–Marquardt) and returns the old diagonal for undo().
  Eigen::VectorXd damp(double lambda, double floor = 1e-6) {
    Eigen::VectorXd old(dim());
    for (int k = 0; k < dim(); ++k) {
      double& d = H_.valuePtr()[diag_[std::size_t(k)]];
      old[k] = d;
      d += lambda * std::max(d, floor);
    }
    return old;
  }
  void undo_damping(const Eigen::VectorXd& old) {
    for (int k = 0; k < dim(); ++k) H_.valuePtr()[diag_[std::size_t(k)]] = old[k];
  }
  /// diag H (dog-leg's scaling).
  Eigen::VectorXd diagonal() const {
    Eigen::VectorXd d(dim());
    for (int k = 0; k < dim(); ++k) d[k] = H_.valuePtr()[diag_[std::size_t(k)]];
    return d;
  }

  /// H·v with the full symmetric H (the driver's model decrease).
  Eigen::VectorXd multiply(const Eigen::VectorXd& v) const { return H_.template selfadjointView<Eigen::Upper>() * v; }

  const Eigen::SparseMatrix<double>& H() const { return H_; }  ///< upper triangle
  const Eigen::VectorXd& g() const { return g_; }

 private:
  struct PairBlocks {  // block ids of a pair's (i, i), (j, j) and (i, j) blocks, −1 where pinned (or i = j)
    int ii = -1, jj = -1, ij = -1;
    bool swap = false;  // i's column after j's: the stored block is (j, i)
  };
  std::vector<PairBlocks> pair_blocks_;
  struct Entry {
    int bi, bj;
    int offset[D];
  };
  std::vector<int> col_of_;
  int free_ = 0;
  std::vector<Entry> blocks_;
  std::unordered_map<long long, int> block_index_;
  std::vector<int> diag_;
  Eigen::SparseMatrix<double> H_;
  Eigen::VectorXd g_;
};

}  // namespace solve
}  // namespace rayslam
