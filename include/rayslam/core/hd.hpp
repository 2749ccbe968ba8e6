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

/// Host-only code inside an otherwise device-callable class (SVD projection, throwing checks).
#define RAYSLAM_HOST_ONLY
