// rayslam::cuda_host: tracking and backend linearisation for residual::PixelLogDepth<double> with the losses of
// RAYSLAM_CUDA_HOST_PIXEL_LOG_DEPTH_COMBOS.
#include "impl.cuh"

namespace rayslam {
namespace cuda_host {

RAYSLAM_CUDA_HOST_PIXEL_LOG_DEPTH_COMBOS(RAYSLAM_CUDA_HOST_DEFINE)

}  // namespace cuda_host
}  // namespace rayslam
