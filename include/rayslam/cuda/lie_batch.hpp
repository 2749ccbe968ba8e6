#pragma once
/// \file lie_batch.hpp
/// The batched SO3/SE3/Sim3 operation as the CUDA policy names it: lie::LieBatch (rayslam/lie/batch.hpp), which
/// array_kernels.cuh runs over device memory and host-only callers of cuda_host.hpp fill.
#include "rayslam/lie/batch.hpp"

namespace rayslam {
namespace cuda {

using LieBatch = lie::LieBatch;

}  // namespace cuda
}  // namespace rayslam
