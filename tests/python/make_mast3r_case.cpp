// Writes a MASt3R-shaped problem and the C++ engine's answers to it, for tests/python/test_mast3r.py: the Python
// drop-in (rayslam.mast3r) must give the same numbers from the same arrays.
//   make_mast3r_case OUT_DIR
// OUT_DIR/case.json lists every array (dtype, shape); OUT_DIR/NAME.bin holds it (C order, little-endian).
// Inputs: a synthetic 64×48 scene (default noise), three keyframes with perturbed Sim(3) poses, both directions of
// three pairs matched by match::match. Answers: the match steps (LM from the identity, refinement in both
// arithmetics, float32 and float16 descriptors) and optimize_dense for the three residual models (int32 edges the
// engine owns — the Python side views int64 arrays instead).
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "rayslam/match/match.hpp"
#include "rayslam/match/steps.hpp"
#include "rayslam/residual/models.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/solve/dense_backend.hpp"
#include "support/synth_pairs.hpp"

using namespace rayslam;

namespace {

struct Writer {
  std::string dir;
  std::string manifest = "{";

  template <class T>
  void put(const std::string& name, const char* dtype, const std::vector<std::size_t>& shape, const std::vector<T>& v) {
    std::size_t n = 1;
    for (auto s : shape) n *= s;
    RAYSLAM_CHECK(n == v.size(), name << ": " << v.size() << " values for its shape");
    std::ofstream f(dir + "/" + name + ".bin", std::ios::binary);
    f.write(reinterpret_cast<const char*>(v.data()), std::streamsize(v.size() * sizeof(T)));
    RAYSLAM_CHECK(f.good(), "cannot write " << dir << "/" << name << ".bin");
    manifest += std::string(manifest.size() > 1 ? ", " : "") + "\"" + name + "\": {\"dtype\": \"" + dtype +
                "\", \"shape\": [";
    for (std::size_t k = 0; k < shape.size(); ++k) manifest += (k ? ", " : "") + std::to_string(shape[k]);
    manifest += "]}";
  }
  void finish() {
    std::ofstream f(dir + "/case.json");
    f << manifest << "}\n";
    RAYSLAM_CHECK(f.good(), "cannot write " << dir << "/case.json");
  }
};

std::vector<float> sim3_rows(const std::vector<lie::Sim3d>& T) {
  std::vector<float> out;
  for (const auto& t : T)
    for (int c = 0; c < 8; ++c) out.push_back(float(t.params()[c]));
  return out;
}

template <class Model>
void backend_case(Writer& w, const std::string& name, const Model& model, const std::vector<solve::DenseKeyframe>& kfs,
                  const std::vector<solve::DenseEdge>& edges, const std::vector<float>& twc0) {
  std::vector<lie::Sim3d> T;
  for (std::size_t k = 0; k < kfs.size(); ++k) {
    Eigen::Matrix<double, 8, 1> p;
    for (int c = 0; c < 8; ++c) p[c] = double(twc0[8 * k + std::size_t(c)]);
    T.emplace_back(lie::Map<const lie::Sim3d>(p.data()));
  }
  solve::DenseBackendParams prm;  // the drop-in's settings: C 0, Q 1.5, 10 iterations, ‖dx‖ < 1e-8
  prm.C_conf = 0.f;
  prm.Q_conf = 1.5f;
  prm.max_iters = 10;
  prm.delta_norm = 1e-8;
  const auto r = solve::optimize_dense(exec::seq, prm, model, robust::Huber<double>{}, kfs, edges, T);
  std::printf("make_mast3r_case: %s: %s, %d iterations, cost %.6g -> %.6g, %d edges used\n", name.c_str(),
              to_string(r.status), r.iterations, r.initial_cost, r.final_cost, r.used_edges);
  std::vector<float> dx;
  for (Eigen::Index k = 0; k < r.last_step.size(); ++k) dx.push_back(float(r.last_step[k]));
  w.put(name + "_Twc", "float32", {kfs.size(), 8}, sim3_rows(T));
  w.put(name + "_dx", "float32", {kfs.size() - 1, 7}, dx);
  w.put(name + "_final_cost", "float64", {1}, std::vector<double>{r.final_cost});
}

}  // namespace

int main(int argc, char** argv) {
  try {
    RAYSLAM_CHECK(argc == 2, "usage: make_mast3r_case OUT_DIR");
    std::filesystem::create_directories(argv[1]);
    Writer w{argv[1]};
    const int W = 64, H = 48, N = W * H;
    const auto P = rayslam_test::make_predictor(synth::NoiseModel::standard(), W, H);
    std::mt19937_64 rng(2026);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    std::vector<lie::SE3d> pose;
    std::vector<ImagePrediction> mono;
    for (int k = 0; k < 3; ++k) {
      pose.emplace_back(lie::SO3d::exp(Eigen::Vector3d(0.03 * u(rng), 0.15 * k + 0.03 * u(rng), 0.03 * u(rng))),
                        Eigen::Vector3d(0.06 * k + 0.02 * u(rng), 0.02 * u(rng), 0.02 * u(rng)));
      mono.push_back(P.predict_mono(pose.back(), std::uint64_t(k)));
    }
    // The keyframe inputs, rows in sorted-id order; the ids the Python side uses are 3, 7 and 10.
    std::vector<float> Xs, Cs;
    for (const auto& m : mono) {
      Xs.insert(Xs.end(), m.X.begin(), m.X.end());
      Cs.insert(Cs.end(), m.C.begin(), m.C.end());
    }
    w.put("Xs", "float32", {3, std::size_t(N), 3}, Xs);
    w.put("Cs", "float32", {3, std::size_t(N), 1}, Cs);
    const std::vector<std::int64_t> ids = {3, 7, 10};
    // Poses: the truth at a per-keyframe scale, perturbed.
    std::vector<lie::Sim3d> T0;
    for (int k = 0; k < 3; ++k) {
      lie::Sim3d::Tangent d;
      for (int c = 0; c < 7; ++c) d[c] = k == 0 ? 0.0 : 0.01 * u(rng);
      T0.push_back(lie::Sim3d::exp(d) * lie::Sim3d(pose[std::size_t(k)].so3(), pose[std::size_t(k)].translation(), 1.0));
    }
    const std::vector<float> twc0 = sim3_rows(T0);
    w.put("Twc0", "float32", {3, 8}, twc0);
    // Edges: both directions of (0,1), (1,2), (0,2), matched by the engine.
    std::vector<solve::DenseEdge> edges;
    std::vector<std::int64_t> ii, jj, idx;
    std::vector<std::uint8_t> valid;
    std::vector<float> Q;
    const std::vector<std::pair<int, int>> pairs = {{0, 1}, {1, 2}, {0, 2}};
    const match::MatchParams mprm;
    for (const auto& pr : pairs)
      for (int dir = 0; dir < 2; ++dir) {
        const int i = dir ? pr.second : pr.first, j = dir ? pr.first : pr.second;
        const auto pp = P.predict_pair(pose[std::size_t(i)], pose[std::size_t(j)], std::uint64_t(10 * i + j));
        const auto m = match::match(exec::seq, mprm, pp.ii.points(), pp.ji.points(), pp.ii.desc(), pp.ji.desc());
        solve::DenseEdge e;
        e.i = i;
        e.j = j;
        e.idx = m.idx;
        e.valid = m.valid;
        e.q.resize(std::size_t(N));
        for (int n = 0; n < N; ++n) e.q[std::size_t(n)] = match_confidence(pp.ii.Q[std::size_t(m.idx[std::size_t(n)])], pp.ji.Q[std::size_t(n)]);
        ii.push_back(ids[std::size_t(i)]);
        jj.push_back(ids[std::size_t(j)]);
        idx.insert(idx.end(), e.idx.begin(), e.idx.end());
        valid.insert(valid.end(), e.valid.begin(), e.valid.end());
        Q.insert(Q.end(), e.q.begin(), e.q.end());
        edges.push_back(std::move(e));
        if (i == 0 && j == 1) {  // the match steps on this pair
          std::vector<float> rays(std::size_t(N) * 9), q(3 * std::size_t(N)), p0(2 * std::size_t(N)), p(2 * std::size_t(N));
          std::vector<std::uint8_t> conv(static_cast<std::size_t>(N));
          match::ray_image_into(exec::seq, pp.ii.points(), ImageView<float, 9>(rays.data(), W, H));
          for (int n = 0; n < N; ++n) {
            const Eigen::Vector3f r = match::unit_ray(pp.ji.points(), n % W, n / W);
            for (int c = 0; c < 3; ++c) q[3 * std::size_t(n) + std::size_t(c)] = r[c];
            p0[2 * std::size_t(n)] = float(n % W);
            p0[2 * std::size_t(n) + 1] = float(n / W);
          }
          match::project_rays_into(exec::seq, mprm, ImageView<const float, 9>(rays.data(), W, H), q.data(), p0.data(), N,
                                   p.data(), conv.data());
          std::vector<std::int64_t> p1(2 * std::size_t(N));
          for (std::size_t k = 0; k < p1.size(); ++k) p1[k] = std::int64_t(p[k]);  // the reference's .long()
          w.put("rays", "float32", {1, std::size_t(H), std::size_t(W), 9}, rays);
          w.put("pts3d_norm", "float32", {1, std::size_t(N), 3}, q);
          w.put("p_init", "float32", {1, std::size_t(N), 2}, p0);
          w.put("p", "float32", {1, std::size_t(N), 2}, p);
          w.put("converged", "bool", {1, std::size_t(N)}, conv);
          w.put("p1", "int64", {1, std::size_t(N), 2}, p1);
          w.put("D11", "float32", {1, std::size_t(H), std::size_t(W), 24}, pp.ii.D);
          w.put("D21", "float32", {1, std::size_t(N), 24}, pp.ji.D);
          std::vector<Eigen::half> h11(pp.ii.D.begin(), pp.ii.D.end()), h21(pp.ji.D.begin(), pp.ji.D.end());
          std::vector<std::uint16_t> b11(h11.size()), b21(h21.size());
          std::memcpy(b11.data(), h11.data(), 2 * h11.size());
          std::memcpy(b21.data(), h21.data(), 2 * h21.size());
          w.put("D11_f16", "float16", {1, std::size_t(H), std::size_t(W), 24}, b11);
          w.put("D21_f16", "float16", {1, std::size_t(N), 24}, b21);
          for (int ref = 0; ref < 2; ++ref) {
            match::MatchParams rp = mprm;
            rp.reference_arithmetic = ref == 1;
            const std::string tag = ref ? "_reference" : "";
            std::vector<std::int64_t> out(p1.size());
            match::refine_matches_into(exec::seq, rp, pp.ii.desc(), pp.ji.D.data(), p1.data(), N, out.data());
            w.put("p1_refined" + tag, "int64", {1, std::size_t(N), 2}, out);
            match::refine_matches_into(exec::seq, rp, ImageView<const Eigen::half, 24>(h11.data(), W, H), h21.data(),
                                       p1.data(), N, out.data());
            w.put("p1_refined_f16" + tag, "int64", {1, std::size_t(N), 2}, out);
          }
        }
      }
    const std::size_t E = edges.size();
    w.put("ii", "int64", {E}, ii);
    w.put("jj", "int64", {E}, jj);
    w.put("idx_ii2jj", "int64", {E, std::size_t(N)}, idx);
    w.put("valid_match", "bool", {E, std::size_t(N), 1}, valid);
    w.put("Q", "float32", {E, std::size_t(N), 1}, Q);
    std::vector<solve::DenseKeyframe> kfs;
    for (const auto& m : mono) {
      solve::DenseKeyframe kf;
      kf.X = m.points();
      kf.C = m.conf();
      kfs.push_back(kf);
    }
    backend_case(w, "rays", residual::RayDistance<double>{}, kfs, edges, twc0);
    const auto& im = P.camera();
    residual::PixelLogDepth<double> calib;
    calib.cam = camera::Pinholed::make(double(float(im.fx)), double(float(im.fy)), double(float(im.cx)),
                                       double(float(im.cy)), W, H);
    w.put("K", "float32", {3, 3},
          std::vector<float>{float(im.fx), 0.f, float(im.cx), 0.f, float(im.fy), float(im.cy), 0.f, 0.f, 1.f});
    backend_case(w, "calib", calib, kfs, edges, twc0);
    backend_case(w, "points", residual::PointError<double>{}, kfs, edges, twc0);
    w.finish();
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "make_mast3r_case: %s\n", e.what());
    return 1;
  }
}
