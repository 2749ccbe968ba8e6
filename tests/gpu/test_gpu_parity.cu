// exec::Cuda against exec::seq on synthetic pairs: matching (float and half descriptors, batched), tracking (both
// residual models, with and without the graduated robust scale), fusion (every per-pixel mode), the backend's
// per-edge blocks and a whole optimisation; CUDA failures as rayslam::Error. Exit code 77 without a CUDA device.
#include "gpu_test_main.hpp"  // doctest with the GPU tests' main

#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "rayslam/core/uid.hpp"
#include "rayslam/cuda.cuh"
#include "rayslam/residual/models.hpp"
#include "support/double_only_loss.hpp"
#include "support/synth_pairs.hpp"
#include "support/track_case.hpp"

using namespace rayslam;
using lie::Sim3d;

namespace {

constexpr int W = 256, H = 192;

cuda::Context& context() { return rayslam_test::gpu_context(); }

using rayslam_test::pair_with_motion;

double fraction_equal(const std::vector<std::int32_t>& a, const std::vector<std::int32_t>& b) {
  std::size_t same = 0;
  for (std::size_t k = 0; k < a.size(); ++k) same += a[k] == b[k];
  return double(same) / double(a.size());
}

double fraction_equal(const std::vector<std::uint8_t>& a, const std::vector<std::uint8_t>& b) {
  std::size_t same = 0;
  for (std::size_t k = 0; k < a.size(); ++k) same += a[k] == b[k];
  return double(same) / double(a.size());
}

}  // namespace

TEST_CASE("cuda matching equals seq on >= 99.9 % of pixels (float descriptors, several pairs)") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::standard(), W, H);
  exec::Cuda gpu(context());
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    const auto s = pair_with_motion(P, seed);
    const auto a = match::match(exec::seq, match::MatchParams{}, s.pred.ii.points(), s.pred.ji.points(), s.pred.ii.desc(),
                                s.pred.ji.desc());
    const auto b = match::match(gpu, match::MatchParams{}, s.pred.ii.points(), s.pred.ji.points(), s.pred.ii.desc(),
                                s.pred.ji.desc());
    const double fi = fraction_equal(a.idx, b.idx), fv = fraction_equal(a.valid, b.valid);
    MESSAGE("pair " << seed << ": idx equal on " << 100 * fi << " %, valid on " << 100 * fv << " %, valid "
                    << a.num_valid << " / " << b.num_valid);
    CHECK(fi >= 0.999);
    CHECK(fv >= 0.999);
    CHECK(std::abs(a.num_valid - b.num_valid) <= int(0.001 * a.idx.size()));
  }
}

TEST_CASE("cuda matching with half descriptors, an initial guess and no refinement equals seq") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::standard(), W, H);
  exec::Cuda gpu(context());
  const auto s = pair_with_motion(P, 11);
  std::vector<Eigen::half> d1(s.pred.ii.D.size()), d2(s.pred.ji.D.size());
  for (std::size_t k = 0; k < d1.size(); ++k) d1[k] = Eigen::half(s.pred.ii.D[k]);
  for (std::size_t k = 0; k < d2.size(); ++k) d2[k] = Eigen::half(s.pred.ji.D[k]);
  const ImageView<const Eigen::half, 24> D1(d1.data(), W, H), D2(d2.data(), W, H);
  const auto first = match::match(exec::seq, match::MatchParams{}, s.pred.ii.points(), s.pred.ji.points(), D1, D2);
  const auto a = match::match(exec::seq, match::MatchParams{}, s.pred.ii.points(), s.pred.ji.points(), D1, D2, &first.idx);
  const auto b = match::match(gpu, match::MatchParams{}, s.pred.ii.points(), s.pred.ji.points(), D1, D2, &first.idx);
  CHECK(fraction_equal(a.idx, b.idx) >= 0.999);
  CHECK(fraction_equal(a.valid, b.valid) >= 0.999);
  match::MatchParams nr;
  nr.dilation_max = 0;
  const auto c = match::match(exec::seq, nr, s.pred.ii.points(), s.pred.ji.points(), D1, D2);
  const auto d = match::match(gpu, nr, s.pred.ii.points(), s.pred.ji.points(), D1, D2);
  CHECK(fraction_equal(c.idx, d.idx) >= 0.999);
  // The sub-pixel LM result: float arithmetic (the device contracts to FMA) can steer a few pixels' accept/reject
  // decisions differently; ≥ 99.9 % agree to 0.01 px.
  double worst = 0;
  std::size_t off = 0;
  for (std::size_t k = 0; k < c.p.size(); ++k) {
    const double e = std::abs(c.p[k] - d.p[k]);
    worst = std::max(worst, e);
    off += e > 0.01;
  }
  MESSAGE("sub-pixel LM result: " << off << " of " << c.p.size() << " coordinates differ by > 0.01 px, largest "
                                  << worst << " px");
  CHECK(double(off) <= 1e-3 * double(c.p.size()));
}

TEST_CASE("cuda batched matching equals one pair at a time") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::standard(), W, H);
  cuda::Context& ctx = context();
  std::vector<rayslam_test::SynthPair> ps;
  for (std::uint64_t seed = 21; seed <= 23; ++seed) ps.push_back(pair_with_motion(P, seed));
  const std::size_t N = std::size_t(W) * H;
  std::vector<cuda::DeviceBuffer<float>> X(6), D(6);
  std::vector<cuda::DeviceBuffer<std::int32_t>> idx(3);
  std::vector<cuda::DeviceBuffer<std::uint8_t>> valid(3);
  using Pair = cuda::MatchPair<float, float, 24>;
  std::vector<Pair> batch;
  for (int k = 0; k < 3; ++k) {
    X[2 * k].upload(ps[k].pred.ii.X, ctx.stream());
    X[2 * k + 1].upload(ps[k].pred.ji.X, ctx.stream());
    D[2 * k].upload(ps[k].pred.ii.D, ctx.stream());
    D[2 * k + 1].upload(ps[k].pred.ji.D, ctx.stream());
    Pair p;
    p.X11 = PointmapView<const float>(X[2 * k].data(), W, H);
    p.X21 = PointmapView<const float>(X[2 * k + 1].data(), W, H);
    p.D11 = ImageView<const float, 24>(D[2 * k].data(), W, H);
    p.D21 = ImageView<const float, 24>(D[2 * k + 1].data(), W, H);
    p.idx_out = idx[k].reserve(N);
    p.valid_out = valid[k].reserve(N);
    batch.push_back(p);
  }
  cuda::match_batch_device(ctx, match::MatchParams{}, batch);
  ctx.synchronize();
  exec::Cuda gpu(ctx);
  for (int k = 0; k < 3; ++k) {
    std::vector<std::int32_t> bi(N);
    std::vector<std::uint8_t> bv(N);
    idx[k].download(bi.data(), N, ctx.stream());
    valid[k].download(bv.data(), N, ctx.stream());
    ctx.synchronize();
    const auto one = match::match(gpu, match::MatchParams{}, ps[k].pred.ii.points(), ps[k].pred.ji.points(),
                                  ps[k].pred.ii.desc(), ps[k].pred.ji.desc());
    CHECK(bi == one.idx);  // same kernels, same inputs: identical
    CHECK(bv == one.valid);
  }
}

namespace {

/// Frame f = image 1, keyframe k = image 2 of a pair (the system's tracking set-up), matched on the CPU.
using TrackSetup = rayslam_test::TrackCase;

TrackSetup track_setup(const synth::Predictor& P, std::uint64_t seed) {
  return rayslam_test::make_track_case(P, seed, seed + 100);
}

template <class Model, class Loss>
void check_track_parity(const Model& model, const Loss& loss, const TrackSetup& t, bool sub_pixel, bool anneal) {
  track::TrackParams prm;
  prm.anneal_robust_scale = anneal;
  exec::Cuda gpu(context());
  const auto a = track::track(exec::seq, prm, model, loss, t.in(sub_pixel), Sim3d());
  const auto b = track::track(gpu, prm, model, loss, t.in(sub_pixel), Sim3d());
  CHECK(a.status == Status::ok);
  CHECK(b.status == a.status);
  CHECK(b.match_frac == a.match_frac);
  CHECK(b.kf_match_frac == a.kf_match_frac);
  CHECK(b.unique_frac == a.unique_frac);
  const double dp = (a.T_kf.params() - b.T_kf.params()).cwiseAbs().maxCoeff();
  MESSAGE("iterations " << a.iterations << " / " << b.iterations << ", largest pose parameter difference " << dp
                        << ", cost " << a.cost << " / " << b.cost);
  CHECK(dp < 1e-5);
  CHECK(std::abs(a.cost - b.cost) <= 1e-6 * std::max(1.0, a.cost));
}

}  // namespace

TEST_CASE("cuda tracking equals seq: ray + distance and pixel + log-depth, Huber, sub-pixel, annealed Tukey") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::standard(), W, H);
  for (std::uint64_t seed = 31; seed <= 33; ++seed) {
    const TrackSetup t = track_setup(P, seed);
    check_track_parity(residual::RayDistance<double>{}, robust::Huber<double>{}, t, false, false);
    check_track_parity(residual::RayDistance<double>{}, robust::Huber<double>{}, t, true, false);
    residual::PixelLogDepth<double> calib;
    const auto& im = P.camera();
    calib.cam = camera::Pinholed::make(im.fx, im.fy, im.cx, im.cy, im.width, im.height);
    check_track_parity(calib, robust::Huber<double>{}, t, true, false);
    check_track_parity(residual::RayDistance<double>{}, robust::Tukey<double>{}, t, false, true);
  }
}

TEST_CASE("cuda tracking statuses and errors match the CPU: too few matches, bad idx, no context") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::standard(), W, H);
  TrackSetup t = track_setup(P, 41);
  exec::Cuda gpu(context());
  std::vector<std::uint8_t> none(t.m.valid.size(), 0);
  track::TrackInput in = t.in(false);
  in.valid = none.data();
  CHECK(track::track(gpu, track::TrackParams{}, residual::RayDistance<double>{}, robust::Huber<double>{}, in, Sim3d())
            .status == Status::too_few_matches);
  std::vector<std::int32_t> bad = t.m.idx;
  std::size_t first = 0;
  while (!t.m.valid[first]) ++first;
  bad[first] = W * H + 5;
  in = t.in(false);
  in.idx = bad.data();
  CHECK_THROWS_AS(track::track(gpu, track::TrackParams{}, residual::RayDistance<double>{}, robust::Huber<double>{}, in,
                               Sim3d()),
                  Error);
  try {
    track::track(gpu, track::TrackParams{}, residual::RayDistance<double>{}, robust::Huber<double>{}, in, Sim3d());
  } catch (const Error& e) {
    CHECK(std::string(e.what()).find("idx[" + std::to_string(first) + "]") != std::string::npos);
  }
  // The context still works after an error.
  CHECK(track::track(gpu, track::TrackParams{}, residual::RayDistance<double>{}, robust::Huber<double>{}, t.in(false),
                     Sim3d()).status == Status::ok);
  CHECK_THROWS_AS(track::track(exec::Cuda{}, track::TrackParams{}, residual::RayDistance<double>{},
                               robust::Huber<double>{}, t.in(false), Sim3d()),
                  Error);
}

TEST_CASE("CUDA runtime failures become rayslam::Error naming the call") {
  cuda::DeviceBuffer<double> huge;
  try {
    huge.reserve(std::size_t(1) << 45);  // 256 TiB
    FAIL("no error");
  } catch (const Error& e) {
    const std::string w = e.what();
    MESSAGE(w);
    CHECK(w.find("cudaMalloc") != std::string::npos);
    CHECK(w.find("cudaErrorMemoryAllocation") != std::string::npos);
  }
  CHECK(huge.data() == nullptr);
  // The context is still usable afterwards.
  cuda::DeviceBuffer<float> small(16);
  CHECK(small.data() != nullptr);
}

TEST_CASE("cuda fusion equals seq for every per-pixel mode, NaN and zero confidence included") {
  const int N = 4000;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<float> u(-2.f, 2.f), uc(0.f, 3.f);
  auto make = [&](std::vector<float>& X, std::vector<float>& C) {
    X.resize(3 * N);
    C.resize(N);
    for (auto& x : X) x = u(rng);
    for (auto& c : C) c = uc(rng);
    for (int n = 0; n < N; n += 37) X[3 * n + 1] = std::nanf("");
    for (int n = 5; n < N; n += 41) C[n] = 0.f;
  };
  std::vector<std::vector<float>> Xs(4), Cs(4);
  for (int k = 0; k < 4; ++k) make(Xs[k], Cs[k]);
  exec::Cuda gpu(context());
  for (auto mode : {track::FusionMode::weighted_pointmap, track::FusionMode::weighted_spherical,
                    track::FusionMode::recent, track::FusionMode::first, track::FusionMode::best_score,
                    track::FusionMode::indep_conf}) {
    track::CanonicalMap a, b;
    for (int k = 0; k < 4; ++k) {
      const PointmapView<const float> Xv(Xs[k].data(), 80, 50);
      const ImageView<const float, 1> Cv(Cs[k].data(), 80, 50);
      track::fuse(exec::seq, mode, a, Xv, Cv);
      track::fuse(gpu, mode, b, Xv, Cv);
    }
    CHECK(a.count == b.count);
    CHECK(a.updates == b.updates);
    double worst = 0;
    for (std::size_t k = 0; k < a.X.size(); ++k) {
      if (std::isnan(a.X[k]) != std::isnan(b.X[k])) worst = 1e9;
      else if (!std::isnan(a.X[k])) worst = std::max(worst, double(std::abs(a.X[k] - b.X[k])) / std::max(1.f, std::abs(a.X[k])));
    }
    for (std::size_t k = 0; k < a.C.size(); ++k) worst = std::max(worst, double(std::abs(a.C[k] - b.C[k])));
    MESSAGE("fusion mode " << int(mode) << ": largest difference " << worst);
    CHECK(worst < 1e-5);
  }
}

namespace {

/// Three keyframes of a sweep and the six directed edges between them, matched on the CPU.
struct BackendSetup {
  std::vector<synth::ImagePrediction> kf;
  std::vector<solve::DenseEdge> edges;
  std::vector<Sim3d> T_true, T_init;
  std::vector<solve::DenseKeyframe> views() const {
    std::vector<solve::DenseKeyframe> v;
    for (const auto& k : kf) v.push_back({k.points(), k.conf()});
    return v;
  }
};

BackendSetup backend_setup(const synth::Predictor& P) {
  BackendSetup b;
  std::vector<lie::SE3d> T;
  for (int k = 0; k < 3; ++k)
    T.emplace_back(lie::SO3d::exp(Eigen::Vector3d(0.02 * k, 0.08 * k, 0.0)), Eigen::Vector3d(0.06 * k, 0.01 * k, 0.02 * k));
  std::vector<synth::Render> r;
  for (int k = 0; k < 3; ++k) {
    r.push_back(P.render(T[std::size_t(k)]));
    b.kf.push_back(P.predict_mono(T[std::size_t(k)], 500 + k));
    b.T_true.emplace_back(T[std::size_t(k)].so3(), T[std::size_t(k)].translation(), 1.0);
  }
  std::mt19937_64 rng(7);
  std::normal_distribution<double> g(0.0, 0.01);
  for (int k = 0; k < 3; ++k) {
    Sim3d::Tangent d;
    for (int c = 0; c < 7; ++c) d[c] = k == 0 ? 0.0 : g(rng);
    b.T_init.push_back(Sim3d::exp(d) * b.T_true[std::size_t(k)]);
  }
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      if (i == j) continue;
      const auto pp = P.predict_pair(T[std::size_t(i)], r[std::size_t(i)], T[std::size_t(j)], r[std::size_t(j)],
                                     std::uint64_t(10 * i + j));
      const auto m = match::match(exec::seq, match::MatchParams{}, pp.ii.points(), pp.ji.points(), pp.ii.desc(),
                                  pp.ji.desc());
      solve::DenseEdge e;
      e.i = i;
      e.j = j;
      e.idx = m.idx;
      e.valid = m.valid;
      e.p_sub = m.p;
      e.q.resize(m.idx.size());
      for (std::size_t n = 0; n < e.q.size(); ++n)
        e.q[n] = std::sqrt(b.kf[std::size_t(i)].Q[std::size_t(m.idx[n])] * b.kf[std::size_t(j)].Q[n]);
      b.edges.push_back(std::move(e));
    }
  return b;
}

using rayslam_test::HuberDoubleOnly;  // Huber without cast<float>(): the all-double linearisation
static_assert(cuda::linearizes_in_float<robust::Huber<double>>, "");

/// The float storage of the calibrated model's prepared points (z·K⁻¹[u, v, 1], rounded) may put a correspondence
/// on the other side of the image border than the CPU's double one: allow one row in 10 000.
bool rows_agree(int cpu, int dev) { return std::abs(cpu - dev) <= cpu / 10000; }

}  // namespace

TEST_CASE("cuda backend blocks equal the CPU's per edge (all-double to rounding, mixed to 1e-4 relative), and a whole optimisation agrees") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::standard(), W, H);
  const BackendSetup b = backend_setup(P);
  const auto kfs = b.views();
  std::vector<const solve::DenseEdge*> ptrs;
  for (const auto& e : b.edges) ptrs.push_back(&e);
  exec::Cuda gpu(context());
  {  // A loss without cast<float>(): all in double.
    const solve::DenseBackendParams prm;
    const residual::RayDistance<double> model;
    const HuberDoubleOnly loss;
    const auto cpu = solve::detail::HostDenseLinearizer<exec::Seq>{exec::seq, prm, kfs, ptrs}.linearize(model, loss, b.T_init);
    const auto dev = cuda::device_dense_linearizer(gpu, prm, kfs, ptrs).linearize(model, loss, b.T_init);
    REQUIRE(cpu.size() == dev.size());
    double worst = 0;
    for (std::size_t k = 0; k < cpu.size(); ++k) {
      CHECK(cpu[k].rows == dev[k].rows);
      worst = std::max(worst, (cpu[k].Hm - dev[k].Hm).norm() / cpu[k].Hm.norm());
      CHECK(std::abs(cpu[k].cost - dev[k].cost) <= 1e-9 * cpu[k].cost);
    }
    MESSAGE("all-double linearisation: largest relative block difference H " << worst);
    CHECK(worst < 1e-12);
  }
  for (bool sub : {false, true}) {
    solve::DenseBackendParams prm;
    std::vector<solve::DenseEdge> edges = b.edges;
    if (!sub)
      for (auto& e : edges) e.p_sub.clear();
    std::vector<const solve::DenseEdge*> ep;
    for (const auto& e : edges) ep.push_back(&e);
    const residual::RayDistance<double> model;
    const robust::Huber<double> loss;
    const auto cpu = solve::detail::HostDenseLinearizer<exec::Seq>{exec::seq, prm, kfs, ep}.linearize(model, loss, b.T_init);
    const auto dev = cuda::device_dense_linearizer(gpu, prm, kfs, ep).linearize(model, loss, b.T_init);
    REQUIRE(cpu.size() == dev.size());
    double worst_H = 0, worst_g = 0;
    for (std::size_t k = 0; k < cpu.size(); ++k) {
      CHECK(rows_agree(cpu[k].rows, dev[k].rows));
      CHECK(cpu[k].rows > 1000);
      worst_H = std::max(worst_H, (cpu[k].Hm - dev[k].Hm).norm() / cpu[k].Hm.norm());
      worst_g = std::max(worst_g, (cpu[k].gm - dev[k].gm).norm() / std::max(1e-12, cpu[k].gm.norm()));
      CHECK(std::abs(cpu[k].cost - dev[k].cost) <= 1e-4 * cpu[k].cost);
    }
    MESSAGE(std::string(sub ? "sub-pixel" : "integer") << " measurements: largest relative block difference H " << worst_H
                                             << ", g " << worst_g);
    CHECK(worst_H < 1e-4);
    CHECK(worst_g < 1e-4);

    std::vector<Sim3d> Ta = b.T_init, Tb = b.T_init;
    const auto ra = solve::optimize_dense(exec::seq, prm, model, loss, kfs, ep, Ta);
    const auto rb = solve::optimize_dense(gpu, prm, model, loss, kfs, ep, Tb);
    CHECK(ra.status == Status::ok);
    CHECK(rb.status == ra.status);
    CHECK(rb.used_edges == ra.used_edges);
    double dp = 0;
    for (std::size_t k = 0; k < Ta.size(); ++k) dp = std::max(dp, (Ta[k].params() - Tb[k].params()).cwiseAbs().maxCoeff());
    MESSAGE("optimised poses: largest parameter difference " << dp << ", cost " << ra.final_cost << " / " << rb.final_cost);
    CHECK(dp < 1e-5);
  }
  // The calibrated model through the same path.
  residual::PixelLogDepth<double> calib;
  const auto& im = P.camera();
  calib.cam = camera::Pinholed::make(im.fx, im.fy, im.cx, im.cy, im.width, im.height);
  solve::DenseBackendParams prm;
  const auto cpu = solve::detail::HostDenseLinearizer<exec::Seq>{exec::seq, prm, kfs, ptrs}.linearize(calib, robust::Huber<double>{}, b.T_init);
  const auto dev = cuda::device_dense_linearizer(gpu, prm, kfs, ptrs).linearize(calib, robust::Huber<double>{}, b.T_init);
  for (std::size_t k = 0; k < cpu.size(); ++k) {
    CHECK(rows_agree(cpu[k].rows, dev[k].rows));
    CHECK((cpu[k].Hm - dev[k].Hm).norm() <= 1e-4 * cpu[k].Hm.norm());
  }
  // Covariances through the device policy equal the CPU's.
  const auto ca = solve::dense_marginal_covariances(exec::seq, prm, residual::RayDistance<double>{}, robust::Huber<double>{},
                                                    kfs, ptrs, b.T_init, {1, 2});
  const auto cb = solve::dense_marginal_covariances(gpu, prm, residual::RayDistance<double>{}, robust::Huber<double>{},
                                                    kfs, ptrs, b.T_init, {1, 2});
  for (std::size_t k = 0; k < ca.size(); ++k) CHECK((ca[k] - cb[k]).norm() <= 1e-4 * ca[k].norm());
}

TEST_CASE("cuda backend keeps keyframes and edges with uids on the device between optimisations") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::standard(), W, H);
  const BackendSetup b = backend_setup(P);
  std::vector<solve::DenseKeyframe> kfs = b.views();
  for (auto& k : kfs) k.uid = next_uid();
  std::vector<solve::DenseEdge> edges = b.edges;
  for (auto& e : edges) e.uid = next_uid();
  std::vector<const solve::DenseEdge*> ep;
  for (const auto& e : edges) ep.push_back(&e);
  cuda::Context ctx;  // its own store
  const exec::Cuda gpu(ctx);
  const solve::DenseBackendParams prm;
  const residual::RayDistance<double> model;
  const robust::Huber<double> loss;
  auto largest = [](const std::vector<Sim3d>& a, const std::vector<Sim3d>& c) {
    double d = 0;
    for (std::size_t k = 0; k < a.size(); ++k) d = std::max(d, (a[k].params() - c[k].params()).cwiseAbs().maxCoeff());
    return d;
  };
  std::vector<Sim3d> Ta = b.T_init, Tb = b.T_init;
  solve::optimize_dense(gpu, prm, model, loss, kfs, ep, Ta);
  CHECK(ctx.resident().size() == 3 * 2 + 6 * 4);  // X and C per keyframe; idx, valid, q, p_sub per edge
  solve::optimize_dense(gpu, prm, model, loss, kfs, ep, Tb);  // from the kept copies
  CHECK(ctx.resident().size() == 3 * 2 + 6 * 4);
  CHECK(largest(Ta, Tb) == 0.0);

  // Keyframe 1's map changes (new data, new version): the device copy is replaced, the result follows the CPU's.
  std::vector<float> X1(b.kf[1].X);
  for (float& x : X1) x *= 1.01f;
  kfs[1].X = PointmapView<const float>(X1.data(), kfs[1].X.width, kfs[1].X.height);
  kfs[1].version = 1;
  std::vector<Sim3d> Tc = b.T_init, Td = b.T_init;
  solve::optimize_dense(exec::seq, prm, model, loss, kfs, ep, Tc);
  solve::optimize_dense(gpu, prm, model, loss, kfs, ep, Td);
  MESSAGE("after the change: CPU/GPU largest pose difference " << largest(Tc, Td) << ", before/after " << largest(Ta, Td));
  CHECK(largest(Tc, Td) < 1e-5);
  CHECK(largest(Ta, Td) > 1e-4);

  // An optimisation over a subset: the store keeps what it used (keyframes 0 and 1, the two edges between them).
  std::vector<const solve::DenseEdge*> sub;
  for (const auto& e : edges)
    if (e.i < 2 && e.j < 2) sub.push_back(&e);
  REQUIRE(sub.size() == 2);
  std::vector<Sim3d> Te = b.T_init;
  solve::optimize_dense(gpu, prm, model, loss, kfs, sub, Te);
  CHECK(ctx.resident().size() == 2 * 2 + 2 * 4);
}

int main(int argc, char** argv) { return rayslam_test::run_gpu_doctest(argc, argv); }
