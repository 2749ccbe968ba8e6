#pragma once
/// \file dense_cholesky.cuh
/// A dense Cholesky factorisation A = L·Lᵀ and its solves on the device, for a reduced camera system that is too
/// dense for a sparse factorisation to pay (bundle adjustment's S on a ring or a loop of cameras fills to ≈ 40 %).
/// Blocked right-looking Cholesky (Golub & Van Loan, "Matrix Computations", 4th ed., Alg. 4.2.2 in tiles of
/// T = 64): per tile column k, the diagonal tile is factorised and its triangular inverse formed in one thread
/// block, the panel below becomes A_ik·L_kk⁻ᵀ, and the trailing lower triangle is updated A_ij −= L_ik·L_jkᵀ (one
/// thread block per 64 × 64 tile, on the FP64 tensor cores from sm_80 on). The solves are blocked forward and back
/// substitutions through the diagonal tiles' inverses.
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
/// pivot that is not positive and finite (the pivot is then taken as 1 so that the rest stays finite). One block of
/// kCholThreads: each thread owns row r = tid % T at the columns c ≡ tid / T (mod G), so no index arithmetic
/// divides. Cholesky (right-looking, one barrier per column): column j's pivot and entries are read unscaled, every
/// owned entry (r ≥ c > j) updated with the scaled ones, and column j is scaled after the barrier — no one reads it
/// again. The inverse by right-looking substitution on L·X = I: row j of X is final once rows < j are subtracted,
/// X(j, c) = B(j, c) / L(j, j), then B(r, c) −= L(r, j)·X(j, c) for r > j; B and X stay in the owners' registers.
/// The kernel is one block on one SM, latency-bound: one reciprocal square root per column, no division in the
/// substitution (ncu on an H100: a division per entry there made it 139 µs, against 12–20 µs for a panel or a
/// trailing update).
constexpr int kCholThreads = 256;
template <int T = kCholTile>
__global__ void chol_diagonal_tile(double* A, std::size_t ld, int k, double* Linv, int* bad) {
  constexpr int G = kCholThreads / T, N = T / G;  // column groups; columns per thread
  static_assert(kCholThreads % T == 0 && T % G == 0, "chol_diagonal_tile: T must divide the block");
  __shared__ double a[T][T + 1];
  __shared__ double xrow[T], dinv[T];  // a row of X; 1 / L(j, j)
  const int r = threadIdx.x % T, g = threadIdx.x / T;  // this thread: row r, columns g, g + G, …
  double* tile = A + std::size_t(k) * T * ld + std::size_t(k) * T;
#pragma unroll
  for (int n = 0; n < N; ++n) {
    const int c = g + G * n;
    a[r][c] = r >= c ? tile[std::size_t(c) * ld + r] : 0.0;
  }
  __syncthreads();
  for (int j = 0; j < T; ++j) {
    const double d = a[j][j];
    const bool ok = d > 0 && d < INFINITY;
    const double inv = ok ? 1.0 / sqrt(d) : 1.0;
    if (!ok && threadIdx.x == 0) atomicExch(bad, 1);
    const double l_rj = a[r][j] * inv;
#pragma unroll
    for (int n = 0; n < N; ++n) {
      const int c = g + G * n;
      if (c > j && r >= c) a[r][c] -= l_rj * (a[c][j] * inv);
    }
    __syncthreads();
    if (g == j % G && r >= j) {
      a[r][j] = r == j ? (ok ? sqrt(d) : 1.0) : l_rj;
      if (r == j) dinv[j] = inv;
    }
  }
  __syncthreads();
#pragma unroll
  for (int n = 0; n < N; ++n) {
    const int c = g + G * n;
    if (r >= c) tile[std::size_t(c) * ld + r] = a[r][c];
  }
  double x[N];
#pragma unroll
  for (int n = 0; n < N; ++n) x[n] = r == g + G * n ? 1.0 : 0.0;  // B = I
  for (int j = 0; j < T; ++j) {
    if (r == j) {
#pragma unroll
      for (int n = 0; n < N; ++n) {
        const int c = g + G * n;
        if (c <= j) xrow[c] = x[n] *= dinv[j];  // X(j, c), final (FP64 divisions in this chain cost ~10×)
      }
    }
    __syncthreads();
    if (r > j) {
      const double l = a[r][j];
#pragma unroll
      for (int n = 0; n < N; ++n) {
        const int c = g + G * n;
        if (c <= j) x[n] -= l * xrow[c];
      }
    }
    __syncthreads();  // xrow is rewritten by the next row
  }
#pragma unroll
  for (int n = 0; n < N; ++n) {
    const int c = g + G * n;
    Linv[std::size_t(c) * T + r] = r >= c ? x[n] : 0.0;
  }
}

/// Columns k0 … k0 + KC − 1 of the T-row tiles A and B into shared rows As[kk], Bs[kk] (any padded row length),
/// then a barrier.
template <int KC, int T, class Rows>
__device__ inline void load_chunk(const double* A, std::size_t lda, const double* B, std::size_t ldb, int k0, Rows* As,
                                  Rows* Bs) {
  for (int i = threadIdx.x; i < KC * T; i += blockDim.x) {
    const int r = i % T, kk = i / T;
    As[kk][r] = A[std::size_t(k0 + kk) * lda + r];
    Bs[kk][r] = B[std::size_t(k0 + kk) * ldb + r];
  }
  __syncthreads();
}

/// C = A·Bᵀ (Subtract: C −= A·Bᵀ) for 64 × 64 tiles on the FP64 tensor cores (sm_80 and later): 8 warps, each a
/// 16 × 32 block of C as 2 × 4 mma.m8n8k4 tiles (PTX ISA, "Matrix fragments for mma.m8n8k4 with .f64": a thread
/// holds A(g, t) and B(t, g) of a k-step and C(g, 2t), C(g, 2t + 1), g = lane / 4, t = lane % 4).
template <bool Subtract, int T = kCholTile>
__device__ inline void tile_times_transpose_mma(const double* A, std::size_t lda, const double* B, std::size_t ldb,
                                                double* C, std::size_t ldc) {
#if defined(__CUDA_ARCH__) && __CUDA_ARCH__ >= 800
  static_assert(T == 64, "tile_times_transpose_mma: 64 × 64 tiles over 8 warps");
  constexpr int KC = 16, P = T + 8;  // rows padded: a fragment's four k rows fall on two bank groups, not one
  __shared__ double As[KC][P], Bs[KC][P];
  const int lane = threadIdx.x % 32, warp = threadIdx.x / 32;
  const int r0 = 16 * (warp % 4), c0 = 32 * (warp / 4), g = lane / 4, t = lane % 4;
  double acc[2][4][2] = {};
  for (int k0 = 0; k0 < T; k0 += KC) {
    load_chunk<KC, T>(A, lda, B, ldb, k0, As, Bs);
#pragma unroll
    for (int k = 0; k < KC; k += 4) {
      double a[2], b[4];
#pragma unroll
      for (int i = 0; i < 2; ++i) a[i] = As[k + t][r0 + 8 * i + g];
#pragma unroll
      for (int j = 0; j < 4; ++j) b[j] = Bs[k + t][c0 + 8 * j + g];  // B's mma operand (k, n) is Bs[k][n]
#pragma unroll
      for (int i = 0; i < 2; ++i)
#pragma unroll
        for (int j = 0; j < 4; ++j)
          asm volatile("mma.sync.aligned.m8n8k4.row.col.f64.f64.f64.f64 {%0, %1}, {%2}, {%3}, {%0, %1};"
                       : "+d"(acc[i][j][0]), "+d"(acc[i][j][1])
                       : "d"(a[i]), "d"(b[j]));
    }
    __syncthreads();
  }
#pragma unroll
  for (int i = 0; i < 2; ++i)
#pragma unroll
    for (int j = 0; j < 4; ++j)
#pragma unroll
      for (int e = 0; e < 2; ++e) {
        double& c = C[std::size_t(c0 + 8 * j + 2 * t + e) * ldc + r0 + 8 * i + g];
        c = Subtract ? c - acc[i][j][e] : acc[i][j][e];
      }
#endif
}

/// C = A·Bᵀ (Subtract: C −= A·Bᵀ) for 64 × 64 tiles, column-major with leading dimensions; 256 threads. C may be A
/// (every read of A precedes the writes). The tensor cores where the device has FP64 ones (sm_80 and later), else
/// FMAs, each thread four rows (tx + 16·i) by four columns (ty + 16·j).
template <bool Subtract, int T = kCholTile>
__device__ inline void tile_times_transpose(const double* A, std::size_t lda, const double* B, std::size_t ldb,
                                            double* C, std::size_t ldc) {
#if defined(__CUDA_ARCH__) && __CUDA_ARCH__ >= 800
  tile_times_transpose_mma<Subtract, T>(A, lda, B, ldb, C, ldc);
#else
  constexpr int KC = 16;
  __shared__ double As[KC][T], Bs[KC][T];
  const int tx = threadIdx.x % 16, ty = threadIdx.x / 16;
  double acc[4][4] = {};
  for (int k0 = 0; k0 < T; k0 += KC) {
    load_chunk<KC, T>(A, lda, B, ldb, k0, As, Bs);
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
#endif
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
      kernels::chol_diagonal_tile<><<<1, kernels::kCholThreads, 0, st>>>(A_.data(), ld(), k, Linv, bad_.data());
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
