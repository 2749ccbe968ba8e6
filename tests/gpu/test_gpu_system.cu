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

static_assert(slam::detail::resident_front_end<exec::Cuda>::value, "exec::Cuda brings a resident front end");
static_assert(!slam::detail::resident_front_end<exec::Seq>::value, "exec::seq runs System's host path");

namespace {

/// System's host path for one frame (track_against, then fuse_into) on exec::seq.
track::TrackResult host_frame(const slam::SystemConfig& cfg, const residual::RayDistance<double>& model,
                              const slam::PairPrediction& p, slam::Keyframe& kf, const lie::Sim3d& T0,
                              std::vector<std::int32_t>& prev) {
  const int N = p.ii.size();
  const std::size_t n_px = static_cast<std::size_t>(N);
  std::vector<std::int32_t> idx(n_px);
  std::vector<std::uint8_t> valid(n_px);
  std::vector<float> q(n_px), psub(2 * n_px);
  match::MatchWorkspace ws;
  match::match_into(exec::seq, cfg.matching, p.ii.points(), p.ji.points(), p.ii.desc(), p.ji.desc(),
                    prev.size() == std::size_t(N) ? prev.data() : nullptr, idx.data(), valid.data(), psub.data(), ws);
  for (std::size_t n = 0; n < n_px; ++n) q[n] = std::sqrt(p.ii.Q[std::size_t(idx[n])] * p.ji.Q[n]);
  track::TrackInput in;
  in.X_frame = p.ii.points();
  in.C_frame = p.ii.conf();
  in.X_kf = PointmapView<const float>(kf.map.X.data(), kf.map.width, kf.map.height);
  in.C_kf = ImageView<const float, 1>(kf.conf_avg.data(), kf.map.width, kf.map.height);
  in.idx = idx.data();
  in.valid = valid.data();
  in.q = q.data();
  in.p_sub = psub.data();
  const track::TrackResult tr = track::track(exec::seq, cfg.tracking, model, robust::Huber<double>{}, in, T0);
  std::vector<float> moved(3 * n_px);
  for (int n = 0; n < N; ++n) {
    const Eigen::Vector3d x = tr.T_kf.act(point_at(p.ji.points(), n).cast<double>());
    for (int c = 0; c < 3; ++c) moved[3 * std::size_t(n) + std::size_t(c)] = float(x[c]);
  }
  track::fuse(exec::seq, cfg.fusion, kf.map, PointmapView<const float>(moved.data(), p.ii.width, p.ii.height),
              p.ji.conf());
  kf.refresh_conf();
  prev = idx;
  return tr;
}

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
  cuda::ResidentFrontEnd fe{exec::Cuda(ctx)};
  std::vector<std::int32_t> prev;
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
    const track::TrackResult th = host_frame(cfg, model, p, kh, Th, prev);
    const track::TrackResult td = fe.track(cfg, model, robust::Huber<double>{}, p.ii, p.ji, kd, kd.conf_avg, Td, f > 1);
    {
      std::lock_guard<std::mutex> l(kd.map_mutex);
      fe.fuse(cfg, kd, p.ji, td.T_kf);
    }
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
}

int main(int argc, char** argv) {
  if (!cuda::device_available()) {
    std::printf("SKIPPED: no CUDA device\n");
    return 77;
  }
  doctest::Context ctx(argc, argv);
  return ctx.run();
}
