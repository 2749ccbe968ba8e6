#pragma once
/// \file cuda_host.hpp
/// The CUDA execution policy for host-only callers (g++ or clang++, no nvcc): a plain C++ header over the compiled
/// library `rayslam::cuda_host` (built when CMake finds nvcc; link it, and this header is all the caller sees).
///
///     rayslam::cuda_host::Context ctx;                       // device 0: a stream and scratch memory
///     rayslam::cuda_host::Policy gpu(ctx);
///     slam::System<MyNetwork, residual::RayDistance<double>, cuda_host::Policy> sys(net, cfg, {}, gpu);
///
/// It is the same policy as exec::Cuda (rayslam/cuda.cuh) behind a compiled boundary: match::match_into,
/// track::track, track::fuse and the dense backend (optimize_dense, dense_marginal_covariances) forward to the
/// device_* entry points below, found by argument-dependent lookup, which run the library's kernels — the same
/// per-pixel and per-edge functions as the CPU policies. Compiled for float pointmaps and float 24-channel
/// descriptors (the System's types) and for the residual models × robust losses of RAYSLAM_CUDA_HOST_COMBOS; any
/// other combination fails to compile (no matching device_track / linearize), never silently on the CPU. Errors
/// of the CUDA runtime arrive as rayslam::Error naming the call.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "rayslam/cuda/lie_batch.hpp"
#include "rayslam/exec/policy.hpp"
#include "rayslam/lie/sim3.hpp"
#include "rayslam/match/match.hpp"
#include "rayslam/residual/linearize.hpp"
#include "rayslam/residual/models.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/solve/dense_backend.hpp"
#include "rayslam/track/fusion.hpp"
#include "rayslam/track/tracker.hpp"

/// RAYSLAM_CUDA_HOST_COMBOS(X): X(Model, Loss) for each (model, loss) pair the library is compiled for, generated
/// by the build from the one list in cuda/CMakeLists.txt (RAYSLAM_CUDA_HOST_MODELS).
#include "rayslam/cuda_host_combos.hpp"

namespace rayslam {
namespace cuda_host {

/// Whether a CUDA device can be used (false without a driver or device; never throws).
bool device_available();

/// A device, a non-blocking stream on it and the scratch memory reused across calls (cuda::Context inside). Calls
/// through one context are serialised (a System's front end and backend thread may share it).
class Context {
 public:
  explicit Context(int device = 0);
  ~Context();
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;

  int device() const;
  int sm_count() const;
  const std::string& name() const;

  struct Impl;
  Impl& impl() const { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

/// The policy: a pointer to a context (exec::DevicePolicy; the entry points below are found through it).
using Policy = exec::DevicePolicy<Context>;

// ---- entry points (argument-dependent lookup from the CPU headers) -------------------------------------------

void device_match_into(const Policy& policy, const match::MatchParams& prm, const PointmapView<const float>& X11,
                       const PointmapView<const float>& X21, const ImageView<const float, 24>& D11,
                       const ImageView<const float, 24>& D21, const std::int32_t* idx_init, std::int32_t* idx_out,
                       std::uint8_t* valid_out, float* p_out);

#define RAYSLAM_CUDA_HOST_DECLARE_TRACK(M, L)                                                                   \
  track::TrackResult device_track(const Policy& policy, const track::TrackParams& prm, const M& model,        \
                                  const L& loss, const track::TrackInput& in, const lie::Sim3d& T_init);
RAYSLAM_CUDA_HOST_COMBOS(RAYSLAM_CUDA_HOST_DECLARE_TRACK)
#undef RAYSLAM_CUDA_HOST_DECLARE_TRACK

void device_fuse_pixels(const Policy& policy, track::FusionOp op, float* X, float* C,
                        const PointmapView<const float>& X_new, const ImageView<const float, 1>& C_new);

/// The dense backend's edge linearizer on the device: keyframes and edges uploaded once, per-edge 14×14 blocks
/// reduced on the device, only the blocks cross PCIe.
class DenseLinearizer {
 public:
  struct Impl;
  explicit DenseLinearizer(std::unique_ptr<Impl> impl);
  DenseLinearizer(DenseLinearizer&&) noexcept;
  DenseLinearizer& operator=(DenseLinearizer&&) noexcept;
  ~DenseLinearizer();

#define RAYSLAM_CUDA_HOST_DECLARE_LINEARIZE(M, L)                                                                \
  std::vector<residual::EdgeBlocks<double>> linearize(const M& model, const L& loss,                           \
                                                      const std::vector<lie::Sim3d>& T_WC) const;
  RAYSLAM_CUDA_HOST_COMBOS(RAYSLAM_CUDA_HOST_DECLARE_LINEARIZE)
#undef RAYSLAM_CUDA_HOST_DECLARE_LINEARIZE

 private:
  std::unique_ptr<Impl> impl_;
};

DenseLinearizer device_dense_linearizer(const Policy& policy, const solve::DenseBackendParams& prm,
                                        const std::vector<solve::DenseKeyframe>& kfs,
                                        const std::vector<const solve::DenseEdge*>& active);

// ---- arrays already in device memory (a GPU caller's tensors; rayslam/cuda/array_kernels.cuh) ------------------
// Every pointer below is device memory of the context's device. Each call returns when its results are written
// (it synchronises the context's stream); device_synchronize() first waits for the device's other work (e.g. the
// caller's own streams that produced the inputs). The dense backend takes device-memory views as it takes host ones.

/// Waits for all work on the context's device.
void device_synchronize(const Policy& policy);
/// cudaMalloc / cudaFree on the context's device (for outputs handed to a caller that frees them).
void* device_allocate(const Policy& policy, std::size_t bytes);
void device_free(void* p) noexcept;
/// A synchronous copy between any two of host and device memory.
void device_copy(const Policy& policy, void* dst, const void* src, std::size_t bytes);

void device_project_rays(const Policy& policy, const match::MatchParams& prm, const ImageView<const float, 9>& rays,
                         const float* q, const float* p_init, long long count, float* p_out,
                         std::uint8_t* converged_out);
#define RAYSLAM_CUDA_HOST_DECLARE_REFINE(T, I)                                                                     \
  void device_refine_matches(const Policy& policy, const match::MatchParams& prm, const ImageView<const T, 24>& D11, \
                             const T* D21, const I* p_in, long long count, I* p_out);
RAYSLAM_CUDA_HOST_DECLARE_REFINE(float, std::int32_t)
RAYSLAM_CUDA_HOST_DECLARE_REFINE(float, std::int64_t)
RAYSLAM_CUDA_HOST_DECLARE_REFINE(Eigen::half, std::int32_t)
RAYSLAM_CUDA_HOST_DECLARE_REFINE(Eigen::half, std::int64_t)
#undef RAYSLAM_CUDA_HOST_DECLARE_REFINE

/// A batched SO3/SE3/Sim3 operation (rayslam/cuda/lie_batch.hpp).
using LieBatch = cuda::LieBatch;
void device_lie_batch(const Policy& policy, const LieBatch& batch);

}  // namespace cuda_host
}  // namespace rayslam
