#pragma once
/// \file schur_solver.hpp
/// The linear solver for schur_system.hpp's normal equations by the Schur complement on the points (the reduced
/// camera system of bundle adjustment; Triggs et al., "Bundle Adjustment — A Modern Synthesis", §6.1):
///   S = U − W·V⁻¹·Wᵀ,   S·δc = b_c − W·V⁻¹·b_p,   δp = V⁻¹·(b_p − Wᵀ·δc),
/// V block-diagonal (3×3 per point), so V⁻¹ is per point and S couples exactly the cameras that share a point (or a
/// camera–camera block). S is held in block_sparse.hpp's system and factorised by linear_solver.hpp (CHOLMOD, Eigen's
/// LDLᵀ or dense); its pattern — and the symbolic factorisation — is fixed in analyze().
///
/// Policy: where S is formed. exec::Seq walks the points and adds each camera pair's term W_i·V⁻¹·W_jᵀ into its
/// block; exec::Par splits S's block rows among the pool, each task walking the points in the same order for its
/// rows' terms — the same additions in the same order, bit for bit; exec::Cuda (cuda/bundle.cuh, through rayslam/cuda.cuh) does that on the device. The
/// factorisation and the solves run on the host under every policy.
#include <algorithm>
#include <type_traits>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "rayslam/exec/policy.hpp"
#include "rayslam/solve/block_sparse.hpp"
#include "rayslam/solve/linear_solver.hpp"
#include "rayslam/solve/schur_system.hpp"

namespace rayslam {
namespace solve {

/// The terms of S = U − Σ_q Σ_{i ≤ j} W_iq·V_q⁻¹·W_jqᵀ, grouped by the block of S they land in, each block's terms in
/// the order seq adds them (points ascending, then camera pairs ascending). Cross blocks are indices into the
/// system's W (cross_begin/cross_end order).
struct SchurTerms {
  std::vector<int> term_block;              ///< seq's order: the block each term lands in
  std::vector<int> term_first, term_second;  ///< the term's cross blocks i, j (W_i·V⁻¹·W_jᵀ)
  std::vector<int> block_begin, block_terms;  ///< per block of S: its terms, ascending
  std::vector<int> block_camera;  ///< per block: the free camera a of a diagonal block (a, a) (adds U_a), else −1
  std::vector<int> block_pair;    ///< per block: the system's camera pair k (adds UU_k), else −1
  std::vector<int> cross_point;   ///< per cross block: its free point
  std::vector<int> cross_camera;  ///< per cross block: its free camera
  std::vector<int> cross_first_term;  ///< per cross block i: its first term (i, i) in seq's order
};

/// Forms S's blocks and V⁻¹ under a host policy (a device policy specialises it).
template <class Policy, int Dc>
class SchurFormer {
  static_assert(!exec::is_device_policy<Policy>::value,
                "SchurSolver on a device policy: include rayslam/cuda.cuh for exec::Cuda");

 public:
  using Block = Eigen::Matrix<double, Dc, Dc>;
  explicit SchurFormer(const Policy& policy) : policy_(policy) {}

  void analyze(const SchurSystem<Dc>&, const SchurTerms&) {}

  /// V_inv and every block of S; false when a point block is not positive definite.
  bool form(const SchurSystem<Dc>& s, const SchurTerms& t, std::vector<Eigen::Matrix3d>& V_inv,
            std::vector<Block>& blocks) {
    blocks.resize(t.block_camera.size());
    if constexpr (std::is_same<Policy, exec::Seq>::value) {
      if (!invert_point_blocks(s, V_inv)) return false;
      std::fill(blocks.begin(), blocks.end(), Block::Zero());
      for (std::size_t id = 0; id < blocks.size(); ++id) add_camera_blocks(s, t, int(id), blocks[id]);
      // Each term touches one contiguous block; Y = W_i·V⁻¹ once per cross block.
      std::size_t n = 0;
      for (int q = 0; q < s.free_points(); ++q)
        for (int k1 = s.cross_begin(q); k1 < s.cross_end(q); ++k1) {
          const Eigen::Matrix<double, Dc, 3> Y = s.W(k1).lazyProduct(V_inv[std::size_t(q)]);
          for (int k2 = k1; k2 < s.cross_end(q); ++k2)  // cameras ascending: the upper triangle and the diagonal
            blocks[std::size_t(t.term_block[n++])].noalias() -= Y.lazyProduct(s.W(k2).transpose());
        }
      return true;
    } else {
      V_inv.resize(std::size_t(s.free_points()));
      ok_.assign(std::size_t(s.free_points()), 1);
      exec::for_each_index(policy_, s.free_points(), [&](std::ptrdiff_t q) {
        ok_[std::size_t(q)] = point_inverse(s.V(int(q)), V_inv[std::size_t(q)]);
      });
      for (char ok : ok_)
        if (!ok) return false;
      exec::for_each_index(policy_, std::ptrdiff_t(blocks.size()), [&](std::ptrdiff_t id) {
        blocks[std::size_t(id)].setZero();
        add_camera_blocks(s, t, int(id), blocks[std::size_t(id)]);
      });
      // Each task owns the blocks of a range of S's block rows (the lower camera of a term's pair, the camera of its
      // first cross block) and walks the points in seq's order: every block gets seq's additions in seq's order.
      const std::vector<int>& row_of = t.cross_camera;
      policy_.blocks(s.free_cameras(), [&](int, std::ptrdiff_t a0, std::ptrdiff_t a1) {
        for (int q = 0; q < s.free_points(); ++q)
          for (int k1 = s.cross_begin(q); k1 < s.cross_end(q); ++k1) {
            if (row_of[std::size_t(k1)] < a0 || row_of[std::size_t(k1)] >= a1) continue;
            const Eigen::Matrix<double, Dc, 3> Y = s.W(k1).lazyProduct(V_inv[std::size_t(q)]);
            int n = t.cross_first_term[std::size_t(k1)];
            for (int k2 = k1; k2 < s.cross_end(q); ++k2)
              blocks[std::size_t(t.term_block[std::size_t(n++)])].noalias() -= Y.lazyProduct(s.W(k2).transpose());
          }
      });
      return true;
    }
  }

 private:
  static void add_camera_blocks(const SchurSystem<Dc>& s, const SchurTerms& t, int id, Block& B) {
    if (t.block_camera[std::size_t(id)] >= 0) B += s.U(t.block_camera[std::size_t(id)]);
    if (t.block_pair[std::size_t(id)] >= 0) B += s.UU(t.block_pair[std::size_t(id)]);
  }

  Policy policy_;
  std::vector<char> ok_;
};

template <int Dc, class Policy = exec::Seq>
class SchurSolver {
 public:
  explicit SchurSolver(LinearSolverKind kind = default_linear_solver(), const Policy& policy = Policy())
      : cameras_(kind), former_(policy) {}

  void analyze(const SchurSystem<Dc>& s) {
    fc_ = s.free_cameras();
    terms_ = SchurTerms();
    if (fc_ == 0) return;
    std::vector<std::pair<int, int>> pairs;
    for (int k = 0; k < s.num_camera_pairs(); ++k) pairs.push_back(s.camera_pair(k));
    for (int q = 0; q < s.free_points(); ++q)
      for (int k1 = s.cross_begin(q); k1 < s.cross_end(q); ++k1)
        for (int k2 = k1 + 1; k2 < s.cross_end(q); ++k2) pairs.push_back({s.cross_camera(k1), s.cross_camera(k2)});
    S_.set_structure(fc_, pairs, std::vector<bool>(std::size_t(fc_), false));
    build_terms(s);
    cameras_.analyze(S_);
    former_.analyze(s, terms_);
  }

  /// Forms and factorises S; false when a point block V_p or S is not positive definite (an unobservable point, a
  /// gauge left free).
  bool factorize(const SchurSystem<Dc>& s) {
    if (fc_ == 0) return invert_point_blocks(s, V_inv_);
    RAYSLAM_CHECK(terms_.cross_point.size() == std::size_t(s.num_cross()) &&
                      terms_.term_block.size() == expected_terms(s),
                  "SchurSolver: factorize() on a structure analyze() did not see");
    if (!former_.form(s, terms_, V_inv_, blocks_)) return false;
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

  void build_terms(const SchurSystem<Dc>& s) {
    SchurTerms& t = terms_;
    const int nb = S_.num_blocks();
    t.cross_point.assign(std::size_t(s.num_cross()), -1);
    t.cross_camera.assign(std::size_t(s.num_cross()), -1);
    t.cross_first_term.assign(std::size_t(s.num_cross()), -1);
    for (int q = 0; q < s.free_points(); ++q)
      for (int k1 = s.cross_begin(q); k1 < s.cross_end(q); ++k1) {
        t.cross_point[std::size_t(k1)] = q;
        t.cross_camera[std::size_t(k1)] = s.cross_camera(k1);
        t.cross_first_term[std::size_t(k1)] = int(t.term_block.size());
        for (int k2 = k1; k2 < s.cross_end(q); ++k2) {
          t.term_block.push_back(S_.block_id(s.cross_camera(k1), s.cross_camera(k2)));
          t.term_first.push_back(k1);
          t.term_second.push_back(k2);
        }
      }
    group_by_block(t.term_block, nb, t.block_begin, t.block_terms);
    t.block_camera.assign(std::size_t(nb), -1);
    t.block_pair.assign(std::size_t(nb), -1);
    for (int a = 0; a < fc_; ++a) t.block_camera[std::size_t(S_.block_id(a, a))] = a;
    for (int k = 0; k < s.num_camera_pairs(); ++k)
      t.block_pair[std::size_t(S_.block_id(s.camera_pair(k).first, s.camera_pair(k).second))] = k;
  }

  int fc_ = 0;
  SchurTerms terms_;
  std::vector<Eigen::Matrix<double, Dc, Dc>> blocks_;
  BlockSparseSystem<Dc> S_;
  LinearSolver cameras_;
  SchurFormer<Policy, Dc> former_;
  std::vector<Eigen::Matrix3d> V_inv_;
};

}  // namespace solve
}  // namespace rayslam
