#pragma once
/// \file schur_system.hpp
/// The normal equations of a two-kind problem — C cameras of Dc degrees of freedom and P points of 3 — in the block
/// form bundle adjustment has:
///   H = [ U   W ]     U: camera blocks (block-diagonal, plus any camera–camera couplings: priors, rigs, inertia),
///       [ Wᵀ  V ]     V: one 3×3 block per point (points couple only through cameras),
///                     W: one Dc×3 block per (camera, point) pair that some observation links,
/// over the free variables (pinned cameras and points drop out: the gauge, a local window's boundary). Variables are
/// numbered cameras first (0 … C−1), then points (C … C+P−1); the stacked step δ is the free cameras' then the free
/// points'. A linear system for the driver (problem.hpp); schur_solver.hpp eliminates V.
#include <algorithm>
#include <unordered_map>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "rayslam/core/cholesky.hpp"
#include "rayslam/core/error.hpp"
#include "rayslam/core/hd.hpp"
#include "rayslam/core/scalar.hpp"

namespace rayslam {
namespace solve {

template <int Dc>
class SchurSystem {
 public:
  using CameraBlock = Eigen::Matrix<double, Dc, Dc>;
  using CrossBlock = Eigen::Matrix<double, Dc, 3>;
  using PointBlock = Eigen::Matrix3d;
  using CameraVec = Eigen::Matrix<double, Dc, 1>;
  static constexpr int camera_dof = Dc;

  /// `links`: the (camera, point) pairs observations connect (any order, duplicates allowed); `camera_pairs`: extra
  /// camera–camera couplings; `fixed_cameras` / `fixed_points`: pinned variables (sizes C and P).
  void set_structure(int num_cameras, int num_points, const std::vector<std::pair<int, int>>& links,
                     const std::vector<std::pair<int, int>>& camera_pairs, const std::vector<bool>& fixed_cameras,
                     const std::vector<bool>& fixed_points) {
    RAYSLAM_CHECK(num_cameras >= 0 && num_points >= 0, "SchurSystem: negative variable count");
    RAYSLAM_CHECK(int(fixed_cameras.size()) == num_cameras && int(fixed_points.size()) == num_points,
                  "SchurSystem: " << fixed_cameras.size() << " / " << fixed_points.size() << " fixed flags for "
                                  << num_cameras << " cameras and " << num_points << " points");
    C_ = num_cameras, P_ = num_points;
    cam_col_.assign(std::size_t(C_), -1);
    pt_col_.assign(std::size_t(P_), -1);
    fc_ = fp_ = 0;
    for (int i = 0; i < C_; ++i)
      if (!fixed_cameras[std::size_t(i)]) cam_col_[std::size_t(i)] = fc_++;
    for (int p = 0; p < P_; ++p)
      if (!fixed_points[std::size_t(p)]) pt_col_[std::size_t(p)] = fp_++;
    U_.assign(std::size_t(fc_), CameraBlock::Zero());
    V_.assign(std::size_t(fp_), PointBlock::Zero());
    // Camera–camera blocks above the diagonal, keyed (a, b) with a < b in free columns.
    uu_index_.clear();
    UU_.clear();
    uu_pairs_.clear();
    for (const auto& cp : camera_pairs) {
      check_camera(cp.first), check_camera(cp.second);
      int a = cam_col_[std::size_t(cp.first)], b = cam_col_[std::size_t(cp.second)];
      if (a < 0 || b < 0 || a == b) continue;
      if (a > b) std::swap(a, b);
      if (uu_index_.emplace(key(a, b, fc_), int(UU_.size())).second) {
        UU_.push_back(CameraBlock::Zero());
        uu_pairs_.push_back({a, b});
      }
    }
    // Cross blocks, grouped by point (the Schur complement walks each point's cameras), each point's cameras
    // ascending and once: the links bucketed by point (a counting sort), then each point's short list sorted.
    std::vector<int> start(std::size_t(fp_) + 1, 0);
    for (const auto& l : links) {
      check_camera(l.first);
      RAYSLAM_CHECK(l.second >= 0 && l.second < P_, "SchurSystem: point " << l.second << " outside " << P_);
      const int a = cam_col_[std::size_t(l.first)], p = pt_col_[std::size_t(l.second)];
      if (a >= 0 && p >= 0) ++start[std::size_t(p) + 1];
    }
    for (int p = 0; p < fp_; ++p) start[std::size_t(p) + 1] += start[std::size_t(p)];
    std::vector<int> cams(static_cast<std::size_t>(start.back())), next(start.begin(), start.end() - 1);
    for (const auto& l : links) {
      const int a = cam_col_[std::size_t(l.first)], p = pt_col_[std::size_t(l.second)];
      if (a >= 0 && p >= 0) cams[std::size_t(next[std::size_t(p)]++)] = a;
    }
    point_start_.assign(std::size_t(fp_) + 1, 0);
    cross_camera_.clear();
    for (int p = 0; p < fp_; ++p) {
      const auto b = cams.begin() + start[std::size_t(p)], e = cams.begin() + start[std::size_t(p) + 1];
      std::sort(b, e);
      cross_camera_.insert(cross_camera_.end(), b, std::unique(b, e));
      point_start_[std::size_t(p) + 1] = int(cross_camera_.size());
    }
    W_.assign(cross_camera_.size(), CrossBlock::Zero());
    g_.setZero(dim());
  }

  int num_cameras() const { return C_; }
  int num_points() const { return P_; }
  int free_cameras() const { return fc_; }
  int free_points() const { return fp_; }
  int dim() const { return fc_ * Dc + fp_ * 3; }
  /// Free column of camera i / point p, or −1 when pinned.
  int camera_column(int i) const { return cam_col_[std::size_t(i)]; }
  int point_column(int p) const { return pt_col_[std::size_t(p)]; }
  /// First row of variable v (cameras 0 … C−1, then points) in δ, or −1 when it is pinned.
  int offset(int v) const {
    if (v < C_) {
      const int a = camera_column(v);
      return a < 0 ? -1 : a * Dc;
    }
    const int p = point_column(v - C_);
    return p < 0 ? -1 : fc_ * Dc + p * 3;
  }

  void clear() {
    std::fill(U_.begin(), U_.end(), CameraBlock::Zero());
    std::fill(UU_.begin(), UU_.end(), CameraBlock::Zero());
    std::fill(V_.begin(), V_.end(), PointBlock::Zero());
    std::fill(W_.begin(), W_.end(), CrossBlock::Zero());
    g_.setZero();
  }

  /// U_ij += M (camera i's rows, camera j's columns; i ≠ j needs a camera pair in the structure).
  void add_cameras(int i, int j, const CameraBlock& M) {
    const int a = camera_column(i), b = camera_column(j);
    if (a < 0 || b < 0) return;
    if (a == b) {
      U_[std::size_t(a)] += M;
      return;
    }
    const auto it = uu_index_.find(key(std::min(a, b), std::max(a, b), fc_));
    RAYSLAM_CHECK(it != uu_index_.end(), "SchurSystem: cameras " << i << " and " << j << " are not coupled");
    UU_[std::size_t(it->second)] += a < b ? M : CameraBlock(M.transpose());
  }
  /// V_p += M.
  void add_point(int p, const PointBlock& M) {
    const int q = point_column(p);
    if (q >= 0) V_[std::size_t(q)] += M;
  }
  /// W_ip += M (camera i's rows, point p's columns; the pair must be one of the structure's links).
  void add_cross(int i, int p, const CrossBlock& M) {
    const int a = camera_column(i), q = point_column(p);
    if (a < 0 || q < 0) return;
    W_[std::size_t(cross_index(a, q))] += M;
  }
  /// The index of W_ip for repeated assembly (−1 when camera i or point p is pinned); add_cross_at(k, M): W_k += M.
  int cross_id(int i, int p) const {
    const int a = camera_column(i), q = point_column(p);
    return a < 0 || q < 0 ? -1 : cross_index(a, q);
  }
  void add_cross_at(int k, const CrossBlock& M) {
    if (k >= 0) W_[std::size_t(k)] += M;
  }
  void add_camera_gradient(int i, const CameraVec& v) {
    const int a = camera_column(i);
    if (a >= 0) g_.template segment<Dc>(a * Dc) += v;
  }
  void add_point_gradient(int p, const Eigen::Vector3d& v) {
    const int q = point_column(p);
    if (q >= 0) g_.template segment<3>(fc_ * Dc + q * 3) += v;
  }

  /// Adds λ·max(diag, floor) to the diagonal of U and V (Levenberg–Marquardt); returns the old diagonal for undo.
  Eigen::VectorXd damp(double lambda, double floor = 1e-6) {
    Eigen::VectorXd old(dim());
    int k = 0;
    for (auto& B : U_)
      for (int r = 0; r < Dc; ++r, ++k) old[k] = B(r, r), B(r, r) += lambda * std::max(B(r, r), floor);
    for (auto& B : V_)
      for (int r = 0; r < 3; ++r, ++k) old[k] = B(r, r), B(r, r) += lambda * std::max(B(r, r), floor);
    return old;
  }
  void undo_damping(const Eigen::VectorXd& old) {
    int k = 0;
    for (auto& B : U_)
      for (int r = 0; r < Dc; ++r) B(r, r) = old[k++];
    for (auto& B : V_)
      for (int r = 0; r < 3; ++r) B(r, r) = old[k++];
  }
  /// diag H: U's blocks, then V's (dog-leg's scaling).
  Eigen::VectorXd diagonal() const {
    Eigen::VectorXd d(dim());
    int k = 0;
    for (const auto& B : U_)
      for (int r = 0; r < Dc; ++r) d[k++] = B(r, r);
    for (const auto& B : V_)
      for (int r = 0; r < 3; ++r) d[k++] = B(r, r);
    return d;
  }

  /// H·v with the full symmetric H.
  Eigen::VectorXd multiply(const Eigen::VectorXd& v) const {
    Eigen::VectorXd out = Eigen::VectorXd::Zero(dim());
    const int pc = fc_ * Dc;
    for (int a = 0; a < fc_; ++a) out.template segment<Dc>(a * Dc) += U_[std::size_t(a)] * v.template segment<Dc>(a * Dc);
    for (std::size_t k = 0; k < UU_.size(); ++k) {
      const int a = uu_pairs_[k].first, b = uu_pairs_[k].second;
      out.template segment<Dc>(a * Dc) += UU_[k] * v.template segment<Dc>(b * Dc);
      out.template segment<Dc>(b * Dc) += UU_[k].transpose() * v.template segment<Dc>(a * Dc);
    }
    for (int q = 0; q < fp_; ++q) {
      const auto vp = v.template segment<3>(pc + q * 3);
      out.template segment<3>(pc + q * 3) += V_[std::size_t(q)] * vp;
      for (int k = point_start_[std::size_t(q)]; k < point_start_[std::size_t(q) + 1]; ++k) {
        const int a = cross_camera_[std::size_t(k)];
        out.template segment<Dc>(a * Dc) += W_[std::size_t(k)] * vp;
        out.template segment<3>(pc + q * 3) += W_[std::size_t(k)].transpose() * v.template segment<Dc>(a * Dc);
      }
    }
    return out;
  }

  const Eigen::VectorXd& g() const { return g_; }
  /// Writable storage for assemblers that sum every block themselves (ba/bundle_evaluator.hpp's parallel and
  /// device paths): U (free cameras), V (free points) and W (cross_begin/cross_end order) as contiguous blocks,
  /// g as the stacked δ.
  CameraBlock* U_blocks() { return U_.data(); }
  PointBlock* V_blocks() { return V_.data(); }
  CrossBlock* W_blocks() { return W_.data(); }
  int num_cross() const { return int(W_.size()); }
  double* g_data() { return g_.data(); }
  // Block access for the Schur solver (free columns).
  const CameraBlock& U(int a) const { return U_[std::size_t(a)]; }
  int num_camera_pairs() const { return int(UU_.size()); }
  std::pair<int, int> camera_pair(int k) const { return uu_pairs_[std::size_t(k)]; }
  const CameraBlock& UU(int k) const { return UU_[std::size_t(k)]; }
  const PointBlock& V(int q) const { return V_[std::size_t(q)]; }
  /// The cross blocks of free point q: indices [begin, end) into W / cross_camera.
  int cross_begin(int q) const { return point_start_[std::size_t(q)]; }
  int cross_end(int q) const { return point_start_[std::size_t(q) + 1]; }
  int cross_camera(int k) const { return cross_camera_[std::size_t(k)]; }
  const CrossBlock& W(int k) const { return W_[std::size_t(k)]; }

 private:
  static long long key(int a, int b, int n) { return (long long)a * (n + 1) + b; }
  void check_camera(int i) const {
    RAYSLAM_CHECK(i >= 0 && i < C_, "SchurSystem: camera " << i << " outside " << C_);
  }
  int cross_index(int a, int q) const {
    const int* begin = cross_camera_.data() + point_start_[std::size_t(q)];
    const int* end = cross_camera_.data() + point_start_[std::size_t(q) + 1];
    const int* it = std::lower_bound(begin, end, a);
    RAYSLAM_CHECK(it != end && *it == a, "SchurSystem: free camera " << a << " and free point " << q << " are not linked");
    return int(it - cross_camera_.data());
  }

  int C_ = 0, P_ = 0, fc_ = 0, fp_ = 0;
  std::vector<int> cam_col_, pt_col_;
  std::vector<CameraBlock> U_, UU_;
  std::vector<std::pair<int, int>> uu_pairs_;
  std::unordered_map<long long, int> uu_index_;
  std::vector<PointBlock> V_;
  std::vector<int> point_start_, cross_camera_;
  std::vector<CrossBlock> W_;
  Eigen::VectorXd g_;
};

/// The Schur complement's point-side steps, shared by the direct and the iterative solvers:
/// V_p⁻¹ per free point (false when a block is not positive definite: an unobservable point), the reduced right-hand
/// side b_c − W·V⁻¹·b_p, and the back-substitution δp = V⁻¹·(b_p − Wᵀ·δc) into x (whose camera part is set).
/// Groups items by the block each belongs to (block_of[k], −1: none, left out), keeping item order within a block:
/// block b's items are out[begin[b] … begin[b + 1]) (a counting sort; compressed rows).
inline void group_by_block(const std::vector<int>& block_of, int blocks, std::vector<int>& begin,
                           std::vector<int>& out) {
  begin.assign(std::size_t(blocks) + 1, 0);
  for (int b : block_of)
    if (b >= 0) ++begin[std::size_t(b) + 1];
  for (int b = 0; b < blocks; ++b) begin[std::size_t(b) + 1] += begin[std::size_t(b)];
  out.resize(std::size_t(begin[std::size_t(blocks)]));
  std::vector<int> next(begin.begin(), begin.end() - 1);
  for (std::size_t k = 0; k < block_of.size(); ++k)
    if (block_of[k] >= 0) out[std::size_t(next[std::size_t(block_of[k])]++)] = int(k);
}

/// V⁻¹ of one point block; false when V is not positive definite (core/cholesky.hpp: device-callable, where Eigen's
/// LDLT does not even compile in translation units built by nvcc).
RAYSLAM_HD inline bool point_inverse(const Eigen::Matrix3d& V, Eigen::Matrix3d& V_inv) {
  return spd_inverse(V, V_inv) && sm::all_finite(V_inv);
}

template <int Dc>
bool invert_point_blocks(const SchurSystem<Dc>& s, std::vector<Eigen::Matrix3d>& V_inv) {
  V_inv.resize(std::size_t(s.free_points()));
  for (int q = 0; q < s.free_points(); ++q)
    if (!point_inverse(s.V(q), V_inv[std::size_t(q)])) return false;
  return true;
}

template <int Dc>
Eigen::VectorXd reduced_rhs(const SchurSystem<Dc>& s, const std::vector<Eigen::Matrix3d>& V_inv,
                            const Eigen::VectorXd& b) {
  const int nc = s.free_cameras() * Dc;
  Eigen::VectorXd rc = b.head(nc);
  for (int q = 0; q < s.free_points(); ++q) {
    const Eigen::Vector3d vb = V_inv[std::size_t(q)] * b.template segment<3>(nc + 3 * q);
    for (int k = s.cross_begin(q); k < s.cross_end(q); ++k)
      rc.template segment<Dc>(Dc * s.cross_camera(k)) -= s.W(k) * vb;
  }
  return rc;
}

template <int Dc>
void back_substitute_points(const SchurSystem<Dc>& s, const std::vector<Eigen::Matrix3d>& V_inv,
                            const Eigen::VectorXd& b, Eigen::VectorXd& x) {
  const int nc = s.free_cameras() * Dc;
  for (int q = 0; q < s.free_points(); ++q) {
    Eigen::Vector3d r = b.template segment<3>(nc + 3 * q);
    for (int k = s.cross_begin(q); k < s.cross_end(q); ++k)
      r -= s.W(k).transpose() * x.template segment<Dc>(Dc * s.cross_camera(k));
    x.template segment<3>(nc + 3 * q) = V_inv[std::size_t(q)] * r;
  }
}

}  // namespace solve
}  // namespace rayslam
