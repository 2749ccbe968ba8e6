#pragma once
/// \file batch.hpp
/// One SO3/SE3/Sim3 operation over a batch of rows (the lietorch layout: SO3 [qx qy qz qw], SE3 [t, q], Sim3
/// [t, q, s]) with any strides and NumPy broadcasting of the batch dimensions: the description (LieBatch) and the
/// computation of one batch item (lie_batch_item, device-callable). The Python bindings' CPU loop and the CUDA
/// kernel (cuda/array_kernels.cuh) both run lie_batch_item, so host and device arrays get the same numbers.
#include <Eigen/Core>

#include "rayslam/core/hd.hpp"
#include "rayslam/lie/map.hpp"
#include "rayslam/lie/se3.hpp"
#include "rayslam/lie/sim3.hpp"
#include "rayslam/lie/so3.hpp"

namespace rayslam {
namespace lie {

/// A batched group operation: rows of operands (batch dimensions broadcast to `shape`, strides in elements, 0 where
/// an operand's extent is 1) into a C-order output of `count` items × `out_size` values of the operands' scalar.
struct LieBatch {
  enum Group : int { so3, se3, sim3 };
  enum Op : int { exp, log, inverse, compose, act, adjoint, matrix };
  static constexpr int kMaxDims = 8;
  struct Operand {
    const void* data = nullptr;
    long long batch_stride[kMaxDims] = {};
    long long last_stride = 1;
  };
  Group group = sim3;
  Op op = exp;
  bool is_double = true;
  int ndim = 0;
  long long shape[kMaxDims] = {};
  Operand in[2];
  void* out = nullptr;
  long long count = 0;
  int out_size = 0;
};

namespace detail {

/// Operand k's row of batch item `item` (C order over b.shape), N values.
template <class S, int N>
RAYSLAM_HD inline Eigen::Matrix<S, N, 1> batch_load(const LieBatch& b, int k, long long item) {
  long long off = 0;
  for (int d = b.ndim - 1; d >= 0; --d) {
    off += (item % b.shape[d]) * b.in[k].batch_stride[d];
    item /= b.shape[d];
  }
  const S* p = static_cast<const S*>(b.in[k].data) + off;
  Eigen::Matrix<S, N, 1> v;
  for (int c = 0; c < N; ++c) v[c] = p[c * b.in[k].last_stride];
  return v;
}

/// A vector, or a matrix row-major.
template <class M>
RAYSLAM_HD inline void batch_store(const M& m, typename M::Scalar* out) {
  for (int r = 0; r < int(m.rows()); ++r)
    for (int c = 0; c < int(m.cols()); ++c) out[r * m.cols() + c] = m(r, c);
}

}  // namespace detail

/// Batch item i of b.op on group G in scalar S (b.is_double says which S the arrays hold), written at
/// out + i·out_size. The caller checks the description (ndim, group, op) once.
template <template <class> class G, class S>
RAYSLAM_HD inline void lie_batch_item(const LieBatch& b, long long i) {
  constexpr int P = G<S>::num_parameters, D = G<S>::DoF;
  S* out = static_cast<S*>(b.out) + i * b.out_size;
  auto group = [&](int k) {
    const Eigen::Matrix<S, P, 1> p = detail::batch_load<S, P>(b, k, i);
    return G<S>(Map<const G<S>>(p.data()));
  };
  switch (b.op) {
    case LieBatch::exp: detail::batch_store(G<S>::exp(detail::batch_load<S, D>(b, 0, i)).params(), out); break;
    case LieBatch::log: detail::batch_store(group(0).log(), out); break;
    case LieBatch::inverse: detail::batch_store(group(0).inverse().params(), out); break;
    case LieBatch::compose: detail::batch_store((group(0) * group(1)).params(), out); break;
    case LieBatch::act: detail::batch_store(group(0).act(detail::batch_load<S, 3>(b, 1, i)), out); break;
    case LieBatch::adjoint: detail::batch_store(group(0).Adj(), out); break;
    case LieBatch::matrix: detail::batch_store(group(0).matrix(), out); break;
  }
}

/// True when b names a group and an operation of LieBatch and at most kMaxDims batch dimensions.
inline bool lie_batch_valid(const LieBatch& b) {
  return b.ndim >= 0 && b.ndim <= LieBatch::kMaxDims && int(b.group) >= 0 && int(b.group) <= 2 && int(b.op) >= 0 &&
         int(b.op) <= 6;
}

}  // namespace lie
}  // namespace rayslam
