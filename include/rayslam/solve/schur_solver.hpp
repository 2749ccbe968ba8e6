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
/// rows' terms — the same additions in the same order, bit for bit; exec::Cuda (cuda/schur_former.cuh, through
/// rayslam/cuda.cuh) does that on the device. The factorisation and the solves run on the host, except under
/// exec::Cuda with LinearSolverKind::dense, where S is factorised and solved on the device (cuda/dense_cholesky.cuh).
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

/// The terms of S = U − Σ_q Σ_{i ≤ j} W_iq·V_q⁻¹·W_jqᵀ in the order seq adds them (points ascending, then camera
/// pairs ascending), the block of S each lands in, and what else each block adds. Cross blocks are indices into the
/// system's W (cross_begin/cross_end order). A former that sums per block (the device's) groups term_block itself.
struct SchurTerms {
  std::vector<int> term_block;    ///< seq's order: the block each term W_i·V⁻¹·W_jᵀ lands in
  std::vector<int> block_camera;  ///< per block: the free camera a of a diagonal block (a, a) (adds U_a), else −1
  std::vector<int> block_pair;    ///< per block: the system's camera pair k (adds UU_k), else −1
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
  SchurFormer(const Policy& policy, LinearSolverKind) : policy_(policy) {}

  void analyze(const SchurSystem<Dc>&, const SchurTerms&, const BlockSparseSystem<Dc>&) {}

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
      : cameras_(kind), former_(policy, kind) {}

  void analyze(const SchurSystem<Dc>& s) {
    fc_ = s.free_cameras();
    terms_ = SchurTerms();
    if (fc_ == 0) return;
    // S's pattern row by row: camera a's blocks (a, b ≥ a) are its cross blocks' later cameras on the same points
    // (a point's cross blocks are sorted by camera) and its camera pairs — each found once by stamping.
    std::vector<int> point_of(std::size_t(s.num_cross())), cross_list, cross_start;
    std::vector<int> cross_cam(std::size_t(s.num_cross()));
    for (int q = 0; q < s.free_points(); ++q)
      for (int k = s.cross_begin(q); k < s.cross_end(q); ++k) point_of[std::size_t(k)] = q;
    for (int k = 0; k < s.num_cross(); ++k) cross_cam[std::size_t(k)] = s.cross_camera(k);
    group_by_block(cross_cam, fc_, cross_start, cross_list);  // per free camera: its cross blocks, ascending
    std::vector<std::pair<int, int>> pairs;
    for (int k = 0; k < s.num_camera_pairs(); ++k) pairs.push_back(s.camera_pair(k));
    std::vector<int> stamp(std::size_t(fc_), -1);
    for (int a = 0; a < fc_; ++a)
      for (int i = cross_start[std::size_t(a)]; i < cross_start[std::size_t(a) + 1]; ++i) {
        const int k1 = cross_list[std::size_t(i)], q = point_of[std::size_t(k1)];
        for (int k2 = k1 + 1; k2 < s.cross_end(q); ++k2) {
          const int b = s.cross_camera(k2);
          if (stamp[std::size_t(b)] != a) stamp[std::size_t(b)] = a, pairs.push_back({a, b});
        }
      }
    S_.set_structure(fc_, pairs, std::vector<bool>(std::size_t(fc_), false));
    build_terms(s, cross_start, cross_list, point_of);
    if (!on_device()) cameras_.analyze(S_);
    former_.analyze(s, terms_, S_);
  }

  /// Forms and factorises S; false when a point block V_p or S is not positive definite (an unobservable point, a
  /// gauge left free).
  bool factorize(const SchurSystem<Dc>& s) {
    if (fc_ == 0) return invert_point_blocks(s, V_inv_);
    RAYSLAM_CHECK(terms_.cross_camera.size() == std::size_t(s.num_cross()) &&
                      terms_.term_block.size() == expected_terms(s),
                  "SchurSolver: factorize() on a structure analyze() did not see");
    if constexpr (exec::is_device_policy<Policy>::value) {
      if (on_device()) {
        reduced_stale_ = true;
        return former_.form_and_factorize(s, terms_);
      }
    }
    if (!former_.form(s, terms_, V_inv_, blocks_)) return false;
    S_.clear();
    for (std::size_t id = 0; id < blocks_.size(); ++id) S_.add_block(int(id), blocks_[id]);
    return cameras_.factorize(S_);
  }

  /// δ with H·δ = b (b stacked as the system's δ: free cameras, then free points).
  Eigen::VectorXd solve(const SchurSystem<Dc>& s, const Eigen::VectorXd& b) const {
    if constexpr (exec::is_device_policy<Policy>::value) {
      if (on_device() && fc_ > 0) return former_.solve(s, b);
    }
    const int nc = fc_ * Dc;
    Eigen::VectorXd x(nc + s.free_points() * 3);
    if (fc_ > 0) x.head(nc) = cameras_.solve(S_, reduced_rhs(s, V_inv_, b));
    back_substitute_points(s, V_inv_, b, x);
    return x;
  }

  /// The reduced camera system of the last factorize() (upper triangle), for inspection and covariances.
  const BlockSparseSystem<Dc>& reduced() const {
    if constexpr (exec::is_device_policy<Policy>::value) {
      if (reduced_stale_) {  // factorised on the device: S's blocks come back on the first request
        former_.download_blocks(blocks_, S_.num_blocks());
        S_.clear();
        for (std::size_t id = 0; id < blocks_.size(); ++id) S_.add_block(int(id), blocks_[id]);
        reduced_stale_ = false;
      }
    }
    return S_;
  }

 private:
  /// S factorised and solved by the former (on the device) rather than by the host's linear solver.
  bool on_device() const {
    if constexpr (exec::is_device_policy<Policy>::value) return former_.factorizes();
    return false;
  }

  static std::size_t expected_terms(const SchurSystem<Dc>& s) {
    std::size_t n = 0;
    for (int q = 0; q < s.free_points(); ++q) {
      const std::size_t m = std::size_t(s.cross_end(q) - s.cross_begin(q));
      n += m * (m + 1) / 2;
    }
    return n;
  }

  /// The terms in seq's order (points ascending, their camera pairs ascending) with the block each lands in, looked
  /// up per camera row: a's blocks in a table over the cameras, each cross block of a writing its terms' blocks.
  void build_terms(const SchurSystem<Dc>& s, const std::vector<int>& cross_start, const std::vector<int>& cross_list,
                   const std::vector<int>& point_of) {
    SchurTerms& t = terms_;
    const int nb = S_.num_blocks();
    t.cross_camera.resize(std::size_t(s.num_cross()));
    t.cross_first_term.resize(std::size_t(s.num_cross()));
    std::size_t n = 0;
    for (int q = 0; q < s.free_points(); ++q)
      for (int k1 = s.cross_begin(q); k1 < s.cross_end(q); ++k1) {
        t.cross_camera[std::size_t(k1)] = s.cross_camera(k1);
        t.cross_first_term[std::size_t(k1)] = int(n);
        n += std::size_t(s.cross_end(q) - k1);
      }
    t.term_block.resize(n);
    std::vector<int> id_of(std::size_t(fc_), -1);  // row a's block ids by their column, valid for row a's columns
    for (int a = 0; a < fc_; ++a) {
      id_of[std::size_t(a)] = S_.block_id(a, a);
      for (int i = cross_start[std::size_t(a)]; i < cross_start[std::size_t(a) + 1]; ++i) {
        const int k1 = cross_list[std::size_t(i)], q = point_of[std::size_t(k1)];
        int term = t.cross_first_term[std::size_t(k1)];
        t.term_block[std::size_t(term++)] = id_of[std::size_t(a)];
        for (int k2 = k1 + 1; k2 < s.cross_end(q); ++k2) {
          const int b = s.cross_camera(k2);
          if (id_of[std::size_t(b)] < 0 || S_.block_columns(id_of[std::size_t(b)]).first != a)
            id_of[std::size_t(b)] = S_.block_id(a, b);
          t.term_block[std::size_t(term++)] = id_of[std::size_t(b)];
        }
      }
      id_of[std::size_t(a)] = -1;
    }
    t.block_camera.assign(std::size_t(nb), -1);
    t.block_pair.assign(std::size_t(nb), -1);
    for (int a = 0; a < fc_; ++a) t.block_camera[std::size_t(S_.block_id(a, a))] = a;
    for (int k = 0; k < s.num_camera_pairs(); ++k)
      t.block_pair[std::size_t(S_.block_id(s.camera_pair(k).first, s.camera_pair(k).second))] = k;
  }

  int fc_ = 0;
  SchurTerms terms_;
  mutable std::vector<Eigen::Matrix<double, Dc, Dc>> blocks_;
  mutable BlockSparseSystem<Dc> S_;
  mutable bool reduced_stale_ = false;
  LinearSolver cameras_;
  mutable SchurFormer<Policy, Dc> former_;  // (its device solve keeps device buffers: solve() is const)
  std::vector<Eigen::Matrix3d> V_inv_;
};

}  // namespace solve
}  // namespace rayslam
