#pragma once
// The GPU tests' shared pieces: one CUDA context per test binary, and the doctest main that reports a machine
// without a device as skipped (exit code 77, CTest's SKIP_RETURN_CODE for the gpu label) and names the device.
#define DOCTEST_CONFIG_IMPLEMENT
#include <doctest/doctest.h>

#include <cstdio>

#include "rayslam/cuda/runtime.cuh"

namespace rayslam_test {

inline rayslam::cuda::Context& gpu_context() {
  static rayslam::cuda::Context ctx;
  return ctx;
}

inline int run_gpu_doctest(int argc, char** argv) {
  if (!rayslam::cuda::device_available()) {
    std::printf("SKIPPED: no CUDA device\n");
    return 77;
  }
  std::printf("device: %s\n", gpu_context().name().c_str());
  doctest::Context ctx(argc, argv);
  return ctx.run();
}

}  // namespace rayslam_test
