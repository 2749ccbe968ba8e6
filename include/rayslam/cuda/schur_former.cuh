#pragma once
/// \file schur_former.cuh
/// The reduced camera system S = U − W·V⁻¹·Wᵀ of solve/schur_solver.hpp under exec::Cuda: the system's U, V, W (and
/// camera pairs) uploaded, V⁻¹ per point, Y = W·V⁻¹ per cross block, then one thread per entry of S summing its
/// block's terms in seq's order (SchurTerms), so that S differs from seq's only by the device's fused multiply–adds.
/// With LinearSolverKind::cholmod_* / eigen_ldlt S comes back to the host's factorisation; with
/// LinearSolverKind::dense it is scattered into a dense matrix on the device and factorised there
/// (cuda/dense_cholesky.cuh), and the whole step — reduced right-hand side, camera solve, the points'
/// back-substitution — is computed there too: only b and δ cross PCIe.
#include <cstddef>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "rayslam/cuda/dense_cholesky.cuh"
#include "rayslam/cuda/runtime.cuh"
#include "rayslam/solve/block_sparse.hpp"
#include "rayslam/solve/linear_solver.hpp"
#include "rayslam/solve/schur_solver.hpp"
#include "rayslam/solve/schur_system.hpp"

namespace rayslam {
namespace cuda {
namespace kernels {

/// V_q⁻¹ per free point (point_inverse, the host's function); *bad = 1 when one is not positive definite.
template <int Unused = 0>  // (a template: defined in every translation unit that includes it)
__global__ void schur_point_inverse(const Eigen::Matrix3d* V, int points, Eigen::Matrix3d* V_inv, int* bad) {
  const int q = blockIdx.x * blockDim.x + threadIdx.x;
  if (q < points && !solve::point_inverse(V[q], V_inv[q])) atomicExch(bad, 1);
}

/// Y_k = W_k·V_q⁻¹ per cross block k of point q, one thread per entry (i, m); each entry summed over l in order.
template <int Dc>
__global__ void schur_y(const Eigen::Matrix<double, Dc, 3>* W, const Eigen::Matrix3d* V_inv, const int* cross_point,
                        int cross, Eigen::Matrix<double, Dc, 3>* Y) {
  const long long id = blockIdx.x * (long long)blockDim.x + threadIdx.x;
  if (id >= (long long)cross * Dc * 3) return;
  const int k = int(id / (Dc * 3)), e = int(id % (Dc * 3)), i = e % Dc, m = e / Dc;
  const Eigen::Matrix3d& Vi = V_inv[cross_point[k]];
  double acc = 0;
  for (int l = 0; l < 3; ++l) acc += W[k](i, l) * Vi(l, m);
  Y[k](i, m) = acc;
}

/// Block b of S, entry (i, j): U_a (diagonal blocks) + UU_k (camera pairs) − Σ_terms Y_first·W_secondᵀ, the terms in
/// seq's order.
template <int Dc>
__global__ void schur_blocks(const Eigen::Matrix<double, Dc, Dc>* U, const Eigen::Matrix<double, Dc, Dc>* UU,
                             const Eigen::Matrix<double, Dc, 3>* W, const Eigen::Matrix<double, Dc, 3>* Y,
                             const int* block_begin, const int* block_terms, const int* block_camera,
                             const int* block_pair, const int* term_first, const int* term_second, int blocks,
                             Eigen::Matrix<double, Dc, Dc>* S) {
  const long long id = blockIdx.x * (long long)blockDim.x + threadIdx.x;
  if (id >= (long long)blocks * Dc * Dc) return;
  const int b = int(id / (Dc * Dc)), e = int(id % (Dc * Dc)), i = e % Dc, j = e / Dc;
  double acc = 0;
  if (block_camera[b] >= 0) acc += U[block_camera[b]](i, j);
  if (block_pair[b] >= 0) acc += UU[block_pair[b]](i, j);
  for (int t = block_begin[b]; t < block_begin[b + 1]; ++t) {
    const int n = block_terms[t];
    const Eigen::Matrix<double, Dc, 3>& Yf = Y[term_first[n]];
    const Eigen::Matrix<double, Dc, 3>& Ws = W[term_second[n]];
    double p = 0;
    for (int m = 0; m < 3; ++m) p += Yf(i, m) * Ws(j, m);
    acc -= p;
  }
  S[b](i, j) = acc;
}

/// S's blocks into the lower triangle of a dense column-major matrix: block b couples free cameras
/// (block_row[b] ≤ block_col[b]) with block_row's rows; its entry (i, j) is A(col·Dc + j, row·Dc + i).
template <int Dc>
__global__ void schur_dense_scatter(const Eigen::Matrix<double, Dc, Dc>* S, const int* block_row,
                                    const int* block_col, int blocks, double* A, std::size_t ld) {
  const long long id = blockIdx.x * (long long)blockDim.x + threadIdx.x;
  if (id >= (long long)blocks * Dc * Dc) return;
  const int b = int(id / (Dc * Dc)), e = int(id % (Dc * Dc)), i = e % Dc, j = e / Dc;
  const std::size_t r = std::size_t(block_col[b]) * Dc + j, c = std::size_t(block_row[b]) * Dc + i;
  if (r >= c) A[c * ld + r] = S[b](i, j);  // a diagonal block's upper triangle is the part read (i ≤ j)
}

/// The reduced right-hand side's point terms: t_q = V_q⁻¹·b_q per free point (b_p: the point part of b).
template <int Unused = 0>
__global__ void schur_point_rhs(const Eigen::Matrix3d* V_inv, const double* b_p, int points, double* t) {
  const int q = blockIdx.x * blockDim.x + threadIdx.x;
  if (q >= points) return;
  const Eigen::Vector3d v = V_inv[q] * Eigen::Vector3d(b_p[3 * q], b_p[3 * q + 1], b_p[3 * q + 2]);
  for (int m = 0; m < 3; ++m) t[3 * q + m] = v[m];
}

/// The reduced right-hand side r = b_c − W·V⁻¹·b_p, one thread per camera entry (a, i), summed over the camera's
/// cross blocks in order.
template <int Dc>
__global__ void schur_reduced_rhs(const Eigen::Matrix<double, Dc, 3>* W, const double* t, const int* camera_begin,
                                  const int* camera_cross, const int* cross_point, const double* b_c, int cameras,
                                  double* r) {
  const long long id = blockIdx.x * (long long)blockDim.x + threadIdx.x;
  if (id >= (long long)cameras * Dc) return;
  const int a = int(id / Dc), i = int(id % Dc);
  double acc = b_c[id];
  for (int j = camera_begin[a]; j < camera_begin[a + 1]; ++j) {
    const int k = camera_cross[j], q = cross_point[k];
    for (int m = 0; m < 3; ++m) acc -= W[k](i, m) * t[3 * q + m];
  }
  r[id] = acc;
}

/// The points' back-substitution δp_q = V_q⁻¹·(b_q − Σ_k W_kᵀ·δc_a(k)), one thread per free point.
template <int Dc>
__global__ void schur_back_substitute(const Eigen::Matrix3d* V_inv, const Eigen::Matrix<double, Dc, 3>* W,
                                      const int* point_begin, const int* cross_camera, const double* b_p,
                                      const double* dc, int points, double* dp) {
  const int q = blockIdx.x * blockDim.x + threadIdx.x;
  if (q >= points) return;
  Eigen::Vector3d r(b_p[3 * q], b_p[3 * q + 1], b_p[3 * q + 2]);
  for (int k = point_begin[q]; k < point_begin[q + 1]; ++k) {
    const double* c = dc + std::size_t(cross_camera[k]) * Dc;
    for (int m = 0; m < 3; ++m) {
      double acc = 0;
      for (int i = 0; i < Dc; ++i) acc += W[k](i, m) * c[i];
      r[m] -= acc;
    }
  }
  const Eigen::Vector3d v = V_inv[q] * r;
  for (int m = 0; m < 3; ++m) dp[3 * q + m] = v[m];
}

}  // namespace kernels
}  // namespace cuda

namespace solve {

template <int Dc>
class SchurFormer<cuda::Policy, Dc> {
 public:
  using Block = Eigen::Matrix<double, Dc, Dc>;
  using Cross = Eigen::Matrix<double, Dc, 3>;
  SchurFormer(const cuda::Policy& policy, LinearSolverKind kind)
      : policy_(policy), dense_(kind == LinearSolverKind::dense) {}

  /// Whether S is factorised and solved on the device (LinearSolverKind::dense) rather than by the host.
  bool factorizes() const { return dense_; }

  /// Uploads the term lists: per block of S its terms in seq's order, and each term's two cross blocks.
  void analyze(const SchurSystem<Dc>& s, const SchurTerms& t, const BlockSparseSystem<Dc>& S) {
    const int nb = int(t.block_camera.size());
    std::vector<int> first, second, cross_point(std::size_t(s.num_cross()), -1), begin, terms;
    first.reserve(t.term_block.size()), second.reserve(t.term_block.size());
    for (int q = 0; q < s.free_points(); ++q)
      for (int k1 = s.cross_begin(q); k1 < s.cross_end(q); ++k1) {
        cross_point[std::size_t(k1)] = q;
        for (int k2 = k1; k2 < s.cross_end(q); ++k2) first.push_back(k1), second.push_back(k2);
      }
    group_by_block(t.term_block, nb, begin, terms);
    // The dense path's lists: each block's (row, column) for the scatter; per point and per camera its cross blocks
    // for the right-hand side and the back-substitution (t.cross_camera: each cross block's camera).
    std::vector<int> row, col, point_begin, camera_begin, camera_cross;
    if (dense_) {
      row.resize(static_cast<std::size_t>(nb)), col.resize(static_cast<std::size_t>(nb));
      for (int b = 0; b < nb; ++b) {
        const std::pair<int, int> rc = S.block_columns(b);
        row[std::size_t(b)] = rc.first, col[std::size_t(b)] = rc.second;
      }
      point_begin.assign(std::size_t(s.free_points()) + 1, 0);
      for (int q = 0; q < s.free_points(); ++q) point_begin[std::size_t(q) + 1] = s.cross_end(q);
      group_by_block(t.cross_camera, s.free_cameras(), camera_begin, camera_cross);
    }
    cameras_ = s.free_cameras();
    cuda::with_host_views(policy_, [&](cuda::Context& ctx) {  // synchronised: the host lists die on return
      const cudaStream_t st = ctx.stream();
      block_begin_.upload(begin, st), block_terms_.upload(terms, st);
      block_camera_.upload(t.block_camera, st), block_pair_.upload(t.block_pair, st);
      term_first_.upload(first, st), term_second_.upload(second, st);
      cross_point_.upload(cross_point, st);
      if (dense_) {
        block_row_.upload(row, st), block_col_.upload(col, st);
        point_begin_.upload(point_begin, st), cross_camera_.upload(t.cross_camera, st);
        camera_begin_.upload(camera_begin, st), camera_cross_.upload(camera_cross, st);
      }
    });
  }

  /// V_inv and every block of S, downloaded; false when a point block is not positive definite.
  bool form(const SchurSystem<Dc>& s, const SchurTerms& t, std::vector<Eigen::Matrix3d>& V_inv,
            std::vector<Block>& blocks) {
    const int nb = int(t.block_camera.size());
    blocks.resize(std::size_t(nb));
    int bad = 0;
    V_inv.resize(std::size_t(s.free_points()));
    cuda::with_host_views(policy_, [&](cuda::Context& ctx) {
      form_on_device(ctx, s, nb, bad);
      ctx.download(V_inv.data(), V_inv_.data(), V_inv.size());
      ctx.download(blocks.data(), S_.data(), std::size_t(nb));
    });
    return bad == 0;
  }

  /// factorizes(): forms V⁻¹ and S and factorises S, all kept on the device; false when a point block or S is not
  /// positive definite.
  bool form_and_factorize(const SchurSystem<Dc>& s, const SchurTerms& t) {
    const int nb = int(t.block_camera.size());
    int bad = 0;
    cuda::with_host_views(policy_, [&](cuda::Context& ctx) {
      const cudaStream_t st = ctx.stream();
      form_on_device(ctx, s, nb, bad);
      chol_.reset(cameras_ * Dc, st);
      if (nb > 0) {
        cuda::kernels::schur_dense_scatter<Dc><<<cuda::blocks_for((long long)nb * Dc * Dc), cuda::kThreads, 0, st>>>(
            S_.data(), block_row_.data(), block_col_.data(), nb, chol_.data(), chol_.ld());
        RAYSLAM_CUDA_CHECK_LAUNCH("schur_dense_scatter kernel");
      }
      chol_.factorize(st);
    });
    return bad == 0 && !chol_.failed();
  }

  /// After form_and_factorize(): δ with H·δ = b (schur_system.hpp's reduced_rhs, the camera solve and
  /// back_substitute_points, on the device); b and δ stacked as the system's δ.
  Eigen::VectorXd solve(const SchurSystem<Dc>& s, const Eigen::VectorXd& b) {
    const int nc = cameras_ * Dc, fp = s.free_points();
    Eigen::VectorXd x(b.size());
    cuda::with_host_views(policy_, [&](cuda::Context& ctx) {
      const cudaStream_t st = ctx.stream();
      b_.upload(b.data(), std::size_t(b.size()), st);
      double* t = t_.reserve(std::size_t(fp) * 3 + 1);
      double* r = r_.reserve(std::size_t(nc) + 1);
      double* xd = x_.reserve(std::size_t(b.size()) + 1);
      const Cross* W = W_.data();
      if (fp > 0) {
        cuda::kernels::schur_point_rhs<><<<cuda::blocks_for(fp), cuda::kThreads, 0, st>>>(V_inv_.data(),
                                                                                        b_.data() + nc, fp, t);
        RAYSLAM_CUDA_CHECK_LAUNCH("schur_point_rhs kernel");
      }
      cuda::kernels::schur_reduced_rhs<Dc><<<cuda::blocks_for(nc), cuda::kThreads, 0, st>>>(
          W, t, camera_begin_.data(), camera_cross_.data(), cross_point_.data(), b_.data(), cameras_, r);
      RAYSLAM_CUDA_CHECK_LAUNCH("schur_reduced_rhs kernel");
      chol_.solve(r, xd, st);
      if (fp > 0) {
        cuda::kernels::schur_back_substitute<Dc><<<cuda::blocks_for(fp), cuda::kThreads, 0, st>>>(
            V_inv_.data(), W, point_begin_.data(), cross_camera_.data(), b_.data() + nc, xd, fp, xd + nc);
        RAYSLAM_CUDA_CHECK_LAUNCH("schur_back_substitute kernel");
      }
      ctx.download(x.data(), xd, std::size_t(b.size()));
    });
    return x;
  }

  /// After form_and_factorize(): S's blocks as formed (for reduced()).
  void download_blocks(std::vector<Block>& blocks, int nb) {
    blocks.resize(std::size_t(nb));
    cuda::with_host_views(policy_, [&](cuda::Context& ctx) { ctx.download(blocks.data(), S_.data(), std::size_t(nb)); });
  }

 private:
  /// Queues V⁻¹ (in V_inv_) and S's blocks (in S_); `bad` is set after the caller's synchronisation.
  void form_on_device(cuda::Context& ctx, const SchurSystem<Dc>& s, int nb, int& bad) {
    const int fc = s.free_cameras(), fp = s.free_points(), nw = s.num_cross(), pairs = s.num_camera_pairs();
    const cudaStream_t st = ctx.stream();
    U_.upload(fc ? &s.U(0) : nullptr, std::size_t(fc), st);
    V_.upload(fp ? &s.V(0) : nullptr, std::size_t(fp), st);
    W_.upload(nw ? &s.W(0) : nullptr, std::size_t(nw), st);
    uu_.resize(std::size_t(pairs));  // kept until the next call: the upload reads it asynchronously
    for (int k = 0; k < pairs; ++k) uu_[std::size_t(k)] = s.UU(k);
    UU_.upload(uu_, st);
    int* bad_d = bad_.reserve(1);
    RAYSLAM_CUDA_CHECK(cudaMemsetAsync(bad_d, 0, sizeof(int), st));
    Eigen::Matrix3d* Vi = V_inv_.reserve(std::size_t(fp) + 1);
    Cross* Y = Y_.reserve(std::size_t(nw) + 1);
    Block* S = S_.reserve(std::size_t(nb) + 1);
    if (fp > 0) {
      cuda::kernels::schur_point_inverse<><<<cuda::blocks_for(fp), cuda::kThreads, 0, st>>>(V_.data(), fp, Vi, bad_d);
      RAYSLAM_CUDA_CHECK_LAUNCH("schur_point_inverse kernel");
    }
    if (nw > 0) {
      cuda::kernels::schur_y<Dc><<<cuda::blocks_for((long long)nw * Dc * 3), cuda::kThreads, 0, st>>>(
          W_.data(), Vi, cross_point_.data(), nw, Y);
      RAYSLAM_CUDA_CHECK_LAUNCH("schur_y kernel");
    }
    if (nb > 0) {
      cuda::kernels::schur_blocks<Dc><<<cuda::blocks_for((long long)nb * Dc * Dc), cuda::kThreads, 0, st>>>(
          U_.data(), UU_.data(), W_.data(), Y, block_begin_.data(), block_terms_.data(), block_camera_.data(),
          block_pair_.data(), term_first_.data(), term_second_.data(), nb, S);
      RAYSLAM_CUDA_CHECK_LAUNCH("schur_blocks kernel");
    }
    ctx.download(&bad, bad_d, 1);
  }

  cuda::Policy policy_;
  bool dense_ = false;
  int cameras_ = 0;
  std::vector<Block> uu_;
  cuda::DeviceBuffer<int> block_begin_, block_terms_, block_camera_, block_pair_, term_first_, term_second_,
      cross_point_, block_row_, block_col_, point_begin_, cross_camera_, camera_begin_, camera_cross_, bad_;
  cuda::DeviceBuffer<Block> U_, UU_, S_;
  cuda::DeviceBuffer<Eigen::Matrix3d> V_, V_inv_;
  cuda::DeviceBuffer<Cross> W_, Y_;
  cuda::DeviceBuffer<double> b_, t_, r_, x_;
  cuda::DenseCholesky chol_;
};

}  // namespace solve
}  // namespace rayslam
