// rayslam-demo --policy cuda (its own translation unit, compiled by nvcc: demo_run.hpp). The predictions reach
// System in device memory, as a GPU network's would (cuda::UploadingPredictor: the upload is predictor time), or,
// with --host-predictions, System uploads host predictions itself (front-end time).
#include <cstdio>

#include "rayslam/cuda.cuh"
#include "demo_run_impl.hpp"

namespace rayslam_demo {
Summary run_cuda(const RunInputs& in) {
  cuda::Context ctx;
  std::fprintf(stderr, "CUDA device: %s\n", ctx.name().c_str());
  if (in.opt.host_predictions) return run_model(in, in.net, exec::Cuda(ctx));
  cuda::UploadingPredictor<synth::Network> dnet(in.net, ctx);
  Summary s = run_model(in, dnet, exec::Cuda(ctx));
  s.upload_ms = 1e3 * dnet.upload_s() / double(std::max(1, s.frames));
  return s;
}
}  // namespace rayslam_demo
