#pragma once
// rayslam-demo's options and its runs of the System, one translation unit per execution policy (demo_seq.cpp,
// demo_par.cpp, demo_cuda.cu), so that they compile in parallel; demo.cpp parses the options, builds the scene and
// picks the run.
#include <string>
#include <vector>

#include "rayslam/exec/policy.hpp"
#include "rayslam/io/trajectory.hpp"
#include "rayslam/residual/models.hpp"
#include "rayslam/synth/network.hpp"
#include "demo_imu.hpp"
#include "demo_report.hpp"

namespace rayslam_demo {
using namespace rayslam;

struct Options {
  std::string trajectory;  ///< empty: the default (fr1_xyz, or synthetic:loop without ../shared/data)
  std::string format = "auto", noise = "default", camera = "pinhole", policy = "par", out;
  int frames = 0, stride = 0;  ///< 0: the default (80 at stride 10; --imu: 150 at stride 4)
  int width = 512, height = 384, window = 0, backend_iters = 10, memory_every = 0;
  int max_keyframes = 0;
  bool calibrated = false, async = false, reuse = false, host_predictions = false, reference = false, imu = false;
  double map_units = 0;  ///< 0: the default (1; --imu: 0.5)
  unsigned seed = 1;
};

/// A lost frame whose view shares this fraction with an earlier keyframe's (ground truth) could be relocalised: the
/// tracker holds frames at true overlaps down to about 0.45 (KITTI at stride 10).
constexpr double kMinRelocOverlap = 0.5;

/// What every run takes: the options, the scene and its predictor, the frames' ground truth, the calibrated model
/// (--calibrated), the pool the par policy runs on, and the IMU readings (--imu; null otherwise).
struct RunInputs {
  const Options& opt;
  const synth::Predictor& scene;
  synth::Network& net;
  const std::vector<io::StampedPose>& gt;
  const residual::PixelLogDepth<double>& calib;
  exec::ThreadPool& pool;
  const std::string& source;
  const ImuRun* imu;
};

Summary run_seq(const RunInputs& in);
Summary run_par(const RunInputs& in);
#ifdef RAYSLAM_DEMO_CUDA
Summary run_cuda(const RunInputs& in);  ///< --policy cuda (demo_cuda.cu; builds with nvcc)
#endif

}  // namespace rayslam_demo
