// slam::System on exec::Cuda against exec::seq (the cases: system_parity.hpp), and the resident front end that
// System runs on exec::Cuda against the host path step by step. Exit code 77 without a CUDA device.
#include "gpu_test_main.hpp"  // doctest with the GPU tests' main

#include <cmath>
#include <cstdio>
#include <iterator>
#include <limits>
#include <memory>
#include <mutex>
#include <string>
#include <utility>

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

/// The front-end cases' setup: an 8-frame sweep, its synthetic network and a W×H configuration.
struct FrontEndSetup {
  std::vector<SE3d> poses = sweep(8);
  synth::Predictor P = sweep_predictor(poses);
  synth::Network net{P, poses};
  slam::SystemConfig cfg = [] {
    slam::SystemConfig c;
    c.width = W;
    c.height = H;
    return c;
  }();
  residual::RayDistance<double> model;
};

}  // namespace

TEST_CASE("the resident front end equals System's host path frame by frame, and re-uploads a changed map") {
  FrontEndSetup setup;
  synth::Network& net = setup.net;
  const slam::SystemConfig& cfg = setup.cfg;
  const auto& model = setup.model;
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
  // Frames 1–5 against keyframe 0 (the match fraction falls from 0.73 to 0.12 on the host path; from frame 6 on
  // too few pixels overlap to track).
  for (int f = 1; f <= 5; ++f) {
    CAPTURE(f);
    if (f == 3) {  // the caller changes the map on the host (as a map edit would): both paths see the change
      for (slam::Keyframe* k : {&kh, &kd}) {
        std::lock_guard<std::mutex> lk(k->map_mutex);
        k->sync_host();  // the device map comes back first (Keyframe::map_version's rule for host edits)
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
    CHECK(!kh.newer);
    REQUIRE(kd.newer);  // the fused map stays on the device
    host.keep_matches_as_init();
    fe.keep_matches_as_init();
    Th = th.T_kf;
    Td = td.T_kf;
    REQUIRE(th.status == Status::ok);
    CHECK(td.status == th.status);
    CHECK(td.iterations == th.iterations);
    CHECK(std::abs(td.match_frac - th.match_frac) < 1e-3);
    const double dp = (th.T_kf.params() - td.T_kf.params()).cwiseAbs().maxCoeff();
    kd.sync_host_locked();
    CHECK(!kd.newer);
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
  CHECK(kd.map_version == 1 + 5);  // one edit, five fusions
  CHECK(kh.map_version == kd.map_version);
}

TEST_CASE("the resident front end switches keyframes without copying maps back: a lent map is adopted again") {
  FrontEndSetup setup;
  synth::Network& net = setup.net;
  const slam::SystemConfig& cfg = setup.cfg;
  const auto& model = setup.model;
  const robust::Huber<double> loss;
  slam::Keyframe ah, ad, bh, bd;  // keyframes at frames 0 (a) and 4 (b); host path / resident front end
  for (int which = 0; which < 2; ++which) {
    const slam::ImagePrediction mono = net.mono(which ? 4 : 0);
    slam::Keyframe* const host_and_device[2] = {which ? &bh : &ah, which ? &bd : &ad};
    for (slam::Keyframe* k : host_and_device) {
      k->frame = which ? 4 : 0;
      track::fuse(exec::seq, cfg.fusion, k->map, mono.points(), mono.conf());
      k->refresh_conf();
    }
  }
  cuda::Context ctx;
  slam::HostFrontEnd<exec::Seq> host{exec::seq};
  cuda::ResidentFrontEnd fe{exec::Cuda(ctx)};
  lie::Sim3d Tah, Tad, Tbh, Tbd;
  // (frame, keyframe): back and forth, so that a keyframe is tracked again while its fused map is lent to it.
  const std::pair<int, int> steps[] = {{1, 0}, {2, 0}, {5, 1}, {3, 0}, {6, 1}, {7, 1}, {2, 0}, {3, 1}};
  std::shared_ptr<slam::NewerMap> lent_a;
  for (std::size_t s = 0; s < std::size(steps); ++s) {
    const int f = steps[s].first;
    const bool b = steps[s].second == 1;
    CAPTURE(s);
    slam::Keyframe& kh = b ? bh : ah;
    slam::Keyframe& kd = b ? bd : ad;
    lie::Sim3d& Th = b ? Tbh : Tah;
    lie::Sim3d& Td = b ? Tbd : Tad;
    if (s == 5) ad.sync_host_locked();  // as the backend would: a's next track uploads its host copy again
    const slam::PairPrediction p = net.pair(f, kd.frame);
    host.drop_matches_init();
    fe.drop_matches_init();
    const track::TrackResult th = host.track(cfg, model, loss, p.ii, p.ji, kh, kh.conf_avg, Th, false);
    const track::TrackResult td = fe.track(cfg, model, loss, p.ii, p.ji, kd, kd.conf_avg, Td, false);
    REQUIRE(th.status == Status::ok);
    CHECK(td.status == th.status);
    CHECK(td.iterations == th.iterations);
    CHECK((th.T_kf.params() - td.T_kf.params()).cwiseAbs().maxCoeff() < 1e-5);
    host.fuse(cfg, kh, p.ji, th.T_kf);
    fe.fuse(cfg, kd, p.ji, td.T_kf);
    Th = th.T_kf;
    Td = td.T_kf;
    REQUIRE(kd.newer);
    if (s == 3) CHECK(kd.newer == lent_a);  // a's map from step 1, adopted back, not re-uploaded
    if (s == 1) lent_a = ad.newer;
    if (s == 2) CHECK(ad.newer == lent_a);  // b got a map of its own: a's stays lent to a
  }
  for (auto [kh, kd] : {std::pair<slam::Keyframe*, slam::Keyframe*>{&ah, &ad}, {&bh, &bd}}) {
    kd->sync_host_locked();
    CHECK(!kd->newer);
    const double dX = largest_difference(kh->map.X, kd->map.X), dC = largest_difference(kh->map.C, kd->map.C),
                 dq = largest_difference(kh->conf_avg, kd->conf_avg);
    MESSAGE("keyframe at frame " << kd->frame << ": map X " << dX << ", C " << dC << ", C/N " << dq);
    CHECK(dX < 1e-4);
    CHECK(dC < 1e-3);
    CHECK(dq < 1e-4);
    CHECK(kd->map.count == kh->map.count);
    CHECK(kd->map.updates == kh->map.updates);
    CHECK(kd->map_version == kh->map_version);
  }
}

TEST_CASE("System on exec::Cuda from device predictions (UploadingPredictor) equals exec::seq on host ones") {
  const auto poses = sweep(24);
  const synth::Predictor P = sweep_predictor(poses);
  const residual::RayDistance<double> model;
  const Run a = run(P, poses, model, exec::seq, false);

  synth::Network host_net(P, poses);
  cuda::Context ctx;
  cuda::UploadingPredictor<synth::Network> net(host_net, ctx);
  slam::SystemConfig cfg;
  cfg.width = W;
  cfg.height = H;
  cfg.feature_stride = 8;
  slam::System<cuda::UploadingPredictor<synth::Network>, residual::RayDistance<double>, exec::Cuda> sys(
      net, cfg, model, exec::Cuda(ctx));
  for (int f = 0; f < int(poses.size()); ++f) sys.process(f, double(f));
  std::vector<io::StampedPose> gt, est;
  double worst = 0;
  const auto frames = sys.frame_poses();
  REQUIRE(frames.size() == a.frames.size());
  for (std::size_t k = 0; k < frames.size(); ++k) {
    est.push_back({frames[k].timestamp, lie::SE3d(frames[k].T_WC.so3(), frames[k].T_WC.translation())});
    gt.push_back({double(k), poses[k]});
    worst = std::max(worst, (frames[k].T_WC.params() - a.frames[k].params()).cwiseAbs().maxCoeff());
  }
  const double ate = eval::trajectory_ate(gt, est, eval::Alignment::sim3).error.rmse;
  MESSAGE("device predictions: keyframes " << a.keyframes << " / " << sys.num_keyframes() << ", edges " << a.edges
                                           << " / " << sys.state().edges.size() << ", ATE " << a.ate << " / " << ate
                                           << " m, largest pose parameter difference " << worst << ", upload "
                                           << net.upload_s() << " s");
  CHECK(sys.num_keyframes() == a.keyframes);
  CHECK(int(sys.state().edges.size()) == a.edges);
  CHECK(std::abs(ate - a.ate) < 1e-4);
  CHECK(worst < system_parity::kPoseTolerance);
}

TEST_CASE("match_pairs on device predictions (one batched launch) equals match_pair on host ones, edge by edge") {
  const auto poses = sweep(6);
  const synth::Predictor P = sweep_predictor(poses);
  synth::Network net(P, poses);
  cuda::Context ctx;
  slam::SystemConfig cfg;
  cfg.width = W;
  cfg.height = H;
  std::vector<slam::PairPrediction> host;
  std::vector<cuda::DevicePairPrediction> dev;
  std::vector<std::pair<int, int>> ij;
  for (int k = 1; k < 5; ++k)
    for (int dir = 0; dir < 2; ++dir) {
      const int i = dir ? k : 0, j = dir ? 0 : k;
      host.push_back(net.pair(i, j));
      dev.push_back({cuda::DeviceImagePrediction(ctx, host.back().ii), cuda::DeviceImagePrediction(ctx, host.back().ji)});
      ij.emplace_back(i, j);
    }
  std::vector<const cuda::DevicePairPrediction*> ptrs;
  for (const auto& d : dev) ptrs.push_back(&d);
  match::MatchWorkspace ws;
  const std::vector<slam::DirectedEdge> batched = match_pairs(exec::Cuda(ctx), cfg, ptrs, ij, ws);
  REQUIRE(batched.size() == host.size());
  for (std::size_t k = 0; k < host.size(); ++k) {
    CAPTURE(k);
    const slam::DirectedEdge one = slam::match_pair(exec::seq, cfg, host[k], ij[k].first, ij[k].second, ws);
    const auto& a = one.edge;
    const auto& b = batched[k].edge;
    CHECK(b.i == a.i);
    CHECK(b.j == a.j);
    CHECK(b.uid != 0);
    REQUIRE(b.idx.size() == a.idx.size());
    REQUIRE(b.p_sub.size() == a.p_sub.size());
    std::size_t same = 0;
    double dq = 0;
    for (std::size_t n = 0; n < a.idx.size(); ++n) {
      same += a.idx[n] == b.idx[n] && a.valid[n] == b.valid[n];
      if (a.idx[n] == b.idx[n]) dq = std::max(dq, double(std::abs(a.q[n] - b.q[n])));
    }
    const double frac_same = double(same) / double(a.idx.size());
    MESSAGE("edge " << k << ": idx and valid equal on " << 100.0 * frac_same << " %, match fraction " << one.frac
                    << " / " << batched[k].frac << ", largest q difference " << dq);
    CHECK(frac_same >= 0.999);
    CHECK(std::abs(one.frac - batched[k].frac) < 1e-3);
    CHECK(dq == 0.0);
  }
}

TEST_CASE("check_prediction names a device prediction's first bad pixel as ImagePrediction::check does") {
  const auto poses = sweep(2);
  const synth::Predictor P(synth::Scene::around({poses[0].translation()}, 3, 1.5),
                           synth::ImagingModel::pinhole(W, H, 0.8 * W), synth::NoiseModel::standard(), 3);
  synth::Network net(P, poses);
  cuda::Context ctx;
  slam::ImagePrediction h = net.pair(1, 0).ii;
  CHECK_NOTHROW(cuda::check_prediction(cuda::DeviceImagePrediction(ctx, h), W, H, "pair"));
  CHECK_THROWS_WITH_AS(cuda::check_prediction(cuda::DeviceImagePrediction(ctx, h), W + 1, H, "pair"),
                       doctest::Contains("expected"), Error);
  auto message = [](auto&& f) {
    try {
      f();
    } catch (const Error& e) {
      std::string m = e.what();  // "rayslam: <message> (file:line)"
      m = m.substr(m.find("pair:"));
      return m.substr(0, m.rfind(" ("));  // without the file and line, which differ
    }
    return std::string("no error");
  };
  const int bad[3] = {W * 7 + 5, W * 40 + 90, W * 3 + 2};
  for (int kind = 0; kind < 3; ++kind) {
    slam::ImagePrediction b = h;
    const std::size_t k = std::size_t(bad[kind]);
    if (kind == 0) b.Q[k] = -1.f;                                                       // negative confidence
    if (kind == 1) b.X[3 * k + 1] = std::numeric_limits<float>::quiet_NaN();            // NaN point, C > 0
    if (kind == 2) b.D[std::size_t(slam::ImagePrediction::desc_dim) * k + 3] = INFINITY;  // bad descriptor
    if (kind == 1) b.C[k] = 2.f;
    if (kind == 2) b.D[std::size_t(slam::ImagePrediction::desc_dim) * (k + W) + 1] = INFINITY;  // a later one
    const std::string host = message([&] { b.check(W, H, "pair"); });
    const std::string dev = message([&] { cuda::check_prediction(cuda::DeviceImagePrediction(ctx, b), W, H, "pair"); });
    CAPTURE(kind);
    CHECK(host != "no error");
    CHECK(dev == host);
  }
}

int main(int argc, char** argv) { return rayslam_test::run_gpu_doctest(argc, argv); }
