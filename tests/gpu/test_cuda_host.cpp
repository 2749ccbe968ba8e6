// The compiled CUDA policy (rayslam/cuda_host.hpp, library rayslam::cuda_host) from a host-only translation unit:
// this file is compiled by the C++ compiler, never by nvcc. The System equals exec::seq through it
// (system_parity.hpp), and matching, tracking and backend blocks equal the CPU's for model/loss pairs the other GPU
// tests do not cover. Exit code 77 without a CUDA device.
#define DOCTEST_CONFIG_IMPLEMENT
#include <doctest/doctest.h>

#include <cstdio>
#include <random>

#include "rayslam/cuda_host.hpp"
#include "support/synth_pairs.hpp"
#include "support/track_case.hpp"

#ifdef __CUDACC__
#error "test_cuda_host.cpp must be compiled by the host compiler"
#endif

using GpuContext = rayslam::cuda_host::Context;
using GpuPolicy = rayslam::cuda_host::Policy;
#define GPU_POLICY_NAME "cuda_host::Policy"
#include "system_parity.hpp"

// The compiled wrapper runs System's host path (its entry points take host views).
static_assert(!rayslam::slam::front_end_for<rayslam::cuda_host::Policy>::resident,
              "cuda_host::Policy runs the host front end");

namespace {

rayslam::cuda_host::Context& context() {
  static rayslam::cuda_host::Context ctx;
  return ctx;
}

}  // namespace

TEST_CASE("cuda_host: matching, tracking (Cauchy, PointError) and backend blocks (Tukey, NoLoss) equal exec::seq") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::standard(), 256, 192);
  // Tracking frame (image 1) against keyframe (image 2) with the CPU's matches.
  const rayslam_test::TrackCase t = rayslam_test::make_track_case(P, 5, 105);
  const auto& s = t.s;
  const cuda_host::Policy gpu(context());
  CHECK(!context().name().empty());
  CHECK(context().sm_count() > 0);

  const auto& ma = t.m;
  const auto mb = match::match(gpu, match::MatchParams{}, s.pred.ii.points(), s.pred.ji.points(), s.pred.ii.desc(),
                               s.pred.ji.desc());
  std::size_t same = 0;
  for (std::size_t n = 0; n < ma.idx.size(); ++n) same += ma.idx[n] == mb.idx[n] && ma.valid[n] == mb.valid[n];
  MESSAGE("matching: equal on " << 100.0 * double(same) / double(ma.idx.size()) << " % of pixels");
  CHECK(double(same) >= 0.999 * double(ma.idx.size()));

  const track::TrackInput in = t.in(true);
  const auto& kf = t.kf;
  const auto& q = t.q;
  auto check_track = [&](const auto& model, const auto& loss) {
    const auto a = track::track(exec::seq, track::TrackParams{}, model, loss, in, lie::Sim3d());
    const auto b = track::track(gpu, track::TrackParams{}, model, loss, in, lie::Sim3d());
    CHECK(a.status == Status::ok);
    CHECK(b.status == a.status);
    CHECK(b.match_frac == a.match_frac);
    const double dp = (a.T_kf.params() - b.T_kf.params()).cwiseAbs().maxCoeff();
    MESSAGE("tracking: iterations " << a.iterations << " / " << b.iterations << ", pose difference " << dp);
    CHECK(dp < 1e-5);
  };
  check_track(residual::RayDistance<double>{}, robust::Cauchy<double>{});
  check_track(residual::PointError<double>{}, robust::Huber<double>{});

  // Backend blocks of the two directed edges between the images.
  std::vector<synth::ImagePrediction> kfs = {P.predict_mono(s.T_WCi, 201), kf};
  std::vector<solve::DenseKeyframe> views;
  for (const auto& k : kfs) views.push_back({k.points(), k.conf()});
  solve::DenseEdge e;
  e.i = 0;
  e.j = 1;
  e.idx = ma.idx;
  e.valid = ma.valid;
  e.p_sub = ma.p;
  e.q = q;
  const std::vector<const solve::DenseEdge*> edges = {&e};
  const std::vector<lie::Sim3d> T = {lie::Sim3d(s.T_WCi.so3(), s.T_WCi.translation(), 1.0),
                                     lie::Sim3d(s.T_WCj.so3(), s.T_WCj.translation(), 1.0)};
  const solve::DenseBackendParams prm;
  auto check_blocks = [&](const auto& model, const auto& loss) {
    const auto cpu = solve::detail::HostDenseLinearizer<exec::Seq>{exec::seq, prm, views, edges}.linearize(model, loss, T);
    const auto dev = solve::detail::make_dense_linearizer(gpu, prm, views, edges).linearize(model, loss, T);
    REQUIRE(dev.size() == 1);
    CHECK(std::abs(dev[0].rows - cpu[0].rows) <= cpu[0].rows / 10000);  // float-stored calibrated points: a border may flip
    CHECK(cpu[0].rows > 1000);
    const double dH = (cpu[0].Hm - dev[0].Hm).norm() / cpu[0].Hm.norm();
    MESSAGE("backend blocks: relative difference " << dH);
    CHECK(dH < 1e-4);
  };
  check_blocks(residual::RayDistance<double>{}, robust::Tukey<double>{});
  residual::PixelLogDepth<double> calib;
  const auto& im = P.camera();
  calib.cam = camera::Pinholed::make(im.fx, im.fy, im.cx, im.cy, im.width, im.height);
  check_blocks(calib, robust::NoLoss<double>{});

  // A policy without a context is an error, not a crash; the caller's outputs are untouched.
  std::vector<std::int32_t> idx(ma.idx.size(), -7);
  std::vector<std::uint8_t> valid(ma.idx.size(), 9);
  match::MatchWorkspace ws;
  CHECK_THROWS_AS(match::match_into(cuda_host::Policy{}, match::MatchParams{}, s.pred.ii.points(), s.pred.ji.points(),
                                    s.pred.ii.desc(), s.pred.ji.desc(), nullptr, idx.data(), valid.data(), nullptr, ws),
                  Error);
  CHECK(idx[0] == -7);
  CHECK(valid[0] == 9);
}

int main(int argc, char** argv) {
  if (!rayslam::cuda_host::device_available()) {
    std::printf("SKIPPED: no CUDA device\n");
    return 77;
  }
  doctest::Context ctx(argc, argv);
  return ctx.run();
}
