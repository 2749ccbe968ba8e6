// GPU benchmarks at 512×384 (MASt3R's resolution), exec::Cuda against exec::Par on the same machine's CPUs in the
// same run: matching (projection + refinement), tracking to convergence, one backend iteration for 20 keyframes /
// 58 directed edges, the front end's whole frame (match, track, fuse) and the backend's optimisation per keyframe. The device-resident entry points are timed (a system keeps the network's outputs on the GPU);
// the host-view forms, which add the PCIe copies, are timed beside them.
//   build/bin/bench_gpu --benchmark_min_time=0.5
#include <benchmark/benchmark.h>

#include <chrono>
#include <cstdio>
#include <memory>
#include <random>

#include "rayslam/core/uid.hpp"
#include "rayslam/cuda.cuh"
#include "rayslam/cuda/array_kernels.cuh"
#include "rayslam/slam/front_end.hpp"
#include "rayslam/residual/models.hpp"
#include "support/double_only_loss.hpp"
#include "support/synth_pairs.hpp"
#include "all_cores.hpp"


using namespace rayslam;
using lie::Sim3d;

namespace {

constexpr int W = 512, H = 384;
constexpr int kKeyframes = 20;

cuda::Context& ctx() {
  static cuda::Context c;
  return c;
}

template <class T>
cuda::DeviceBuffer<T> to_device(const std::vector<T>& v) {
  cuda::DeviceBuffer<T> d;
  d.upload(v, ctx().stream());
  return d;
}

struct Fixture {
  synth::Predictor P = rayslam_test::make_predictor(synth::NoiseModel::standard(), W, H);
  // Matching / tracking: frame f = image 1, keyframe = image 2.
  rayslam_test::SynthPair pair;
  match::MatchResult m;
  synth::ImagePrediction kf;
  std::vector<float> q;
  std::vector<Eigen::half> d1h, d2h;
  // Backend: 20 keyframes on an arc, consecutive pairs and 10 loop pairs, both directions: 58 edges.
  std::vector<synth::ImagePrediction> kfs;
  std::vector<solve::DenseEdge> edges;
  std::vector<Sim3d> T_init;

  // Device copies.
  cuda::DeviceBuffer<float> X1, X2, D1, D2, Xf, Cf, Xk, Ck, qd;
  cuda::DeviceBuffer<Eigen::half> D1h, D2h;
  cuda::DeviceBuffer<std::int32_t> idx_out, idx;
  cuda::DeviceBuffer<std::uint8_t> valid_out, valid;
  cuda::DeviceBuffer<float> p_out;
  std::vector<cuda::DeviceBuffer<float>> kX, kC, eq;
  std::vector<cuda::DeviceBuffer<std::int32_t>> eidx;
  std::vector<cuda::DeviceBuffer<std::uint8_t>> evalid;

  Fixture() {
    std::mt19937_64 rng(1);
    pair = rayslam_test::make_pair(P, rng, 5.0, 0.08, 1);
    m = match::match(exec::Par(rayslam_bench::all_cores()), match::MatchParams{}, pair.pred.ii.points(),
                     pair.pred.ji.points(), pair.pred.ii.desc(), pair.pred.ji.desc());
    kf = P.predict_mono(pair.T_WCj, 2);
    q.resize(m.idx.size());
    for (size_t n = 0; n < q.size(); ++n) q[n] = std::sqrt(pair.pred.ii.Q[m.idx[n]] * kf.Q[n]);
    for (float x : pair.pred.ii.D) d1h.push_back(Eigen::half(x));
    for (float x : pair.pred.ji.D) d2h.push_back(Eigen::half(x));

    std::vector<lie::SE3d> T;
    std::vector<synth::Render> r;
    for (int k = 0; k < kKeyframes; ++k) {
      const double a = 0.6 * k / (kKeyframes - 1);
      T.emplace_back(lie::SO3d::exp(Eigen::Vector3d(0.0, a, 0.0)), Eigen::Vector3d(0.4 * a, 0.0, 0.05 * a));
      r.push_back(P.render(T.back()));
      kfs.push_back(P.predict_mono(T.back(), 100 + k));
      T_init.emplace_back(T.back().so3(), T.back().translation(), 1.0);
    }
    std::vector<std::pair<int, int>> pairs;
    for (int k = 0; k + 1 < kKeyframes; ++k) pairs.emplace_back(k, k + 1);
    for (int k = 0; k < 10; ++k) pairs.emplace_back(k, k + 2 + (k % 3));
    for (const auto& ij : pairs)
      for (int dir = 0; dir < 2; ++dir) {
        const int i = dir ? ij.second : ij.first, j = dir ? ij.first : ij.second;
        const auto pp = P.predict_pair(T[i], r[i], T[j], r[j], std::uint64_t(100 * i + j));
        const auto mm = match::match(exec::Par(rayslam_bench::all_cores()), match::MatchParams{}, pp.ii.points(),
                                     pp.ji.points(), pp.ii.desc(), pp.ji.desc());
        solve::DenseEdge e;
        e.i = i;
        e.j = j;
        e.idx = mm.idx;
        e.valid = mm.valid;
        e.q.resize(mm.idx.size());
        for (size_t n = 0; n < e.q.size(); ++n) e.q[n] = std::sqrt(kfs[i].Q[mm.idx[n]] * kfs[j].Q[n]);
        edges.push_back(std::move(e));
      }
    std::normal_distribution<double> g(0.0, 0.005);
    for (int k = 1; k < kKeyframes; ++k) {
      Sim3d::Tangent d;
      for (int c = 0; c < 7; ++c) d[c] = g(rng);
      T_init[k] = Sim3d::exp(d) * T_init[k];
    }

    const std::size_t N = std::size_t(W) * H;
    X1 = to_device(pair.pred.ii.X);
    X2 = to_device(pair.pred.ji.X);
    D1 = to_device(pair.pred.ii.D);
    D2 = to_device(pair.pred.ji.D);
    D1h = to_device(d1h);
    D2h = to_device(d2h);
    idx_out.reserve(2 * N);
    valid_out.reserve(2 * N);
    p_out.reserve(4 * N);
    Xf = to_device(pair.pred.ii.X);
    Cf = to_device(pair.pred.ii.C);
    Xk = to_device(kf.X);
    Ck = to_device(kf.C);
    idx = to_device(m.idx);
    valid = to_device(m.valid);
    qd = to_device(q);
    for (const auto& k : kfs) {
      kX.push_back(to_device(k.X));
      kC.push_back(to_device(k.C));
    }
    for (const auto& e : edges) {
      eidx.push_back(to_device(e.idx));
      evalid.push_back(to_device(e.valid));
      eq.push_back(to_device(e.q));
    }
    ctx().synchronize();
    std::printf("fixture: %dx%d, %d keyframes, %zu directed edges, device %s\n", W, H, kKeyframes, edges.size(),
                ctx().name().c_str());
  }

  template <class T>
  cuda::MatchPair<float, T, 24> device_pair(const cuda::DeviceBuffer<T>& a, const cuda::DeviceBuffer<T>& b, int slot) {
    const std::size_t N = std::size_t(W) * H;
    cuda::MatchPair<float, T, 24> p;
    p.X11 = PointmapView<const float>(slot ? X2.data() : X1.data(), W, H);
    p.X21 = PointmapView<const float>(slot ? X1.data() : X2.data(), W, H);
    p.D11 = ImageView<const T, 24>(slot ? b.data() : a.data(), W, H);
    p.D21 = ImageView<const T, 24>(slot ? a.data() : b.data(), W, H);
    p.idx_out = idx_out.data() + slot * N;
    p.valid_out = valid_out.data() + slot * N;
    p.p_out = p_out.data() + 2 * slot * N;
    return p;
  }
  track::TrackInput host_track_input() const {
    track::TrackInput in;
    in.X_frame = pair.pred.ii.points();
    in.C_frame = pair.pred.ii.conf();
    in.X_kf = kf.points();
    in.C_kf = kf.conf();
    in.idx = m.idx.data();
    in.valid = m.valid.data();
    in.q = q.data();
    return in;
  }
  track::TrackInput device_track_input() const {
    track::TrackInput in;
    in.X_frame = PointmapView<const float>(Xf.data(), W, H);
    in.C_frame = ImageView<const float, 1>(Cf.data(), W, H);
    in.X_kf = PointmapView<const float>(Xk.data(), W, H);
    in.C_kf = ImageView<const float, 1>(Ck.data(), W, H);
    in.idx = idx.data();
    in.valid = valid.data();
    in.q = qd.data();
    return in;
  }
  std::vector<solve::DenseKeyframe> host_keyframes() const {
    std::vector<solve::DenseKeyframe> v;
    for (const auto& k : kfs) v.push_back({k.points(), k.conf()});
    return v;
  }
  std::vector<cuda::DeviceEdgeView> device_edges() const {
    std::vector<cuda::DeviceEdgeView> v;
    for (std::size_t k = 0; k < edges.size(); ++k) {
      cuda::DeviceEdgeView e;
      e.i = edges[k].i;
      e.j = edges[k].j;
      e.kf_i = {PointmapView<const float>(kX[e.i].data(), W, H), ImageView<const float, 1>(kC[e.i].data(), W, H)};
      e.kf_j = {PointmapView<const float>(kX[e.j].data(), W, H), ImageView<const float, 1>(kC[e.j].data(), W, H)};
      e.matches.idx = eidx[k].data();
      e.matches.valid = evalid[k].data();
      e.matches.q = eq[k].data();
      v.push_back(e);
    }
    return v;
  }
};

Fixture& fx() {
  static Fixture f;
  return f;
}

// --- matching ---
template <class T>
void BM_match_gpu(benchmark::State& st, bool half) {
  Fixture& f = fx();
  const int pairs = int(st.range(0));
  std::vector<cuda::MatchPair<float, T, 24>> batch;
  for (int k = 0; k < pairs; ++k) {
    if constexpr (std::is_same<T, float>::value) batch.push_back(f.device_pair(f.D1, f.D2, k));
    else batch.push_back(f.device_pair(f.D1h, f.D2h, k));
  }
  (void)half;
  for (auto _ : st) {
    cuda::match_batch_device(ctx(), match::MatchParams{}, batch);
    ctx().synchronize();
  }
  st.counters["ms_per_pair"] = benchmark::Counter(pairs * 1e-3, benchmark::Counter::kIsIterationInvariantRate |
                                                                    benchmark::Counter::kInvert);
}
void BM_match_gpu_float(benchmark::State& st) { BM_match_gpu<float>(st, false); }
/// The projective LM alone (no descriptor refinement): where the matching time goes.
void BM_match_gpu_projection_only(benchmark::State& st) {
  Fixture& f = fx();
  const std::vector<cuda::MatchPair<float, float, 24>> batch{f.device_pair(f.D1, f.D2, 0)};
  match::MatchParams prm;
  prm.dilation_max = 0;
  for (auto _ : st) {
    cuda::match_batch_device(ctx(), prm, batch);
    ctx().synchronize();
  }
}
void BM_match_gpu_half(benchmark::State& st) { BM_match_gpu<Eigen::half>(st, true); }

/// Refinement alone from integer starts over device arrays (rayslam.mast3r's refine_matches, fp16, int64 matches;
/// the starts are the CPU's matches of the pair): Arg 1 = cuda::refine_matches_device, which first re-lays image 1's
/// interleaved descriptors as chunk planes; Arg 0 = its kernel on the interleaved descriptors as they are.
void BM_refine_gpu_half(benchmark::State& st) {
  Fixture& f = fx();
  const long long N = (long long)W * H;
  std::vector<std::int64_t> starts(2 * std::size_t(N));
  for (long long n = 0; n < N; ++n) {
    starts[2 * std::size_t(n)] = f.m.idx[std::size_t(n)] % W;
    starts[2 * std::size_t(n) + 1] = f.m.idx[std::size_t(n)] / W;
  }
  const cuda::DeviceBuffer<std::int64_t> p_in = to_device(starts);
  cuda::DeviceBuffer<std::int64_t> p_out(starts.size());
  const ImageView<const Eigen::half, 24> D11(f.D1h.data(), W, H);
  const match::MatchParams prm;
  for (auto _ : st) {
    if (st.range(0)) {
      cuda::refine_matches_device(ctx(), prm, D11, f.D2h.data(), p_in.data(), N, p_out.data());
    } else {
      cuda::kernels::refine_matches<Eigen::half, std::int64_t><<<cuda::blocks_for_count(N), cuda::kThreads, 0,
                                                                 ctx().stream()>>>(prm, D11, f.D2h.data(), p_in.data(),
                                                                                   N, p_out.data());
    }
    ctx().synchronize();
  }
}

/// The LM alone over device arrays from MASt3R-SLAM's inputs (rayslam.mast3r's iter_proj: image 1's interleaved
/// rays with gradients, image 2's unit rays, the pixel grid as the start): Arg 1 = cuda::project_rays_device, which
/// first re-lays the ray image as 9 planes; Arg 0 = its kernel on the interleaved image as it is.
void BM_project_rays_gpu(benchmark::State& st) {
  Fixture& f = fx();
  const long long N = (long long)W * H;
  std::vector<float> rays(9 * std::size_t(N)), q(3 * std::size_t(N)), p0(2 * std::size_t(N));
  const ImageView<float, 9> img(rays.data(), W, H);
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u) match::ray_image_rays(f.pair.pred.ii.points(), u, v, img);
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u) {
      match::ray_image_gradients(img, u, v);
      const std::size_t n = std::size_t(v) * W + u;
      const Eigen::Vector3f r = match::unit_ray(f.pair.pred.ji.points(), u, v);
      for (int c = 0; c < 3; ++c) q[3 * n + std::size_t(c)] = r[c];
      p0[2 * n] = float(u);
      p0[2 * n + 1] = float(v);
    }
  const cuda::DeviceBuffer<float> drays = to_device(rays), dq = to_device(q), dp0 = to_device(p0);
  cuda::DeviceBuffer<float> p(p0.size());
  cuda::DeviceBuffer<std::uint8_t> conv(std::size_t(N) + 1);
  const ImageView<const float, 9> dimg(drays.data(), W, H);
  match::MatchParams prm;
  prm.max_iter = 10;
  prm.lambda_init = 1e-8f;
  prm.convergence_thresh = 1e-6f;
  for (auto _ : st) {
    if (st.range(0)) {
      cuda::project_rays_device(ctx(), prm, dimg, dq.data(), dp0.data(), N, p.data(), conv.data());
    } else {
      cuda::kernels::project_rays<<<cuda::blocks_for_count(N), cuda::kThreads, 0, ctx().stream()>>>(
          prm, dimg, dq.data(), dp0.data(), N, p.data(), conv.data());
    }
    ctx().synchronize();
  }
}

void BM_match_gpu_host_views(benchmark::State& st) {
  Fixture& f = fx();
  exec::Cuda gpu(ctx());
  match::MatchWorkspace ws;
  std::vector<std::int32_t> idx(f.m.idx.size());
  std::vector<std::uint8_t> valid(idx.size());
  std::vector<float> p(2 * idx.size());
  for (auto _ : st)
    match::match_into(gpu, match::MatchParams{}, f.pair.pred.ii.points(), f.pair.pred.ji.points(), f.pair.pred.ii.desc(),
                      f.pair.pred.ji.desc(), nullptr, idx.data(), valid.data(), p.data(), ws);
}

void BM_match_par(benchmark::State& st) {
  Fixture& f = fx();
  match::MatchWorkspace ws;
  std::vector<std::int32_t> idx(f.m.idx.size());
  std::vector<std::uint8_t> valid(idx.size());
  std::vector<float> p(2 * idx.size());
  exec::Par par(rayslam_bench::all_cores());
  for (auto _ : st)
    match::match_into(par, match::MatchParams{}, f.pair.pred.ii.points(), f.pair.pred.ji.points(), f.pair.pred.ii.desc(),
                      f.pair.pred.ji.desc(), nullptr, idx.data(), valid.data(), p.data(), ws);
  st.counters["threads"] = rayslam_bench::all_cores().size();
}

// --- tracking ---
void BM_track_gpu(benchmark::State& st) {
  Fixture& f = fx();
  const auto in = f.device_track_input();
  int iters = 0;
  for (auto _ : st) {
    const auto r = cuda::track_device(ctx(), track::TrackParams{}, residual::RayDistance<double>{}, robust::Huber<double>{},
                                      in, Sim3d());
    iters = r.iterations;
    benchmark::DoNotOptimize(r);
  }
  st.counters["gn_iterations"] = iters;
}

void BM_track_gpu_host_views(benchmark::State& st) {
  Fixture& f = fx();
  exec::Cuda gpu(ctx());
  for (auto _ : st) {
    const auto r = track::track(gpu, track::TrackParams{}, residual::RayDistance<double>{}, robust::Huber<double>{},
                                f.host_track_input(), Sim3d());
    benchmark::DoNotOptimize(r);
  }
}

void BM_track_par(benchmark::State& st) {
  Fixture& f = fx();
  exec::Par par(rayslam_bench::all_cores());
  track::TrackWorkspace ws;
  int iters = 0;
  for (auto _ : st) {
    const auto r = track::track(par, track::TrackParams{}, residual::RayDistance<double>{}, robust::Huber<double>{},
                                f.host_track_input(), Sim3d(), &ws);
    iters = r.iterations;
    benchmark::DoNotOptimize(r);
  }
  st.counters["gn_iterations"] = iters;
  st.counters["threads"] = rayslam_bench::all_cores().size();
}

// --- backend: one Gauss–Newton iteration (linearise all edges, assemble, factorise, solve) ---
/// One iteration over the layout of (kfs, edges) at poses T, with lin linearising the layout's active edges in
/// order. Counters: edges, and the factorisation + solve's share of the iteration (solve_ms, solve_frac).
template <class Linearizer>
void backend_iterations(benchmark::State& st, const Linearizer& lin, const solve::DenseBackendParams& prm,
                        const std::vector<solve::DenseKeyframe>& kfs, const std::vector<const solve::DenseEdge*>& ptrs,
                        const std::vector<Sim3d>& T) {
  const auto L = solve::detail::dense_layout(prm, kfs, ptrs, T.size());
  solve::BlockSparseSystem<7> sys;
  sys.set_structure(L.n, L.pairs, L.fixed);
  const residual::RayDistance<double> model;
  const robust::Huber<double> loss;
  solve::LinearSolver solver(prm.linear_solver);
  solve::detail::assemble_dense(lin, model, loss, T, L.active, sys, nullptr);
  solver.analyze(sys);
  double solve_s = 0.0, total_s = 0.0;
  for (auto _ : st) {
    const auto t0 = std::chrono::steady_clock::now();
    int used = 0;
    const double cost = solve::detail::assemble_dense(lin, model, loss, T, L.active, sys, &used);
    const auto t1 = std::chrono::steady_clock::now();
    const bool ok = solver.factorize(sys);
    const Eigen::VectorXd dx = -solver.solve(sys, sys.g());
    const auto t2 = std::chrono::steady_clock::now();
    solve_s += std::chrono::duration<double>(t2 - t1).count();
    total_s += std::chrono::duration<double>(t2 - t0).count();
    benchmark::DoNotOptimize(cost);
    benchmark::DoNotOptimize(dx.data());
    if (!ok || used != int(L.active.size())) st.SkipWithError("backend iteration failed");
  }
  st.counters["edges"] = double(L.active.size());
  st.counters["solve_ms"] = 1e3 * solve_s / double(st.iterations());
  st.counters["solve_frac"] = solve_s / total_s;
}

template <class Linearizer>
void backend_iterations(benchmark::State& st, const Linearizer& lin) {
  Fixture& f = fx();
  std::vector<const solve::DenseEdge*> ptrs;
  for (const auto& e : f.edges) ptrs.push_back(&e);
  backend_iterations(st, lin, solve::DenseBackendParams{}, f.host_keyframes(), ptrs, f.T_init);
}

/// K keyframes reusing the fixture's 20 (device memory shared, no copies) in a chain with a loop edge from every
/// other keyframe, both directions (≈ 3 directed edges per keyframe, the fixture's 58 / 20); each directed edge
/// reuses one of the fixture's edges' matches. Poses: the fixture's, repeated.
struct GrowthGraph {
  std::vector<solve::DenseKeyframe> kfs;
  std::vector<solve::DenseEdge> edges;
  std::vector<int> source;  ///< the fixture edge each one reuses
  std::vector<Sim3d> T;
};

GrowthGraph growth_graph(int K) {
  Fixture& f = fx();
  GrowthGraph g;
  for (int k = 0; k < K; ++k) {
    const auto& kf = f.kfs[std::size_t(k % kKeyframes)];
    g.kfs.push_back({kf.points(), kf.conf()});
    g.T.push_back(f.T_init[std::size_t(k % kKeyframes)]);
  }
  std::vector<std::pair<int, int>> pairs;
  for (int k = 0; k + 1 < K; ++k) pairs.emplace_back(k, k + 1);
  for (int k = 0; k < K; k += 2)
    if (k + 2 + (k % 3) < K) pairs.emplace_back(k, k + 2 + (k % 3));
  for (const auto& ij : pairs)
    for (int dir = 0; dir < 2; ++dir) {
      const int src = int(g.edges.size() % f.edges.size());
      const auto& e = f.edges[std::size_t(src)];
      g.edges.push_back(solve::DenseEdge::viewing(dir ? ij.second : ij.first, dir ? ij.first : ij.second,
                                                  {e.idx.data(), e.valid.data(), e.q.data(), nullptr}));
      g.source.push_back(src);
    }
  return g;
}

/// Args: keyframes K, window (0: all keyframes free; > 0: the newest `window`, System's windowed backend).
void BM_backend_growth_gpu(benchmark::State& st) {
  Fixture& f = fx();
  const GrowthGraph g = growth_graph(int(st.range(0)));
  solve::DenseBackendParams prm;
  prm.window = int(st.range(1));
  std::vector<const solve::DenseEdge*> ptrs;
  for (const auto& e : g.edges) ptrs.push_back(&e);
  const auto L = solve::detail::dense_layout(prm, g.kfs, ptrs, g.T.size());
  const auto fixture_views = f.device_edges();
  std::vector<cuda::DeviceEdgeView> views;
  for (const solve::DenseEdge* e : L.active) {
    const std::size_t n = std::size_t(e - g.edges.data());
    const cuda::DeviceEdgeView& src = fixture_views[std::size_t(g.source[n])];
    cuda::DeviceEdgeView v = src;
    v.i = e->i;
    v.j = e->j;
    v.kf_i = {PointmapView<const float>(f.kX[std::size_t(e->i % kKeyframes)].data(), W, H),
              ImageView<const float, 1>(f.kC[std::size_t(e->i % kKeyframes)].data(), W, H)};
    v.kf_j = {PointmapView<const float>(f.kX[std::size_t(e->j % kKeyframes)].data(), W, H),
              ImageView<const float, 1>(f.kC[std::size_t(e->j % kKeyframes)].data(), W, H)};
    views.push_back(v);
  }
  const cuda::DenseLinearizer lin(ctx(), prm, std::move(views));
  backend_iterations(st, lin, prm, g.kfs, ptrs, g.T);
  st.counters["keyframes"] = double(g.kfs.size());
  st.counters["us_per_edge"] = benchmark::Counter(double(L.active.size()) * 1e-6,
                                                  benchmark::Counter::kIsIterationInvariantRate |
                                                      benchmark::Counter::kInvert);
}

/// Arg: the linearisation kernel's register budget (cuda::DenseLinearizer's min_blocks_per_sm: 1 the compiler's
/// choice, 2 capped for more resident warps). RayDistance/Huber: the mixed (float-accumulating) linearisation.
void BM_backend_iteration_gpu(benchmark::State& st) {
  Fixture& f = fx();
  const cuda::DenseLinearizer lin(ctx(), solve::DenseBackendParams{}, f.device_edges(), int(st.range(0)));
  backend_iterations(st, lin);
}

void BM_backend_linearize_gpu(benchmark::State& st) {
  Fixture& f = fx();
  const cuda::DenseLinearizer lin(ctx(), solve::DenseBackendParams{}, f.device_edges(), int(st.range(0)));
  for (auto _ : st) {
    const auto b = lin.linearize(residual::RayDistance<double>{}, robust::Huber<double>{}, f.T_init);
    benchmark::DoNotOptimize(b.data());
  }
}

using rayslam_test::HuberDoubleOnly;  // Huber without cast<float>(): the all-double linearisation

void BM_backend_linearize_gpu_double(benchmark::State& st) {
  Fixture& f = fx();
  const cuda::DenseLinearizer lin(ctx(), solve::DenseBackendParams{}, f.device_edges(), int(st.range(0)));
  for (auto _ : st) {
    const auto b = lin.linearize(residual::RayDistance<double>{}, HuberDoubleOnly{}, f.T_init);
    benchmark::DoNotOptimize(b.data());
  }
}

void BM_backend_iteration_par(benchmark::State& st) {
  Fixture& f = fx();
  const auto kfs = f.host_keyframes();
  std::vector<const solve::DenseEdge*> ptrs;
  for (const auto& e : f.edges) ptrs.push_back(&e);
  const exec::Par par(rayslam_bench::all_cores());
  const solve::DenseBackendParams prm;
  const solve::detail::HostDenseLinearizer<exec::Par> lin{par, prm, kfs, ptrs};
  backend_iterations(st, lin);
  st.counters["threads"] = rayslam_bench::all_cores().size();
}

// --- the front end's frame: match (from the previous frame's matches), q, track, fuse into the keyframe ---
/// One keyframe made from the fixture's keyframe prediction (as System's make_keyframe does).
void make_keyframe(slam::Keyframe& k, const synth::ImagePrediction& p) {
  track::fuse(exec::seq, track::FusionMode::weighted_pointmap, k.map, p.points(), p.conf());
  k.refresh_conf();
}

template <class FrontEnd, class Image>
void frontend_frames(benchmark::State& st, FrontEnd& fe, const Image& ii, const Image& ji) {
  Fixture& f = fx();
  slam::SystemConfig cfg;
  cfg.width = W;
  cfg.height = H;
  slam::Keyframe k;
  make_keyframe(k, f.kf);
  const residual::RayDistance<double> model;
  const robust::Huber<double> loss;
  bool init = false;
  int iters = 0;
  for (auto _ : st) {
    const auto r = fe.track(cfg, model, loss, ii, ji, k, k.conf_avg, Sim3d(), init);
    fe.fuse(cfg, k, ji, r.T_kf);
    fe.keep_matches_as_init();
    init = true;
    iters = r.iterations;
  }
  st.counters["gn_iterations"] = iters;
}

/// Arg 0: the predictions in device memory (a GPU network's outputs); 1: host predictions, uploaded every frame.
void BM_frontend_frame_gpu(benchmark::State& st) {
  Fixture& f = fx();
  cuda::ResidentFrontEnd fe{exec::Cuda(ctx())};
  if (st.range(0) == 0) {
    const cuda::DeviceImagePrediction ii(ctx(), f.pair.pred.ii), ji(ctx(), f.pair.pred.ji);
    frontend_frames(st, fe, ii, ji);
  } else {
    frontend_frames(st, fe, f.pair.pred.ii, f.pair.pred.ji);
  }
}

void BM_frontend_frame_par(benchmark::State& st) {
  Fixture& f = fx();
  slam::HostFrontEnd<exec::Par> fe{exec::Par(rayslam_bench::all_cores())};
  frontend_frames(st, fe, f.pair.pred.ii, f.pair.pred.ji);
  st.counters["threads"] = rayslam_bench::all_cores().size();
}

// --- the backend's optimisation per keyframe (System's default 10 iterations) over all 20 keyframes / 58 edges ---
/// Arg 1: keyframes and edges carry uids, so the context keeps them on the device between optimisations (System's
/// case); 0: no uids, everything is uploaded for every optimisation; 2: no uids, views of device memory (a GPU
/// caller's tensors, as rayslam.mast3r passes them), read in place.
void BM_backend_optimize_gpu(benchmark::State& st) {
  Fixture& f = fx();
  auto kfs = f.host_keyframes();
  std::vector<solve::DenseEdge> edges = f.edges;
  if (st.range(0) == 1) {
    for (auto& k : kfs) k.uid = next_uid();
    for (auto& e : edges) e.uid = next_uid();
  } else if (st.range(0) == 2) {
    for (std::size_t k = 0; k < kfs.size(); ++k)
      kfs[k] = {PointmapView<const float>(f.kX[k].data(), W, H), ImageView<const float, 1>(f.kC[k].data(), W, H)};
    edges.clear();
    for (std::size_t k = 0; k < f.edges.size(); ++k) {
      DenseMatchesView m;
      m.idx = f.eidx[k].data();
      m.valid = f.evalid[k].data();
      m.q = f.eq[k].data();
      edges.push_back(solve::DenseEdge::viewing(f.edges[k].i, f.edges[k].j, m));
    }
  }
  std::vector<const solve::DenseEdge*> ptrs;
  for (const auto& e : edges) ptrs.push_back(&e);
  const exec::Cuda gpu(ctx());
  const solve::DenseBackendParams prm;
  int iters = 0;
  // Where the time goes, from the driver's log: the iterations' linearisations (after the first) and solves; the
  // rest is the setup (layout, uploads, preparation) and the first linearisation.
  double lin_s = 0.0, solve_s = 0.0, total_s = 0.0;
  std::vector<solve::IterationStats> log;
  for (auto _ : st) {
    const auto t0 = std::chrono::steady_clock::now();
    std::vector<Sim3d> T = f.T_init;
    const auto r = solve::optimize_dense(gpu, prm, residual::RayDistance<double>{}, robust::Huber<double>{}, kfs, ptrs,
                                         T, &log);
    total_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    for (const auto& x : log) {
      lin_s += x.linearize_s;
      solve_s += x.solve_s;
    }
    iters = r.iterations;
  }
  const double n = double(st.iterations());
  st.counters["gn_iterations"] = iters;
  st.counters["relinearize_ms"] = 1e3 * lin_s / n;
  st.counters["solve_ms"] = 1e3 * solve_s / n;
  st.counters["setup_first_ms"] = 1e3 * (total_s - lin_s - solve_s) / n;
  ctx().resident().clear();
}

}  // namespace

BENCHMARK(BM_frontend_frame_gpu)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_frontend_frame_par)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_backend_optimize_gpu)->Arg(1)->Arg(0)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_match_gpu_float)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_match_gpu_half)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_project_rays_gpu)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_refine_gpu_half)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_match_gpu_projection_only)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_match_gpu_host_views)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_match_par)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_track_gpu)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_track_gpu_host_views)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_track_par)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_backend_linearize_gpu)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_backend_linearize_gpu_double)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_backend_iteration_gpu)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_backend_iteration_par)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_backend_growth_gpu)->Args({100, 0})->Args({100, 20})->Args({500, 0})->Args({500, 20})
    ->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(20);

int main(int argc, char** argv) {
  if (!cuda::device_available()) {
    std::printf("SKIPPED: no CUDA device\n");
    return 0;
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
