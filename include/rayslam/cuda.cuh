#pragma once
/// \file cuda.cuh
/// The CUDA execution policy (exec::Cuda) and its kernels. Include it (from a CUDA translation unit) before using
/// exec::Cuda with the algorithms or slam::System; host-only (g++) callers use rayslam/cuda_host.hpp (the compiled wrapper) instead.
#include "rayslam/cuda/backend.cuh"
#include "rayslam/cuda/bundle.cuh"
#include "rayslam/cuda/fusion.cuh"
#include "rayslam/cuda/match.cuh"
#include "rayslam/cuda/runtime.cuh"
#include "rayslam/cuda/track.cuh"
#include "rayslam/slam/cuda/front_end.cuh"
