// rayslam.mast3r's kernels: MASt3R-SLAM's extension interface (iter_proj, refine_matches, gauss_newton_rays,
// gauss_newton_calib, gauss_newton_points) over the engine's match steps and dense backend, the caller's arrays read
// in place (int64 indices and bool flags included), Twc updated in place.
#include <algorithm>
#include <cstdint>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include <Eigen/Core>

#include "arrays.hpp"
#include "cuda_arrays.hpp"
#include "rayslam/exec/policy.hpp"
#include "rayslam/match/steps.hpp"
#include "rayslam/residual/models.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/solve/dense_backend.hpp"

namespace rayslam_py {
namespace {

using namespace rayslam;

exec::ThreadPool& pool() {
  static exec::ThreadPool p(int(std::max(1u, std::thread::hardware_concurrency())));
  return p;
}

/// "seq" or "par" (the default: all cores).
template <class Fn>
auto with_policy(const char* fn, const std::string& policy, Fn&& f) {
  if (policy == "seq") return f(exec::seq);
  if (policy == "par") return f(exec::Par(pool()));
  throw nb::value_error((std::string(fn) + ": policy must be 'seq' or 'par', not '" + policy +
                         "' (CUDA tensors take the cuda policy in a CUDA build)")
                            .c_str());
}

nb::list iter_proj(const In& rays, const In& q, const In& p_init, int max_iter, float lambda_init, float cost_thresh,
                   const std::string& policy) {
  const char* fn = "iter_proj";
  const Placement at = place(fn, {where("rays_with_grad", rays), where("pts3d_norm", q), where("p_init", p_init)});
  arg(fn, "rays_with_grad", rays).dtype({Kind::f32}).shape({-1, -1, -1, 9}, "(B, H, W, 9)").packed_inner(2);
  const long long B = (long long)rays.shape(0), H = (long long)rays.shape(1), W = (long long)rays.shape(2);
  arg(fn, "pts3d_norm", q).dtype({Kind::f32}).shape({B, H * W, 3}, "(B, H·W, 3)").packed_inner(2);
  arg(fn, "p_init", p_init).dtype({Kind::f32}).shape({B, H * W, 2}, "(B, H·W, 2)").packed_inner(2);
  match::MatchParams prm;
  prm.max_iter = max_iter;
  prm.lambda_init = lambda_init;
  prm.convergence_thresh = cost_thresh;
  float* p;
  std::uint8_t* conv;
  nb::list out;
  if (at.cuda) {
#if RAYSLAM_PY_CUDA
    match::detail::check_lm_params(prm, fn);
    out.append(new_device_array<float>(at.device, {std::size_t(B), std::size_t(H * W), 2}, &p));
    out.append(new_device_array<std::uint8_t>(at.device, {std::size_t(B), std::size_t(H * W)}, &conv, nb::dtype<bool>()));
    const auto pol = cuda_policy(at.device);
    nb::gil_scoped_release release;
    cuda_host::device_synchronize(pol);
    for (long long b = 0; b < B; ++b)
      cuda_host::device_project_rays(
          pol, prm,
          ImageView<const float, 9>(element<const float>(rays, {std::size_t(b), 0, 0, 0}), int(W), int(H),
                                    std::ptrdiff_t(rays.stride(1))),
          element<const float>(q, {std::size_t(b), 0, 0}), element<const float>(p_init, {std::size_t(b), 0, 0}),
          H * W, p + b * H * W * 2, conv + b * H * W);
#endif
    return out;
  }
  Out p_out = new_array<float>({std::size_t(B), std::size_t(H * W), 2}, &p);
  Out c_out = new_array<std::uint8_t>({std::size_t(B), std::size_t(H * W)}, &conv, nb::dtype<bool>());
  with_policy(fn, policy, [&](const auto& pol) {
    nb::gil_scoped_release release;
    for (long long b = 0; b < B; ++b) {
      const ImageView<const float, 9> img(element<const float>(rays, {std::size_t(b), 0, 0, 0}), int(W), int(H),
                                          std::ptrdiff_t(rays.stride(1)));
      match::project_rays_into(pol, prm, img, element<const float>(q, {std::size_t(b), 0, 0}),
                               element<const float>(p_init, {std::size_t(b), 0, 0}), std::ptrdiff_t(H * W),
                               p + b * H * W * 2, conv + b * H * W);
    }
    return 0;
  });
  out.append(p_out);
  out.append(c_out);
  return out;
}

template <class T, class Index>
void refine_batch(const Placement& at, const std::string& policy, const match::MatchParams& prm, const In& D11,
                  const In& D21, const In& p1, Index* out) {
  const std::size_t B = D11.shape(0), H = D11.shape(1), W = D11.shape(2);
  if (at.cuda) {
#if RAYSLAM_PY_CUDA
    const auto pol = cuda_policy(at.device);
    nb::gil_scoped_release release;
    cuda_host::device_synchronize(pol);
    for (std::size_t b = 0; b < B; ++b)
      cuda_host::device_refine_matches(
          pol, prm,
          ImageView<const T, 24>(element<const T>(D11, {b, 0, 0, 0}), int(W), int(H), std::ptrdiff_t(D11.stride(1))),
          element<const T>(D21, {b, 0, 0}), element<const Index>(p1, {b, 0, 0}), (long long)(H * W),
          out + b * H * W * 2);
#endif
    return;
  }
  with_policy("refine_matches", policy, [&](const auto& pol) {
    nb::gil_scoped_release release;
    for (std::size_t b = 0; b < B; ++b) {
      const ImageView<const T, 24> d11(element<const T>(D11, {b, 0, 0, 0}), int(W), int(H),
                                       std::ptrdiff_t(D11.stride(1)));
      match::refine_matches_into(pol, prm, d11, element<const T>(D21, {b, 0, 0}), element<const Index>(p1, {b, 0, 0}),
                                 std::ptrdiff_t(H * W), out + b * H * W * 2);
    }
    return 0;
  });
}

nb::list refine_matches(const In& D11, const In& D21, const In& p1, int radius, int dilation_max,
                        bool reference_arithmetic, const std::string& policy) {
  const char* fn = "refine_matches";
  const Placement at = place(fn, {where("D11", D11), where("D21", D21), where("p1", p1)});
  arg(fn, "D11", D11).dtype({Kind::f16, Kind::f32}).shape({-1, -1, -1, -1}, "(B, H, W, F)");
  const long long B = (long long)D11.shape(0), H = (long long)D11.shape(1), W = (long long)D11.shape(2),
                  F = (long long)D11.shape(3);
  if (F != 24) arg(fn, "D11", D11).value_error("has F = " + std::to_string(F) + " descriptor channels: MASt3R's are 24");
  arg(fn, "D11", D11).packed_inner(2);
  const auto d21 = arg(fn, "D21", D21);
  d21.shape({B, H * W, F}, "(B, H·W, F)").packed_inner(2);
  if (kind_of(D21.dtype()) != kind_of(D11.dtype()))
    d21.type_error("has dtype " + dtype_string(D21) + ", expected D11's " + dtype_string(D11));
  arg(fn, "p1", p1).dtype({Kind::i64, Kind::i32}).shape({B, H * W, 2}, "(B, H·W, 2)").packed_inner(2);
  match::MatchParams prm;
  prm.radius = radius;
  prm.dilation_max = dilation_max;
  prm.reference_arithmetic = reference_arithmetic;
  nb::list out;
  const std::vector<std::size_t> shape = {std::size_t(B), std::size_t(H * W), 2};
  const bool half = kind_of(D11.dtype()) == Kind::f16;
  auto go = [&](auto* o) {
    half ? refine_batch<Eigen::half>(at, policy, prm, D11, D21, p1, o)
         : refine_batch<float>(at, policy, prm, D11, D21, p1, o);
  };
  auto output = [&](auto** o) -> nb::object {
    using I = std::remove_pointer_t<std::remove_pointer_t<decltype(o)>>;
#if RAYSLAM_PY_CUDA
    if (at.cuda) return new_device_array<I>(at.device, shape, o);
#endif
    return nb::cast(new_array<I>(shape, o));
  };
  if (kind_of(p1.dtype()) == Kind::i64) {
    std::int64_t* o;
    out.append(output(&o));
    go(o);
  } else {
    std::int32_t* o;
    out.append(output(&o));
    go(o);
  }
  return out;
}

/// The arguments every gauss_newton_* shares, checked and viewed. On a CUDA device the small arrays the host reads
/// (Twc, ii, jj, K) are copied to `host`; the rest stays where it is (the backend's device linearizer reads it).
struct Graph {
  std::vector<solve::DenseKeyframe> kfs;
  std::vector<solve::DenseEdge> edges;
  std::vector<lie::Sim3d> T;
  long long N = 0, HW = 0;
  Placement at;
  std::vector<std::vector<unsigned char>> host;
};

/// a itself on the host; on a CUDA device a host copy of it (it must be contiguous there), kept in g.host.
In host_view(Graph& g, const char* fn, const char* name, const In& a) {
  if (!g.at.cuda) return a;
#if RAYSLAM_PY_CUDA
  arg(fn, name, a).contiguous();
  g.host.emplace_back(a.nbytes());
  cuda_host::device_copy(cuda_policy(g.at.device), g.host.back().data(), a.data(), a.nbytes());
  std::vector<std::size_t> shape(a.ndim());
  for (std::size_t d = 0; d < a.ndim(); ++d) shape[d] = a.shape(d);
  return In(g.host.back().data(), a.ndim(), shape.data(), nb::handle(), nullptr, a.dtype(), nb::device::cpu::value);
#else
  (void)fn, (void)name;
  return a;
#endif
}

Graph graph(const char* fn, const In& Twc_in, const In& Xs, const In& Cs, const In& ii_in, const In& jj_in,
            const In& idx, const In& valid, const In& Q, int width, const In* K = nullptr) {
  Graph g;
  std::vector<Where> ws = {where("Twc", Twc_in), where("Xs", Xs), where("Cs", Cs), where("ii", ii_in),
                           where("jj", jj_in), where("idx_ii2jj", idx), where("valid_match", valid), where("Q", Q)};
  if (K) ws.push_back(where("K", *K));
  g.at = place(fn, ws);
  arg(fn, "Twc", Twc_in).dtype({Kind::f32, Kind::f64}).shape({-1, 8}, "(N, 8)");
  g.N = (long long)Twc_in.shape(0);
  arg(fn, "Xs", Xs).dtype({Kind::f32}).shape({g.N, -1, 3}, "(N, HW, 3)").packed_inner(2);
  g.HW = (long long)Xs.shape(1);
  arg(fn, "Cs", Cs).dtype({Kind::f32}).shape({g.N, g.HW, 1}, "(N, HW, 1)").packed_inner(2);
  arg(fn, "ii", ii_in).dtype({Kind::i64}).shape({-1}, "(E,)");
  const long long E = (long long)ii_in.shape(0);
  arg(fn, "jj", jj_in).dtype({Kind::i64}).shape({E}, "(E,)");
  arg(fn, "idx_ii2jj", idx).dtype({Kind::i64}).shape({E, g.HW}, "(E, HW)").packed_inner(1);
  arg(fn, "valid_match", valid).dtype({Kind::boolean}).shape({E, g.HW, 1}, "(E, HW, 1)").packed_inner(2);
  arg(fn, "Q", Q).dtype({Kind::f32}).shape({E, g.HW, 1}, "(E, HW, 1)").packed_inner(2);
  const In Twc = host_view(g, fn, "Twc", Twc_in), ii = host_view(g, fn, "ii", ii_in), jj = host_view(g, fn, "jj", jj_in);
  if (width <= 0 || g.HW % width != 0)
    throw nb::value_error((std::string(fn) + ": HW = " + std::to_string(g.HW) + " pixels is not a multiple of width " +
                           std::to_string(width))
                              .c_str());
  // The rows of Twc and Xs follow the sorted unique keyframe ids of cat(ii, jj), as in the reference.
  std::map<std::int64_t, int> row;
  for (long long e = 0; e < E; ++e) {
    row[*element<const std::int64_t>(ii, {std::size_t(e)})] = 0;
    row[*element<const std::int64_t>(jj, {std::size_t(e)})] = 0;
  }
  if ((long long)row.size() != g.N)
    throw nb::value_error((std::string(fn) + ": ii and jj name " + std::to_string(row.size()) +
                           " keyframes, but Twc and Xs have N = " + std::to_string(g.N) +
                           " rows (one per sorted unique id of cat(ii, jj))")
                              .c_str());
  int r = 0;
  for (auto& kv : row) kv.second = r++;
  const int H = int(g.HW / width);
  for (long long k = 0; k < g.N; ++k) {
    solve::DenseKeyframe kf;
    kf.X = PointmapView<const float>(element<const float>(Xs, {std::size_t(k), 0, 0}), width, H);
    kf.C = ImageView<const float, 1>(element<const float>(Cs, {std::size_t(k), 0, 0}), width, H);
    g.kfs.push_back(kf);
    Eigen::Matrix<double, 8, 1> p;
    for (int c = 0; c < 8; ++c)
      p[c] = kind_of(Twc.dtype()) == Kind::f32 ? double(*element<const float>(Twc, {std::size_t(k), std::size_t(c)}))
                                               : *element<const double>(Twc, {std::size_t(k), std::size_t(c)});
    lie::Sim3d T(lie::Map<const lie::Sim3d>(p.data()));
    g.T.push_back(T);
  }
  for (long long e = 0; e < E; ++e) {
    DenseMatchesView m;
    m.idx64 = element<const std::int64_t>(idx, {std::size_t(e), 0});
    m.valid = element<const std::uint8_t>(valid, {std::size_t(e), 0, 0});
    m.q = element<const float>(Q, {std::size_t(e), 0, 0});
    const int i = row[*element<const std::int64_t>(ii, {std::size_t(e)})];
    const int j = row[*element<const std::int64_t>(jj, {std::size_t(e)})];
    if (i == j)
      throw nb::value_error((std::string(fn) + ": edge " + std::to_string(e) + " joins keyframe " +
                             std::to_string(*element<const std::int64_t>(ii, {std::size_t(e)})) + " to itself")
                                .c_str());
    g.edges.push_back(solve::DenseEdge::viewing(i, j, m));
  }
  return g;
}

/// Runs the backend on g for `model`, writes Twc[1:] back, returns [dx (N−1, 7) float32] and fills `info`.
template <class Model>
nb::list solve_graph(const char* fn, Graph& g, InOut& Twc, const Model& model, double C_thresh, double Q_thresh,
                     int max_iter, double delta_thresh, const std::string& policy, nb::object info) {
  if (g.at.cuda) arg(fn, "Twc", Twc).contiguous();  // written back by one copy
  solve::DenseBackendParams prm;
  prm.C_conf = float(C_thresh);
  prm.Q_conf = float(Q_thresh);
  prm.max_iters = max_iter;
  prm.delta_norm = delta_thresh;
  if (max_iter < 0) throw nb::value_error((std::string(fn) + ": max_iter must be non-negative").c_str());
  const robust::Huber<double> loss;  // k = 1.345, per row, as the reference's kernels
  solve::DenseBackendResult res;
  const bool f32 = kind_of(Twc.dtype()) == Kind::f32;
  const std::size_t free = std::size_t(std::max<long long>(0, g.N - 1));
  float* dx = nullptr;
  nb::object dx_out;
  if (g.at.cuda) {
#if RAYSLAM_PY_CUDA
    dx_out = new_device_array<float>(g.at.device, {free, 7}, &dx);  // before the entry synchronisation
    const auto pol = cuda_policy(g.at.device);
    {
      nb::gil_scoped_release release;
      cuda_host::device_synchronize(pol);  // the caller's work that made the inputs
      res = solve::optimize_dense(pol, prm, model, loss, g.kfs, g.edges, g.T);
    }
    // Twc[1:] back in one copy of rows 1 … N−1
    std::vector<double> d;
    std::vector<float> f;
    for (long long k = 1; k < g.N; ++k)
      for (int c = 0; c < 8; ++c) {
        d.push_back(g.T[std::size_t(k)].params()[c]);
        f.push_back(float(d.back()));
      }
    if (g.N > 1)
      cuda_host::device_copy(pol, static_cast<unsigned char*>(Twc.data()) + 8 * (f32 ? 4 : 8),
                             f32 ? static_cast<const void*>(f.data()) : static_cast<const void*>(d.data()),
                             std::size_t(8 * (g.N - 1)) * (f32 ? 4 : 8));
#endif
  } else {
    res = with_policy(fn, policy, [&](const auto& pol) {
      nb::gil_scoped_release release;
      return solve::optimize_dense(pol, prm, model, loss, g.kfs, g.edges, g.T);
    });
    for (long long k = 1; k < g.N; ++k)
      for (int c = 0; c < 8; ++c) {
        const double v = g.T[std::size_t(k)].params()[c];
        if (f32)
          *element<float>(Twc, {std::size_t(k), std::size_t(c)}) = float(v);
        else
          *element<double>(Twc, {std::size_t(k), std::size_t(c)}) = v;
      }
  }
  std::vector<float> dxv(7 * free, 0.f);
  // The reference returns a zero step when its factorisation fails; ours is the last step computed.
  if (res.status != Status::singular && res.last_step.size() == Eigen::Index(7 * free))
    for (std::size_t k = 0; k < 7 * free; ++k) dxv[k] = float(res.last_step[Eigen::Index(k)]);
#if RAYSLAM_PY_CUDA
  if (g.at.cuda) cuda_host::device_copy(cuda_policy(g.at.device), dx, dxv.data(), dxv.size() * sizeof(float));
#endif
  if (!g.at.cuda) {
    dx_out = nb::cast(new_array<float>({free, 7}, &dx));
    std::copy(dxv.begin(), dxv.end(), dx);
  }
  if (!info.is_none()) {
    info["status"] = to_string(res.status);
    info["iterations"] = res.iterations;
    info["initial_cost"] = res.initial_cost;
    info["final_cost"] = res.final_cost;
    info["used_edges"] = res.used_edges;
  }
  nb::list out;
  out.append(dx_out);
  return out;
}

}  // namespace

void bind_mast3r(nb::module_& m) {
  m.def("iter_proj", &iter_proj, nb::arg("rays_with_grad"), nb::arg("pts3d_norm"), nb::arg("p_init"),
        nb::arg("max_iter"), nb::arg("lambda_init"), nb::arg("cost_thresh"), nb::kw_only(),
        nb::arg("policy") = "par",
        "Projective matching LM (MASt3R-SLAM's iter_proj): for every target ray pts3d_norm (B, HW, 3) find the "
        "pixel of the ray image rays_with_grad (B, H, W, 9) = [r, dr/du, dr/dv] whose ray it is, from p_init "
        "(B, HW, 2) [u, v]. Returns [p (B, HW, 2) float32, converged (B, HW) bool].");
  m.def("refine_matches", &refine_matches, nb::arg("D11"), nb::arg("D21"), nb::arg("p1"), nb::arg("radius"),
        nb::arg("dilation_max"), nb::kw_only(), nb::arg("reference_arithmetic") = false, nb::arg("policy") = "par",
        "Descriptor refinement (MASt3R-SLAM's refine_matches): from integer matches p1 (B, HW, 2) [u, v] in image 1, "
        "the best dot(D21[n], D11[v, u]) over dilations dilation_max..1 of a (2·radius+1)² window. D11 (B, H, W, 24) "
        "and D21 (B, HW, 24) float16 or float32. Scores sum in float32 unless reference_arithmetic (the reference's "
        "fp16 sums). Returns [p1_new (B, HW, 2)] in p1's integer dtype.");
  m.def(
      "gauss_newton_rays",
      [](InOut Twc, const In& Xs, const In& Cs, const In& ii, const In& jj, const In& idx, const In& valid,
         const In& Q, double sigma_ray, double sigma_dist, double C_thresh, double Q_thresh, int max_iter,
         double delta_thresh, const std::string& policy, nb::object info) {
        const char* fn = "gauss_newton_rays";
        arg(fn, "Xs", Xs).shape({-1, -1, 3}, "(N, HW, 3)");
        Graph g = graph(fn, In(Twc), Xs, Cs, ii, jj, idx, valid, Q, int(Xs.shape(1) > 0 ? Xs.shape(1) : 1));
        residual::RayDistance<double> model;
        model.sigma_ray = sigma_ray;
        model.sigma_dist = sigma_dist;
        return solve_graph(fn, g, Twc, model, C_thresh, Q_thresh, max_iter, delta_thresh, policy, info);
      },
      nb::arg("Twc"), nb::arg("Xs"), nb::arg("Cs"), nb::arg("ii"), nb::arg("jj"), nb::arg("idx_ii2jj"),
      nb::arg("valid_match"), nb::arg("Q"), nb::arg("sigma_ray"), nb::arg("sigma_dist"), nb::arg("C_thresh"),
      nb::arg("Q_thresh"), nb::arg("max_iter"), nb::arg("delta_thresh"), nb::kw_only(), nb::arg("policy") = "par",
      nb::arg("info") = nb::none(),
      "The ray-mode backend (MASt3R-SLAM's gauss_newton_rays): Gauss-Newton over the Sim3 poses Twc (N, 8) "
      "[t, q, s] (updated in place, the first kept fixed) with the 4-row ray/distance residual per matched pixel, "
      "Huber 1.345 per row. Returns [dx (N-1, 7) float32], the last step. info (a dict) receives status, "
      "iterations, initial_cost, final_cost and used_edges.");
  m.def(
      "gauss_newton_calib",
      [](InOut Twc, const In& Xs, const In& Cs, const In& K, const In& ii, const In& jj, const In& idx,
         const In& valid, const In& Q, int height, int width, int pixel_border, double z_eps, double sigma_pixel,
         double sigma_depth, double C_thresh, double Q_thresh, int max_iter, double delta_thresh,
         const std::string& policy, nb::object info) {
        const char* fn = "gauss_newton_calib";
        arg(fn, "K", K).dtype({Kind::f32, Kind::f64}).shape({3, 3}, "(3, 3)");
        if (height <= 0 || width <= 0)
          throw nb::value_error("gauss_newton_calib: height and width must be positive");
        Graph g = graph(fn, In(Twc), Xs, Cs, ii, jj, idx, valid, Q, width, &K);
        const In Kh = host_view(g, fn, "K", K);
        auto k = [&](std::size_t r, std::size_t c) {
          return kind_of(Kh.dtype()) == Kind::f32 ? double(*element<const float>(Kh, {r, c}))
                                                  : *element<const double>(Kh, {r, c});
        };
        if (g.HW != (long long)height * width)
          throw nb::value_error(("gauss_newton_calib: Xs has HW = " + std::to_string(g.HW) + " pixels, height·width = " +
                                 std::to_string((long long)height * width))
                                    .c_str());
        residual::PixelLogDepth<double> model;
        model.cam = camera::Pinholed::make(k(0, 0), k(1, 1), k(0, 2), k(1, 2), width, height);
        model.cam.depth_eps = z_eps;
        model.pixel_border = pixel_border;
        model.sigma_pixel = sigma_pixel;
        model.sigma_depth = sigma_depth;
        return solve_graph(fn, g, Twc, model, C_thresh, Q_thresh, max_iter, delta_thresh, policy, info);
      },
      nb::arg("Twc"), nb::arg("Xs"), nb::arg("Cs"), nb::arg("K"), nb::arg("ii"), nb::arg("jj"), nb::arg("idx_ii2jj"),
      nb::arg("valid_match"), nb::arg("Q"), nb::arg("height"), nb::arg("width"), nb::arg("pixel_border"),
      nb::arg("z_eps"), nb::arg("sigma_pixel"), nb::arg("sigma_depth"), nb::arg("C_thresh"), nb::arg("Q_thresh"),
      nb::arg("max_iter"), nb::arg("delta_thresh"), nb::kw_only(), nb::arg("policy") = "par",
      nb::arg("info") = nb::none(),
      "The calibrated backend (MASt3R-SLAM's gauss_newton_calib): pixel and log-depth residuals under the pinhole "
      "K (3, 3); otherwise as gauss_newton_rays. Returns [dx (N-1, 7) float32].");
  m.def(
      "gauss_newton_points",
      [](InOut Twc, const In& Xs, const In& Cs, const In& ii, const In& jj, const In& idx, const In& valid,
         const In& Q, double sigma_point, double C_thresh, double Q_thresh, int max_iter, double delta_thresh,
         const std::string& policy, nb::object info) {
        const char* fn = "gauss_newton_points";
        arg(fn, "Xs", Xs).shape({-1, -1, 3}, "(N, HW, 3)");
        Graph g = graph(fn, In(Twc), Xs, Cs, ii, jj, idx, valid, Q, int(Xs.shape(1) > 0 ? Xs.shape(1) : 1));
        residual::PointError<double> model;
        model.sigma_point = sigma_point;
        return solve_graph(fn, g, Twc, model, C_thresh, Q_thresh, max_iter, delta_thresh, policy, info);
      },
      nb::arg("Twc"), nb::arg("Xs"), nb::arg("Cs"), nb::arg("ii"), nb::arg("jj"), nb::arg("idx_ii2jj"),
      nb::arg("valid_match"), nb::arg("Q"), nb::arg("sigma_point"), nb::arg("C_thresh"), nb::arg("Q_thresh"),
      nb::arg("max_iter"), nb::arg("delta_thresh"), nb::kw_only(), nb::arg("policy") = "par",
      nb::arg("info") = nb::none(),
      "The 3D point-error backend (MASt3R-SLAM's gauss_newton_points): r = T_ij·X_j − X_i with sigma_point; "
      "otherwise as gauss_newton_rays. Returns [dx (N-1, 7) float32].");
}

}  // namespace rayslam_py
