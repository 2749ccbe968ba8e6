// slam::System on exec::Cuda against exec::seq (the cases: system_parity.hpp). Exit code 77 without a CUDA device.
#define DOCTEST_CONFIG_IMPLEMENT
#include <doctest/doctest.h>

#include <cstdio>

#include "rayslam/cuda.cuh"

using GpuContext = rayslam::cuda::Context;
using GpuPolicy = rayslam::exec::Cuda;
#define GPU_POLICY_NAME "exec::Cuda"
#include "system_parity.hpp"

int main(int argc, char** argv) {
  if (!cuda::device_available()) {
    std::printf("SKIPPED: no CUDA device\n");
    return 77;
  }
  doctest::Context ctx(argc, argv);
  return ctx.run();
}
