// The compiled CUDA policy (rayslam/cuda_host.hpp, library rayslam::cuda_host) from a host-only translation unit:
// this file is compiled by the C++ compiler, never by nvcc. The System equals exec::seq through it
// (system_parity.hpp), and matching, tracking and backend blocks equal the CPU's for model/loss pairs the other GPU
// tests do not cover. Exit code 77 without a CUDA device.
#define DOCTEST_CONFIG_IMPLEMENT
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <random>
#include <string>
#include <type_traits>
#include <vector>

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

namespace {

/// Device memory holding a copy of n elements of T, freed at scope exit.
template <class T>
struct DeviceCopy {
  T* data = nullptr;
  DeviceCopy(const T* host, std::size_t n, std::size_t offset_bytes = 0) {
    const cuda_host::Policy policy(context());
    base = cuda_host::device_allocate(policy, n * sizeof(T) + offset_bytes + 16);
    data = reinterpret_cast<T*>(static_cast<unsigned char*>(base) + offset_bytes);
    cuda_host::device_copy(policy, data, host, n * sizeof(T));
  }
  DeviceCopy(const DeviceCopy&) = delete;
  DeviceCopy& operator=(const DeviceCopy&) = delete;
  ~DeviceCopy() { cuda_host::device_free(base); }
  std::vector<T> download(std::size_t n) const {
    std::vector<T> h(n);
    cuda_host::device_copy(cuda_host::Policy(context()), h.data(), data, n * sizeof(T));
    return h;
  }

 private:
  void* base = nullptr;
};

/// Refinement of integer starts over device arrays (image 1 re-laid as chunk planes on the device, from aligned and
/// from unaligned descriptors) against the host's refine_matches_into.
template <class T>
void check_device_refinement(const synth::PairPrediction& pred, const match::MatchResult& m) {
  const ImageView<const float, 24> D11f = pred.ii.desc(), D21f = pred.ji.desc();
  const int W = D11f.width, H = D11f.height;
  const std::size_t N = std::size_t(W) * H;
  std::vector<T> d11(N * 24), d21(N * 24);
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u)
      for (int c = 0; c < 24; ++c) {
        d11[(std::size_t(v) * W + u) * 24 + c] = T(D11f.at(u, v)[c]);
        d21[(std::size_t(v) * W + u) * 24 + c] = T(D21f.at(u, v)[c]);
      }
  std::vector<std::int64_t> p_in(2 * N);
  std::mt19937 rng(17);
  std::uniform_int_distribution<int> jitter(-3, 3);
  for (std::size_t n = 0; n < N; ++n) {  // the matches moved by a few pixels, some outside the image
    p_in[2 * n] = m.idx[n] % W + jitter(rng);
    p_in[2 * n + 1] = m.idx[n] / W + jitter(rng);
  }
  match::MatchParams prm;  // radius 3, dilation_max 5 … 1 as the reference
  const ImageView<const T, 24> D11(d11.data(), W, H);
  std::vector<std::int64_t> host(2 * N);
  match::refine_matches_into(exec::seq, prm, D11, d21.data(), p_in.data(), std::ptrdiff_t(N), host.data());
  const DeviceCopy<T> dd21(d21.data(), d21.size());
  const DeviceCopy<std::int64_t> dp(p_in.data(), p_in.size());
  std::vector<std::vector<std::int64_t>> runs;
  for (std::size_t offset : {std::size_t(0), sizeof(T)}) {  // 16-byte aligned rows, then rows off by one element
    const DeviceCopy<T> dd11(d11.data(), d11.size(), offset);
    DeviceCopy<std::int64_t> dout(p_in.data(), p_in.size());
    cuda_host::device_refine_matches(cuda_host::Policy(context()), prm, ImageView<const T, 24>(dd11.data, W, H),
                                     dd21.data, dp.data, (long long)N, dout.data);
    runs.push_back(dout.download(2 * N));
  }
  CHECK(runs[0] == runs[1]);
  std::size_t same = 0;
  for (std::size_t k = 0; k < 2 * N; ++k) same += runs[0][k] == host[k];
  MESSAGE("refinement (" << std::string(std::is_same<T, float>::value ? "float" : "half") << ") on device arrays: equal on "
                         << 100.0 * double(same) / double(2 * N) << " % of coordinates");
  // The same scores in the same order (refine.hpp), but for ties broken by the host's fused multiply–adds.
  CHECK(double(same) >= 0.999 * double(2 * N));
}

}  // namespace

TEST_CASE("cuda_host: refinement and the dense backend over device arrays equal the host's") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::standard(), 256, 192);
  const rayslam_test::TrackCase t = rayslam_test::make_track_case(P, 7, 107);
  check_device_refinement<float>(t.s.pred, t.m);
  check_device_refinement<Eigen::half>(t.s.pred, t.m);

  // The backend over views of device memory (read in place) and over the same data on the host (uploaded).
  const cuda_host::Policy gpu(context());
  std::vector<synth::ImagePrediction> kfs = {P.predict_mono(t.s.T_WCi, 301), t.kf};
  const std::size_t N = std::size_t(kfs[0].points().width) * kfs[0].points().height;
  std::vector<solve::DenseKeyframe> host_kfs, dev_kfs;
  std::vector<std::unique_ptr<DeviceCopy<float>>> keep;
  for (const auto& k : kfs) {
    host_kfs.push_back({k.points(), k.conf()});
    keep.push_back(std::make_unique<DeviceCopy<float>>(k.points().data, 3 * N));
    keep.push_back(std::make_unique<DeviceCopy<float>>(k.conf().data, N));
    dev_kfs.push_back({PointmapView<const float>(keep[keep.size() - 2]->data, k.points().width, k.points().height),
                       ImageView<const float, 1>(keep.back()->data, k.points().width, k.points().height)});
  }
  std::vector<std::int64_t> idx64(t.m.idx.begin(), t.m.idx.end());
  const DeviceCopy<std::int64_t> didx(idx64.data(), N);
  const DeviceCopy<std::uint8_t> dvalid(t.m.valid.data(), N);
  const DeviceCopy<float> dq(t.q.data(), N);
  DenseMatchesView hm, dm;
  hm.idx64 = idx64.data();
  hm.valid = t.m.valid.data();
  hm.q = t.q.data();
  dm.idx64 = didx.data;
  dm.valid = dvalid.data;
  dm.q = dq.data;
  const std::vector<solve::DenseEdge> host_edges = {solve::DenseEdge::viewing(0, 1, hm)};
  const std::vector<solve::DenseEdge> dev_edges = {solve::DenseEdge::viewing(0, 1, dm)};
  const std::vector<lie::Sim3d> T0 = {lie::Sim3d(t.s.T_WCi.so3(), t.s.T_WCi.translation(), 1.0),
                                      lie::Sim3d(t.s.T_WCj.so3(), t.s.T_WCj.translation(), 1.05)};
  const solve::DenseBackendParams prm;
  const residual::RayDistance<double> model;
  const robust::Huber<double> loss;
  std::vector<lie::Sim3d> Th = T0, Td = T0, Ts = T0;
  const auto rh = solve::optimize_dense(gpu, prm, model, loss, host_kfs, host_edges, Th);
  const auto rd = solve::optimize_dense(gpu, prm, model, loss, dev_kfs, dev_edges, Td);
  const auto rs = solve::optimize_dense(exec::seq, prm, model, loss, host_kfs, host_edges, Ts);
  CHECK(rh.status == Status::ok);
  CHECK(rd.status == rh.status);
  CHECK(rd.iterations == rh.iterations);
  CHECK(rd.used_edges == 1);
  CHECK(rd.final_cost == rh.final_cost);  // the same bytes on the device either way: the same numbers
  CHECK((Td[1].params() - Th[1].params()).cwiseAbs().maxCoeff() == 0.0);
  const double ds = (Td[1].params() - Ts[1].params()).cwiseAbs().maxCoeff();
  MESSAGE("backend over device arrays: cost " << rh.initial_cost << " -> " << rd.final_cost << ", pose difference to "
                                              << "exec::seq " << ds);
  CHECK(rd.final_cost < rd.initial_cost);
  CHECK(ds < 1e-4);  // the device linearises in mixed precision (README)
  // The caller's device arrays are read, never written.
  CHECK(didx.download(N) == idx64);
  CHECK(dvalid.download(N) == t.m.valid);
}

namespace {

/// Every group and operation of LieBatch in scalar S over a broadcast, strided batch: the device's output equals the
/// host's lie_batch_item on the same description (the same function, compiled for each side).
template <template <class> class G, class S>
void check_lie_batch_on_device(lie::LieBatch::Group group, std::mt19937& rng) {
  using LB = lie::LieBatch;
  constexpr int P = G<S>::num_parameters, D = G<S>::DoF;
  constexpr int A = 5, B = 4;  // batch (A, B): operand 0 of shape (A, 1, ·) with row stride 2·P, operand 1 (1, B, ·)
  std::normal_distribution<double> nd(0.0, 0.4);
  std::vector<S> xi(std::size_t(A) * D), el(std::size_t(A) * 2 * P), el2(std::size_t(B) * P), pts(std::size_t(B) * 3);
  for (int a = 0; a < A; ++a) {
    Eigen::Matrix<S, D, 1> x;
    for (int c = 0; c < D; ++c) x[c] = S(nd(rng));
    for (int c = 0; c < D; ++c) xi[std::size_t(a * D + c)] = x[c];
    const auto p = G<S>::exp(x).params();
    for (int c = 0; c < P; ++c) el[std::size_t(a * 2 * P + c)] = p[c], el[std::size_t(a * 2 * P + P + c)] = S(-99);
  }
  for (int b = 0; b < B; ++b) {
    Eigen::Matrix<S, D, 1> x;
    for (int c = 0; c < D; ++c) x[c] = S(nd(rng));
    const auto p = G<S>::exp(x).params();
    for (int c = 0; c < P; ++c) el2[std::size_t(b * P + c)] = p[c];
    for (int c = 0; c < 3; ++c) pts[std::size_t(b * 3 + c)] = S(3 * nd(rng));
  }
  const GpuPolicy policy(context());
  auto to_device = [&](const std::vector<S>& v) {
    void* d = cuda_host::device_allocate(policy, v.size() * sizeof(S));
    cuda_host::device_copy(policy, d, v.data(), v.size() * sizeof(S));
    return d;
  };
  void* dxi = to_device(xi);
  void* del = to_device(el);
  void* del2 = to_device(el2);
  void* dpts = to_device(pts);
  const int M = G<S>::num_parameters == 4 ? 3 : 4;
  const struct {
    LB::Op op;
    int out_size;
    bool binary;
  } ops[] = {{LB::exp, P, false},      {LB::log, D, false},         {LB::inverse, P, false}, {LB::compose, P, true},
             {LB::act, 3, true},       {LB::adjoint, D * D, false}, {LB::matrix, M * M, false}};
  for (const auto& o : ops) {
    CAPTURE(int(group));
    CAPTURE(int(o.op));
    LB L;
    L.group = group;
    L.op = o.op;
    L.is_double = std::is_same<S, double>::value;
    L.ndim = o.binary ? 2 : 1;
    L.shape[0] = A;
    L.shape[1] = B;
    L.count = o.binary ? A * B : A;
    L.out_size = o.out_size;
    L.in[0].data = o.op == LB::exp ? static_cast<const void*>(xi.data()) : el.data();
    L.in[0].batch_stride[0] = o.op == LB::exp ? D : 2 * P;
    if (o.binary) {
      L.in[1].data = o.op == LB::act ? static_cast<const void*>(pts.data()) : el2.data();
      L.in[1].batch_stride[1] = o.op == LB::act ? 3 : P;
    }
    std::vector<S> host(std::size_t(L.count) * std::size_t(L.out_size)), dev(host.size(), S(7));
    L.out = host.data();
    for (long long i = 0; i < L.count; ++i) lie::lie_batch_item<G, S>(L, i);
    LB Ld = L;
    Ld.in[0].data = o.op == LB::exp ? dxi : del;
    if (o.binary) Ld.in[1].data = o.op == LB::act ? dpts : del2;
    void* dout = cuda_host::device_allocate(policy, host.size() * sizeof(S));
    Ld.out = dout;
    cuda_host::device_lie_batch(policy, Ld);
    cuda_host::device_copy(policy, dev.data(), dout, dev.size() * sizeof(S));
    cuda_host::device_free(dout);
    double worst = 0;
    for (std::size_t k = 0; k < host.size(); ++k)
      worst = std::max(worst, std::abs(double(host[k]) - double(dev[k])) / (1.0 + std::abs(double(host[k]))));
    // The same expressions; the device may contract a·b + c into one rounding where the host does not.
    CHECK(worst <= (std::is_same<S, double>::value ? 1e-12 : 1e-5));
  }
  for (void* d : {dxi, del, del2, dpts}) cuda_host::device_free(d);
}

}  // namespace

TEST_CASE("cuda_host: batched SO3/SE3/Sim3 operations on device arrays equal the host's lie_batch_item") {
  std::mt19937 rng(20261224);
  check_lie_batch_on_device<lie::SO3, float>(lie::LieBatch::so3, rng);
  check_lie_batch_on_device<lie::SO3, double>(lie::LieBatch::so3, rng);
  check_lie_batch_on_device<lie::SE3, float>(lie::LieBatch::se3, rng);
  check_lie_batch_on_device<lie::SE3, double>(lie::LieBatch::se3, rng);
  check_lie_batch_on_device<lie::Sim3, float>(lie::LieBatch::sim3, rng);
  check_lie_batch_on_device<lie::Sim3, double>(lie::LieBatch::sim3, rng);
  // A description out of range is an error, not a launch.
  lie::LieBatch bad;
  bad.ndim = 9;
  CHECK_THROWS_AS(cuda_host::device_lie_batch(GpuPolicy(context()), bad), Error);
}

int main(int argc, char** argv) {
  if (!rayslam::cuda_host::device_available()) {
    std::printf("SKIPPED: no CUDA device\n");
    return 77;
  }
  doctest::Context ctx(argc, argv);
  return ctx.run();
}
