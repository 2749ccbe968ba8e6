#pragma once
// Huber without cast<float>(): the CUDA backend then accumulates it all in double (the path for user losses that
// bring no float cast). Shared by the GPU parity test and the GPU benchmark.
#include "rayslam/core/cast.hpp"
#include "rayslam/robust/loss.hpp"

namespace rayslam_test {

struct HuberDoubleOnly : rayslam::robust::Huber<double> {
  template <class T>
  void cast() const = delete;
};
static_assert(!rayslam::has_cast<HuberDoubleOnly, float>::value, "the wrapper hides the cast");

}  // namespace rayslam_test
