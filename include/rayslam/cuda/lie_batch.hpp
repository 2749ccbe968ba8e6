#pragma once
/// \file lie_batch.hpp
/// The description of one batched SO3/SE3/Sim3 operation over device memory (array_kernels.cuh runs it; a plain C++
/// header, so host-only callers of cuda_host.hpp fill it too).
namespace rayslam {
namespace cuda {

/// A batched group operation: rows of operands (batch dimensions broadcast to `shape`, strides in elements, 0 where
/// an operand's extent is 1) into a C-order output of `count` items × `out_size` values.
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

}  // namespace cuda
}  // namespace rayslam
