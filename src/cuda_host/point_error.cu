// rayslam::cuda_host: tracking and backend linearisation for residual::PointError<double> with the losses of
// RAYSLAM_CUDA_HOST_POINT_ERROR_COMBOS.
#include "impl.cuh"

namespace rayslam {
namespace cuda_host {

RAYSLAM_CUDA_HOST_POINT_ERROR_COMBOS(RAYSLAM_CUDA_HOST_DEFINE)

}  // namespace cuda_host
}  // namespace rayslam
