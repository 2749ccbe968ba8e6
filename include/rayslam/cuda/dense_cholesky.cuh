#pragma once
/// \file dense_cholesky.cuh
/// A dense Cholesky factorisation A = L·Lᵀ and its solves on the device, for a reduced camera system that is too
/// dense for a sparse factorisation to pay (bundle adjustment's S on a ring or a loop of cameras fills to ≈ 40 %).
/// Blocked right-looking Cholesky (Golub & Van Loan, "Matrix Computations", 4th ed., Alg. 4.2.2 in tiles of
/// T = 64): per tile column k, the diagonal tile is factorised and its triangular inverse formed in one thread
/// block, the panel below becomes A_ik·L_kk⁻ᵀ, and the trailing lower triangle is updated A_ij −= L_ik·L_jkᵀ (one
/// thread block per 64 × 64 tile, 4 × 4 entries per thread). The solves are blocked forward and back substitutions
/// through the diagonal tiles' inverses.
///
/// The matrix lives in the object's device memory, column-major, its order padded to a multiple of T with an
/// identity (the padding's equations are x = 0, so the leading n unknowns are those of the unpadded system); only the
/// lower triangle is read. A non-positive or non-finite pivot sets the failure flag that factorize() returns.
#include <cmath>
#include <cstddef>

#include <Eigen/Core>

#include "rayslam/core/error.hpp"
#include "rayslam/cuda/runtime.cuh"

namespace rayslam {
namespace cuda {

namespace kernels {

constexpr int kCholTile = 64;

/// Factorises diagonal tile k in place (lower) and writes its inverse to Linv (T × T, column-major); *bad = 1 on a
/// pivot that is not positive and finite (the pivot is then taken as 1 so that the rest stays finite).
template <int T = kCholTile>
__global__ void chol_diagonal_tile(double* A, std::size_t ld, int k, double* Linv, int* bad) {
  __shared__ double a[T][T + 1];
  const int tid = threadIdx.x;
  double* tile = A + std::size_t(k) * T * ld + std::size_t(k) * T;
  for (int i = tid; i < T * T; i += blockDim.x) {
    const int r = i % T, c = i / T;
    a[r][c] = r >= c ? tile[std::size_t(c) * ld + r] : 0.0;
  }
  __syncthreads();
  for (int j = 0; j < T; ++j) {
    if (tid == 0) {
      const double d = a[j][j];
      const bool ok = d > 0 && d < INFINITY;
      if (!ok) atomicExch(bad, 1);
      a[j][j] = ok ? sqrt(d) : 1.0;
    }
    __syncthreads();
    for (int r = j + 1 + tid; r < T; r += blockDim.x) a[r][j] /= a[j][j];
    __syncthreads();
    const int m = T - j - 1;
    for (int i = tid; i < m * m; i += blockDim.x) {
      const int r = j + 1 + i % m, c = j + 1 + i / m;
      if (r >= c) a[r][c] -= a[r][j] * a[c][j];
    }
    __syncthreads();
  }
  for (int i = tid; i < T * T; i += blockDim.x) {
    const int r = i % T, c = i / T;
    if (r >= c) tile[std::size_t(c) * ld + r] = a[r][c];
  }
  // L⁻¹ by forward substitution, one column per thread: L·x = e_c.
  for (int c = tid; c < T; c += blockDim.x) {
    double* x = Linv + std::size_t(c) * T;
    for (int r = 0; r < c; ++r) x[r] = 0;
    for (int r = c; r < T; ++r) {
      double s = r == c ? 1.0 : 0.0;
      for (int m = c; m < r; ++m) s -= a[r][m] * x[m];
      x[r] = s / a[r][r];
    }
  }
}

/// C = A·Bᵀ (Subtract: C −= A·Bᵀ) for 64 × 64 tiles, column-major with leading dimensions; 256 threads, each four
/// rows (tx + 16·i) by four columns (ty + 16·j). C may be A (every read of A precedes the writes).
template <bool Subtract, int T = kCholTile>
__device__ inline void tile_times_transpose(const double* A, std::size_t lda, const double* B, std::size_t ldb,
                                            double* C, std::size_t ldc) {
  constexpr int KC = 16;
  __shared__ double As[KC][T], Bs[KC][T];
  const int tx = threadIdx.x % 16, ty = threadIdx.x / 16;
  double acc[4][4] = {};
  for (int k0 = 0; k0 < T; k0 += KC) {
    for (int i = threadIdx.x; i < KC * T; i += blockDim.x) {
      const int r = i % T, kk = i / T;
      As[kk][r] = A[std::size_t(k0 + kk) * lda + r];
      Bs[kk][r] = B[std::size_t(k0 + kk) * ldb + r];
    }
    __syncthreads();
#pragma unroll
    for (int kk = 0; kk < KC; ++kk) {
      double a[4], b[4];
#pragma unroll
      for (int i = 0; i < 4; ++i) a[i] = As[kk][tx + 16 * i], b[i] = Bs[kk][ty + 16 * i];
#pragma unroll
      for (int i = 0; i < 4; ++i)
#pragma unroll
        for (int j = 0; j < 4; ++j) acc[i][j] = fma(a[i], b[j], acc[i][j]);
    }
    __syncthreads();
  }
#pragma unroll
  for (int i = 0; i < 4; ++i)
#pragma unroll
    for (int j = 0; j < 4; ++j) {
      double& c = C[std::size_t(ty + 16 * j) * ldc + tx + 16 * i];
      c = Subtract ? c - acc[i][j] : acc[i][j];
    }
}

/// The panel below diagonal tile k: A_ik ← A_ik·L_kk⁻ᵀ, one thread block per tile row i > k.
template <int T = kCholTile>
__global__ void chol_panel(double* A, std::size_t ld, int k, const double* Linv) {
  const int i = k + 1 + blockIdx.x;
  double* P = A + std::size_t(k) * T * ld + std::size_t(i) * T;
  tile_times_transpose<false, T>(P, ld, Linv, T, P, ld);
}

/// The trailing lower triangle after tile column k: A_ij −= L_ik·L_jkᵀ for k < j ≤ i, one thread block per tile.
template <int T = kCholTile>
__global__ void chol_trailing(double* A, std::size_t ld, int k) {
  const long long id = blockIdx.x;  // lower-triangular order: (0,0), (1,0), (1,1), (2,0), …
  long long i = (long long)((sqrt(8.0 * double(id) + 1.0) - 1.0) / 2.0);
  while (i * (i + 1) / 2 > id) --i;
  while ((i + 1) * (i + 2) / 2 <= id) ++i;
  const int I = k + 1 + int(i), J = k + 1 + int(id - i * (i + 1) / 2);
  const double* Lik = A + std::size_t(k) * T * ld + std::size_t(I) * T;
  const double* Ljk = A + std::size_t(k) * T * ld + std::size_t(J) * T;
  tile_times_transpose<true, T>(Lik, ld, Ljk, ld, A + std::size_t(J) * T * ld + std::size_t(I) * T, ld);
}

/// Forward substitution, tile column k: y_k = L_kk⁻¹·b_k (every block forms it; block 0 stores it), then
/// b_r −= L_r,k·y_k for the rows r below the tile (one thread per row).
template <int T = kCholTile>
__global__ void chol_forward(const double* A, std::size_t ld, int n, int k, const double* Linv, double* b,
                             double* y) {
  __shared__ double bk[T], yk[T];
  for (int m = threadIdx.x; m < T; m += blockDim.x) bk[m] = b[k * T + m];
  __syncthreads();
  for (int r = threadIdx.x; r < T; r += blockDim.x) {
    double s = 0;
    for (int m = 0; m <= r; ++m) s += Linv[std::size_t(m) * T + r] * bk[m];
    yk[r] = s;
    if (blockIdx.x == 0) y[k * T + r] = s;
  }
  __syncthreads();
  const int r = (k + 1) * T + blockIdx.x * blockDim.x + threadIdx.x;
  if (r >= n) return;
  double s = b[r];
  for (int m = 0; m < T; ++m) s -= A[std::size_t(k * T + m) * ld + r] * yk[m];
  b[r] = s;
}

/// Back substitution, tile k (from the last): x_k = L_kk⁻ᵀ·y_k (every block forms it; block 0 stores it), then
/// y_r −= (L_k,r)ᵀ·x_k for the rows r above the tile (one thread per row).
template <int T = kCholTile>
__global__ void chol_backward(const double* A, std::size_t ld, int k, const double* Linv, double* y, double* x) {
  __shared__ double yk[T], xk[T];
  for (int m = threadIdx.x; m < T; m += blockDim.x) yk[m] = y[k * T + m];
  __syncthreads();
  for (int r = threadIdx.x; r < T; r += blockDim.x) {
    double s = 0;
    for (int m = r; m < T; ++m) s += Linv[std::size_t(r) * T + m] * yk[m];  // (L⁻ᵀ)_rm = (L⁻¹)_mr
    xk[r] = s;
    if (blockIdx.x == 0) x[k * T + r] = s;
  }
  __syncthreads();
  const int r = blockIdx.x * blockDim.x + threadIdx.x;
  if (r >= k * T) return;
  const double* row = A + std::size_t(r) * ld + std::size_t(k) * T;  // column r of L, rows kT … kT + T − 1
  double s = y[r];
  for (int m = 0; m < T; ++m) s -= row[m] * xk[m];
  y[r] = s;
}

/// The padding's diagonal: ones beyond n (the rest of the padding is the cleared zeros).
template <int Unused = 0>
__global__ void chol_pad(double* A, std::size_t ld, int n, int N) {
  const int c = n + blockIdx.x * blockDim.x + threadIdx.x;
  if (c < N) A[std::size_t(c) * ld + c] = 1.0;
}

}  // namespace kernels

/// The device matrix and its factor; one per solver, reused while the order is unchanged.
class DenseCholesky {
 public:
  static constexpr int kTile = kernels::kCholTile;

  /// Sizes the matrix for order n (padded to N, a multiple of the tile) and clears it to zero, the padding to the
  /// identity. Its lower triangle is then written through data() / ld() before factorize().
  /// An order whose matrix does not fit in the device's free memory is refused with an error naming the size
  /// (the object is then unchanged).
  void reset(int n, cudaStream_t st) {
    RAYSLAM_CHECK(n >= 0 && n <= (1 << 30), "DenseCholesky: order " << n);
    const std::size_t N = (std::size_t(n) + kTile - 1) / kTile * kTile;
    if (N * N + 1 > A_.capacity()) {
      std::size_t free = 0, total = 0;
      RAYSLAM_CUDA_CHECK(cudaMemGetInfo(&free, &total));
      const double need = double(N) * double(N) * sizeof(double);
      RAYSLAM_CHECK(need + double(A_.capacity()) * sizeof(double) <= double(free),
                    "DenseCholesky: a dense matrix of order " << n << " needs " << need * 1e-9 << " GB of device memory, "
                        << double(free) * 1e-9 << " GB are free: factorise this system sparsely "
                        << "(solve::LinearSolverKind::cholmod_supernodal)");
    }
    n_ = n;
    N_ = int(N);
    A_.reserve(N * N + 1);
    Linv_.reserve(std::size_t(N_ / kTile) * kTile * kTile + 1);
    b_.reserve(std::size_t(N_) + 1), y_.reserve(std::size_t(N_) + 1);
    bad_.reserve(1);
    RAYSLAM_CUDA_CHECK(cudaMemsetAsync(A_.data(), 0, std::size_t(N_) * std::size_t(N_) * sizeof(double), st));
    if (N_ > n_) {
      kernels::chol_pad<><<<1, kTile, 0, st>>>(A_.data(), ld(), n_, N_);
      RAYSLAM_CUDA_CHECK_LAUNCH("chol_pad kernel");
    }
  }
  double* data() const { return A_.data(); }
  std::size_t ld() const { return std::size_t(N_); }
  int order() const { return n_; }

  /// Queues the factorisation; the failure flag (nonzero: a pivot was not positive and finite) is read with
  /// failed() after the stream synchronises.
  void factorize(cudaStream_t st) {
    RAYSLAM_CUDA_CHECK(cudaMemsetAsync(bad_.data(), 0, sizeof(int), st));
    const int nt = N_ / kTile;
    for (int k = 0; k < nt; ++k) {
      double* Linv = Linv_.data() + std::size_t(k) * kTile * kTile;
      kernels::chol_diagonal_tile<><<<1, kThreads, 0, st>>>(A_.data(), ld(), k, Linv, bad_.data());
      RAYSLAM_CUDA_CHECK_LAUNCH("chol_diagonal_tile kernel");
      const int m = nt - k - 1;
      if (m == 0) break;
      kernels::chol_panel<><<<unsigned(m), kThreads, 0, st>>>(A_.data(), ld(), k, Linv);
      RAYSLAM_CUDA_CHECK_LAUNCH("chol_panel kernel");
      kernels::chol_trailing<><<<unsigned((long long)m * (m + 1) / 2), kThreads, 0, st>>>(A_.data(), ld(), k);
      RAYSLAM_CUDA_CHECK_LAUNCH("chol_trailing kernel");
    }
    RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(&failed_, bad_.data(), sizeof(int), cudaMemcpyDeviceToHost, st));
  }
  /// After the stream has synchronised: whether the last factorize() met a pivot that was not positive and finite.
  bool failed() const { return failed_ != 0; }

  /// Queues x = A⁻¹·b for the n leading unknowns; b and x are device vectors of n (x may be b).
  void solve(const double* b, double* x, cudaStream_t st) {
    const int nt = N_ / kTile;
    if (nt == 0) return;
    RAYSLAM_CUDA_CHECK(cudaMemsetAsync(b_.data(), 0, std::size_t(N_) * sizeof(double), st));
    RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(b_.data(), b, std::size_t(n_) * sizeof(double), cudaMemcpyDeviceToDevice, st));
    for (int k = 0; k < nt; ++k) {
      const int below = N_ - (k + 1) * kTile;
      kernels::chol_forward<><<<blocks_for(below), kThreads, 0, st>>>(A_.data(), ld(), N_, k,
                                                                      Linv_.data() + std::size_t(k) * kTile * kTile,
                                                                      b_.data(), y_.data());
      RAYSLAM_CUDA_CHECK_LAUNCH("chol_forward kernel");
    }
    for (int k = nt - 1; k >= 0; --k) {
      kernels::chol_backward<><<<blocks_for(k * kTile), kThreads, 0, st>>>(
          A_.data(), ld(), k, Linv_.data() + std::size_t(k) * kTile * kTile, y_.data(), b_.data());
      RAYSLAM_CUDA_CHECK_LAUNCH("chol_backward kernel");
    }
    RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(x, b_.data(), std::size_t(n_) * sizeof(double), cudaMemcpyDeviceToDevice, st));
  }

 private:
  int n_ = 0, N_ = 0;
  int failed_ = 0;  // written by the queued copy of the device flag
  DeviceBuffer<double> A_, Linv_, b_, y_;
  DeviceBuffer<int> bad_;
};

}  // namespace cuda
}  // namespace rayslam
