// rayslam::cuda_host: the context, matching, fusion and the linearizer's lifetime (the per-model entry points are
// in the other files of this folder).
#include "impl.cuh"

namespace rayslam {
namespace cuda_host {

bool device_available() { return cuda::device_available(); }

Context::Context(int device) : impl_(std::make_unique<Impl>(device)) {}
Context::~Context() = default;
int Context::device() const { return impl_->ctx.device(); }
int Context::sm_count() const { return impl_->ctx.sm_count(); }
const std::string& Context::name() const { return impl_->ctx.name(); }

void device_match_into(const Policy& policy, const match::MatchParams& prm, const PointmapView<const float>& X11,
                       const PointmapView<const float>& X21, const ImageView<const float, 24>& D11,
                       const ImageView<const float, 24>& D21, const std::int32_t* idx_init, std::int32_t* idx_out,
                       std::uint8_t* valid_out, float* p_out) {
  cuda::device_match_into(device_policy(policy), prm, X11, X21, D11, D21, idx_init, idx_out, valid_out, p_out);
}

void device_fuse_pixels(const Policy& policy, track::FusionOp op, float* X, float* C,
                        const PointmapView<const float>& X_new, const ImageView<const float, 1>& C_new) {
  cuda::device_fuse_pixels(device_policy(policy), op, X, C, X_new, C_new);
}

DenseLinearizer::DenseLinearizer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
DenseLinearizer::DenseLinearizer(DenseLinearizer&&) noexcept = default;
DenseLinearizer& DenseLinearizer::operator=(DenseLinearizer&&) noexcept = default;
DenseLinearizer::~DenseLinearizer() = default;

DenseLinearizer device_dense_linearizer(const Policy& policy, const solve::DenseBackendParams& prm,
                                        const std::vector<solve::DenseKeyframe>& kfs,
                                        const std::vector<const solve::DenseEdge*>& active) {
  return DenseLinearizer(
      std::make_unique<DenseLinearizer::Impl>(cuda::device_dense_linearizer(device_policy(policy), prm, kfs, active)));
}

}  // namespace cuda_host
}  // namespace rayslam
