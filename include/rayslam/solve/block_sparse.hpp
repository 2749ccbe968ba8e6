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
    std::vector<Eigen::Triplet<double>> trip;
    auto add_block = [&](int bi, int bj) {  // free block columns, bi ≤ bj
      const long long key = (long long)bi * (free + 1) + bj;
      if (block_index_.count(key)) return;
      block_index_[key] = int(blocks_.size());
      blocks_.push_back({bi, bj, {}});
      for (int c = 0; c < D; ++c)
        for (int r = 0; r < D; ++r)
          if (bi != bj || r <= c) trip.emplace_back(bi * D + r, bj * D + c, 0.0);
    };
    for (int i = 0; i < free; ++i) add_block(i, i);
    pair_blocks_.clear();
    pair_blocks_.reserve(pairs.size());
    for (const auto& p : pairs) {
      RAYSLAM_CHECK(p.first >= 0 && p.first < n && p.second >= 0 && p.second < n,
                    "BlockSparseSystem: pair (" << p.first << ", " << p.second << ") outside " << n << " variables");
      const int a = col_of_[std::size_t(p.first)], b = col_of_[std::size_t(p.second)];
      PairBlocks pb;
      pb.ii = a < 0 ? -1 : block_index_.at((long long)a * (free + 1) + a);
      pb.jj = b < 0 ? -1 : block_index_.at((long long)b * (free + 1) + b);
      pb.swap = a > b;
      pair_blocks_.push_back(pb);
      if (a < 0 || b < 0 || a == b) continue;
      add_block(std::min(a, b), std::max(a, b));
      pair_blocks_.back().ij = block_index_.at((long long)std::min(a, b) * (free + 1) + std::max(a, b));
    }
    H_.resize(free * D, free * D);
    H_.setFromTriplets(trip.begin(), trip.end());
    H_.makeCompressed();
    // Offsets: the first stored row of each block in each of its columns (rows of a block are contiguous).
    for (auto& b : blocks_) {
      for (int c = 0; c < D; ++c) {
        const int col = b.bj * D + c;
        const int* rows = H_.innerIndexPtr() + H_.outerIndexPtr()[col];
        const int len = H_.outerIndexPtr()[col + 1] - H_.outerIndexPtr()[col];
        const int* it = std::lower_bound(rows, rows + len, b.bi * D);
        b.offset[c] = H_.outerIndexPtr()[col] + int(it - rows);
      }
    }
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
