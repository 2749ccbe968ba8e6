// rayslam::cuda_host: the entry points over arrays already in device memory (rayslam/cuda/array_kernels.cuh).
#include "impl.cuh"
#include "rayslam/cuda/array_kernels.cuh"

namespace rayslam {
namespace cuda_host {

namespace {
cuda::Context& ctx_of(const Policy& policy) { return policy.context().impl().ctx; }
}  // namespace

void device_synchronize(const Policy& policy) {
  const auto lock = ctx_of(policy).acquire();
  RAYSLAM_CUDA_CHECK(cudaDeviceSynchronize());
}

void* device_allocate(const Policy& policy, std::size_t bytes) {
  const auto lock = ctx_of(policy).acquire();
  void* p = nullptr;
  if (bytes) RAYSLAM_CUDA_CHECK(cudaMalloc(&p, bytes));
  return p;
}

void device_free(void* p) noexcept {
  if (p) (void)cudaFree(p);
}

void device_copy(const Policy& policy, void* dst, const void* src, std::size_t bytes) {
  if (!bytes) return;
  const auto lock = ctx_of(policy).acquire();
  RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(dst, src, bytes, cudaMemcpyDefault, ctx_of(policy).stream()));
  ctx_of(policy).synchronize();
}

void device_project_rays(const Policy& policy, const match::MatchParams& prm, const ImageView<const float, 9>& rays,
                         const float* q, const float* p_init, long long count, float* p_out,
                         std::uint8_t* converged_out) {
  cuda::project_rays_device(ctx_of(policy), prm, rays, q, p_init, count, p_out, converged_out);
  ctx_of(policy).synchronize();
}

#define RAYSLAM_CUDA_HOST_DEFINE_REFINE(T, I)                                                                       \
  void device_refine_matches(const Policy& policy, const match::MatchParams& prm, const ImageView<const T, 24>& D11, \
                             const T* D21, const I* p_in, long long count, I* p_out) {                              \
    cuda::refine_matches_device(ctx_of(policy), prm, D11, D21, p_in, count, p_out);                                 \
    ctx_of(policy).synchronize();                                                                                   \
  }
RAYSLAM_CUDA_HOST_DEFINE_REFINE(float, std::int32_t)
RAYSLAM_CUDA_HOST_DEFINE_REFINE(float, std::int64_t)
RAYSLAM_CUDA_HOST_DEFINE_REFINE(Eigen::half, std::int32_t)
RAYSLAM_CUDA_HOST_DEFINE_REFINE(Eigen::half, std::int64_t)
#undef RAYSLAM_CUDA_HOST_DEFINE_REFINE

void device_lie_batch(const Policy& policy, const LieBatch& batch) {
  cuda::lie_batch_device(ctx_of(policy), batch);
  ctx_of(policy).synchronize();
}

}  // namespace cuda_host
}  // namespace rayslam
