#pragma once
/// \file schur_former.cuh
/// The reduced camera system S = U − W·V⁻¹·Wᵀ of solve/schur_solver.hpp under exec::Cuda: the system's U, V, W (and
/// camera pairs) uploaded, V⁻¹ per point, Y = W·V⁻¹ per cross block, then one thread per entry of S summing its
/// block's terms in seq's order (SchurTerms), so that S differs from seq's only by the device's fused multiply–adds.
/// With LinearSolverKind::cholmod_* / eigen_ldlt S comes back to the host's factorisation; with
/// LinearSolverKind::dense it is scattered into a dense matrix on the device and factorised and solved there
/// (cuda/dense_cholesky.cuh), and only V⁻¹ (for the points' back-substitution) and the camera step cross PCIe.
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
    std::vector<int> row(static_cast<std::size_t>(nb)), col(static_cast<std::size_t>(nb));
    for (int b = 0; b < nb; ++b) {
      const std::pair<int, int> rc = S.block_columns(b);
      row[std::size_t(b)] = rc.first, col[std::size_t(b)] = rc.second;
    }
    cameras_ = s.free_cameras();
    cuda::with_host_views(policy_, [&](cuda::Context& ctx) {  // synchronised: the host lists die on return
      const cudaStream_t st = ctx.stream();
      block_begin_.upload(begin, st), block_terms_.upload(terms, st);
      block_camera_.upload(t.block_camera, st), block_pair_.upload(t.block_pair, st);
      term_first_.upload(first, st), term_second_.upload(second, st);
      cross_point_.upload(cross_point, st);
      block_row_.upload(row, st), block_col_.upload(col, st);
    });
  }

  /// V_inv and every block of S, downloaded; false when a point block is not positive definite.
  bool form(const SchurSystem<Dc>& s, const SchurTerms& t, std::vector<Eigen::Matrix3d>& V_inv,
            std::vector<Block>& blocks) {
    const int nb = int(t.block_camera.size());
    blocks.resize(std::size_t(nb));
    int bad = 0;
    cuda::with_host_views(policy_, [&](cuda::Context& ctx) {
      form_on_device(ctx, s, nb, V_inv, bad);
      ctx.download(blocks.data(), S_.data(), std::size_t(nb));
    });
    return bad == 0;
  }

  /// factorizes(): forms S and V⁻¹ (V_inv downloaded) and factorises S on the device; false when a point block or
  /// S is not positive definite.
  bool form_and_factorize(const SchurSystem<Dc>& s, const SchurTerms& t, std::vector<Eigen::Matrix3d>& V_inv) {
    const int nb = int(t.block_camera.size());
    int bad = 0;
    cuda::with_host_views(policy_, [&](cuda::Context& ctx) {
      const cudaStream_t st = ctx.stream();
      form_on_device(ctx, s, nb, V_inv, bad);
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

  /// After form_and_factorize(): S⁻¹·rhs.
  Eigen::VectorXd solve(const Eigen::VectorXd& rhs) {
    Eigen::VectorXd x(rhs.size());
    cuda::with_host_views(policy_, [&](cuda::Context& ctx) {
      const cudaStream_t st = ctx.stream();
      rhs_.upload(rhs.data(), std::size_t(rhs.size()), st);
      chol_.solve(rhs_.data(), rhs_.data(), st);
      ctx.download(x.data(), rhs_.data(), std::size_t(rhs.size()));
    });
    return x;
  }

  /// After form_and_factorize(): S's blocks as formed (for reduced()).
  void download_blocks(std::vector<Block>& blocks, int nb) {
    blocks.resize(std::size_t(nb));
    cuda::with_host_views(policy_, [&](cuda::Context& ctx) { ctx.download(blocks.data(), S_.data(), std::size_t(nb)); });
  }

 private:
  /// Queues V⁻¹ and S's blocks (in S_) and V⁻¹'s download; `bad` is set after the caller's synchronisation.
  void form_on_device(cuda::Context& ctx, const SchurSystem<Dc>& s, int nb, std::vector<Eigen::Matrix3d>& V_inv,
                      int& bad) {
    const int fc = s.free_cameras(), fp = s.free_points(), nw = s.num_cross(), pairs = s.num_camera_pairs();
    const cudaStream_t st = ctx.stream();
    V_inv.resize(std::size_t(fp));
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
    ctx.download(V_inv.data(), Vi, std::size_t(fp));
  }

  cuda::Policy policy_;
  bool dense_ = false;
  int cameras_ = 0;
  std::vector<Block> uu_;
  cuda::DeviceBuffer<int> block_begin_, block_terms_, block_camera_, block_pair_, term_first_, term_second_,
      cross_point_, block_row_, block_col_, bad_;
  cuda::DeviceBuffer<Block> U_, UU_, S_;
  cuda::DeviceBuffer<Eigen::Matrix3d> V_, V_inv_;
  cuda::DeviceBuffer<Cross> W_, Y_;
  cuda::DeviceBuffer<double> rhs_;
  cuda::DenseCholesky chol_;
};

}  // namespace solve
}  // namespace rayslam
