#pragma once
// The compiled side of rayslam/cuda_host.hpp: the opaque types and the per-(model, loss) definitions, over the
// header-only CUDA policy (rayslam/cuda.cuh).
#include "rayslam/cuda.cuh"
#include "rayslam/cuda_host.hpp"

namespace rayslam {
namespace cuda_host {

struct Context::Impl {
  cuda::Context ctx;
  explicit Impl(int device) : ctx(device) {}
};

struct DenseLinearizer::Impl {
  cuda::DenseLinearizer lin;
  explicit Impl(cuda::DenseLinearizer l) : lin(std::move(l)) {}
};

inline cuda::Policy device_policy(const Policy& p) { return cuda::Policy(p.context().impl().ctx); }

}  // namespace cuda_host
}  // namespace rayslam

/// Defines device_track and DenseLinearizer::linearize for one (model, loss) pair; the build generates one .cu file
/// per model with its pairs (cuda/CMakeLists.txt), so the library's translation units compile in parallel.
#define RAYSLAM_CUDA_HOST_DEFINE(M, L)                                                                            \
  track::TrackResult device_track(const Policy& policy, const track::TrackParams& prm, const M& model,           \
                                  const L& loss, const track::TrackInput& in, const lie::Sim3d& T_init) {        \
    return cuda::device_track(device_policy(policy), prm, model, loss, in, T_init);                               \
  }                                                                                                               \
  std::vector<residual::EdgeBlocks<double>> DenseLinearizer::linearize(const M& model, const L& loss,            \
                                                                       const std::vector<lie::Sim3d>& T_WC) const { \
    return impl_->lin.linearize(model, loss, T_WC);                                                               \
  }
