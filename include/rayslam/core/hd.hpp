#pragma once
/// \file hd.hpp
/// RAYSLAM_HD marks a function host+device callable. Every per-pixel / per-edge function carries it, so the seq,
/// par and cuda execution policies run the same code and compute the same numbers.
#include <Eigen/Core>

#if defined(__CUDACC__) || defined(__HIPCC__)
#define RAYSLAM_HD __host__ __device__
#define RAYSLAM_DEVICE_COMPILE 1
#else
#define RAYSLAM_HD
#define RAYSLAM_DEVICE_COMPILE 0
#endif

/// 1 while nvcc compiles the device side of a CUDA translation unit. Host-only code whose Eigen calls are not device
/// code (dynamic-size decompositions in the linear solvers) hides behind it, so CUDA TUs may include the host
/// solvers under -Werror all-warnings without a suppression that would also hide real device-side host calls.
#if defined(__CUDA_ARCH__)
#define RAYSLAM_DEVICE_PASS 1
#else
#define RAYSLAM_DEVICE_PASS 0
#endif

/// Host-only code inside an otherwise device-callable class (SVD projection, throwing checks).
#define RAYSLAM_HOST_ONLY
