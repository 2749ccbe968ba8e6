// slam::System on exec::Cuda against exec::seq (the cases: system_parity.hpp), and the resident front end that
// System runs on exec::Cuda against the host path step by step. Exit code 77 without a CUDA device.
#define DOCTEST_CONFIG_IMPLEMENT
#include <doctest/doctest.h>

#include <cstdio>

#include "rayslam/cuda.cuh"

using GpuContext = rayslam::cuda::Context;
using GpuPolicy = rayslam::exec::Cuda;
#define GPU_POLICY_NAME "exec::Cuda"
#include "system_parity.hpp"

static_assert(slam::front_end_for<exec::Cuda>::resident, "exec::Cuda brings a resident front end");
static_assert(!slam::front_end_for<exec::Seq>::resident, "exec::seq runs the host front end");

namespace {

double largest_difference(const std::vector<float>& a, const std::vector<float>& b) {
  REQUIRE(a.size() == b.size());
  double worst = 0;
  for (std::size_t k = 0; k < a.size(); ++k)
    if (std::isfinite(a[k]) || std::isfinite(b[k])) worst = std::max(worst, double(std::abs(a[k] - b[k])));
  return worst;
}

}  // namespace

TEST_CASE("the resident front end equals System's host path frame by frame, and re-uploads a changed map") {
  const auto poses = sweep(8);
  std::vector<Eigen::Vector3d> c;
  for (const auto& p : poses) c.push_back(p.translation());
  const synth::Predictor P(synth::Scene::around(c, 3, 1.5), synth::ImagingModel::pinhole(W, H, 0.8 * W),
                           synth::NoiseModel::standard(), 3);
  synth::Network net(P, poses);
  slam::SystemConfig cfg;
  cfg.width = W;
  cfg.height = H;
  const residual::RayDistance<double> model;
  slam::Keyframe kh, kd;  // host path / resident front end
  const slam::ImagePrediction mono = net.mono(0);
  for (slam::Keyframe* k : {&kh, &kd}) {
    track::fuse(exec::seq, cfg.fusion, k->map, mono.points(), mono.conf());
    k->refresh_conf();
  }
  cuda::Context ctx;
  slam::HostFrontEnd<exec::Seq> host{exec::seq};
  cuda::ResidentFrontEnd fe{exec::Cuda(ctx)};
  lie::Sim3d Th, Td;
  for (int f = 1; f < int(poses.size()); ++f) {
    CAPTURE(f);
    if (f == 5) {  // the caller changes the map on the host (as a map edit would): both paths see the change
      for (slam::Keyframe* k : {&kh, &kd}) {
        for (float& x : k->map.X) x *= 1.01f;
        ++k->map_version;
      }
    }
    const slam::PairPrediction p = net.pair(f, 0);
    const robust::Huber<double> loss;
    const track::TrackResult th = host.track(cfg, model, loss, p.ii, p.ji, kh, kh.conf_avg, Th, true);
    const track::TrackResult td = fe.track(cfg, model, loss, p.ii, p.ji, kd, kd.conf_avg, Td, true);
    host.fuse(cfg, kh, p.ji, th.T_kf);
    fe.fuse(cfg, kd, p.ji, td.T_kf);
    host.keep_matches_as_init();
    fe.keep_matches_as_init();
    Th = th.T_kf;
    Td = td.T_kf;
    REQUIRE(th.status == Status::ok);
    CHECK(td.status == th.status);
    CHECK(td.iterations == th.iterations);
    CHECK(std::abs(td.match_frac - th.match_frac) < 1e-3);
    const double dp = (th.T_kf.params() - td.T_kf.params()).cwiseAbs().maxCoeff();
    const double dX = largest_difference(kh.map.X, kd.map.X), dC = largest_difference(kh.map.C, kd.map.C),
                 dq = largest_difference(kh.conf_avg, kd.conf_avg);
    MESSAGE("frame " << f << ": pose " << dp << ", map X " << dX << ", C " << dC << ", C/N " << dq);
    CHECK(dp < 1e-5);
    CHECK(dX < 1e-4);
    CHECK(dC < 1e-3);
    CHECK(dq < 1e-4);
    CHECK(kd.map.count == kh.map.count);
    CHECK(kd.map.updates == kh.map.updates);
  }
  CHECK(kd.map_version == 1 + 7);  // one edit, seven fusions
  CHECK(kh.map_version == kd.map_version);
}

int main(int argc, char** argv) {
  if (!cuda::device_available()) {
    std::printf("SKIPPED: no CUDA device\n");
    return 77;
  }
  doctest::Context ctx(argc, argv);
  return ctx.run();
}
