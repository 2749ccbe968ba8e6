// rayslam::cuda_host: tracking and backend linearisation for residual::RayDistance<double> with the losses of
// RAYSLAM_CUDA_HOST_RAY_DISTANCE_COMBOS.
#include "impl.cuh"

namespace rayslam {
namespace cuda_host {

RAYSLAM_CUDA_HOST_RAY_DISTANCE_COMBOS(RAYSLAM_CUDA_HOST_DEFINE)

}  // namespace cuda_host
}  // namespace rayslam
