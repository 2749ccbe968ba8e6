// The host fast paths of matching against their definitions: the AVX2 refinement scores as descriptor_dot's device
// order with fused multiply–adds and picks as refine_pixel's scan does (float and half, every radius and dilation,
// starts on and off the border); the LM run for several pixels in lockstep (portable, and in AVX2 lanes) gives each
// pixel's single-pixel result.
#include <doctest/doctest.h>

#include <cmath>
#include <random>
#include <vector>

#include "rayslam/match/match.hpp"
#include "support/property.hpp"
#include "support/synth_pairs.hpp"

using namespace rayslam;
using rayslam_test::check_property;
using rayslam_test::Trial;

namespace {

/// The CUDA kernel's score: eight interleaved partial sums by fused multiply–adds, summed pairwise.
template <class T>
float fma_order_dot(const T* a, const T* b) {
  float acc[8] = {0.f, 0.f, 0.f, 0.f, 0.f, 0.f, 0.f, 0.f};
  for (int c = 0; c < 24; c += 8)
    for (int k = 0; k < 8; ++k) acc[k] = std::fma(float(a[c + k]), float(b[c + k]), acc[k]);
  return ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
}

/// refine_pixel's definition with that score.
template <class T>
void refine_reference(const ImageView<const T, 24>& D, const T* target, int& u, int& v, int radius, int dmax) {
  float best = 0.f;
  int bu = u, bv = v;
  for (int d = dmax; d >= 1; --d) {
    const int u0 = bu, v0 = bv;
    for (int j = -radius; j <= radius; ++j)
      for (int i = -radius; i <= radius; ++i) {
        if (i == 0 && j == 0 && d != dmax) continue;
        const int uu = u0 + i * d, vv = v0 + j * d;
        if (!D.contains(uu, vv)) continue;
        const float s = fma_order_dot<T>(target, D.at(uu, vv));
        if (s > best) best = s, bu = uu, bv = vv;
      }
  }
  u = bu, v = bv;
}

template <class T>
int simd_refinement_disagreements(std::mt19937_64& rng, int trials) {
  std::uniform_int_distribution<int> size(4, 48), pad(0, 5), rad(0, 5), dil(0, 5);
  const int W = size(rng), H = size(rng), stride = 24 * W + pad(rng);
  std::vector<T> d11(std::size_t(stride) * H), target(24);
  std::normal_distribution<float> g(0.f, 1.f);
  for (auto& x : d11) x = T(g(rng));
  const ImageView<const T, 24> view(d11.data(), W, H, stride);
  std::uniform_int_distribution<int> pu(-3, W + 2), pv(-3, H + 2);
  int bad = 0;
  for (int t = 0; t < trials; ++t) {
    const int n = std::uniform_int_distribution<int>(0, W * H - 1)(rng);
    for (int c = 0; c < 24; ++c) target[std::size_t(c)] = T(float(view.at(n)[c]) + 0.3f * g(rng));
    if (t % 50 == 7) target[3] = T(NAN);  // every score NaN: nothing moves
    match::MatchParams prm;
    prm.radius = rad(rng);
    prm.dilation_max = dil(rng);
    const int u0 = pu(rng), v0 = pv(rng);  // starts outside the image too
    int ua = u0, va = v0, ub = u0, vb = v0;
    match::refine_pixel<T, 24>(view, target.data(), ua, va, prm);
    refine_reference<T>(view, target.data(), ub, vb, prm.radius, prm.dilation_max);
    bad += ua != ub || va != vb;
  }
  return bad;
}

}  // namespace

TEST_CASE("AVX2 refinement: the device order's scores and refine_pixel's pick, float and half") {
#if RAYSLAM_REFINE_AVX2
  if (!match::detail::cpu_has_avx2_fma()) {
    MESSAGE("this CPU lacks AVX2/FMA/F16C: refinement runs the portable loop, nothing to compare");
    return;
  }
  // The eight scores of score8 are fma_order_dot's bit for bit.
  check_property("score8 = fma order", 1000, [&](auto& rng, int) {
    std::normal_distribution<float> g(0.f, 1.f);
    std::vector<float> a(24), b(8 * 24);
    for (auto& x : a) x = g(rng);
    for (auto& x : b) x = g(rng) * std::exp(3.f * g(rng));
    const float* ptr[8];
    for (int c = 0; c < 8; ++c) ptr[c] = &b[std::size_t(24 * c)];
    float s[8];
    match::detail::score8<float>(a.data(), ptr, s);
    int bad = 0;
    for (int c = 0; c < 8; ++c) bad += s[c] != fma_order_dot<float>(a.data(), ptr[c]);
    return Trial{double(bad), 0.0, "scores that differ from the device order"};
  });
  check_property("AVX2 refinement = reference", 1000, [&](auto& rng, int) {
    const int bad = simd_refinement_disagreements<float>(rng, 20) + simd_refinement_disagreements<Eigen::half>(rng, 20);
    return Trial{double(bad), 0.0, "refined pixels that differ from the definition"};
  });
#else
  MESSAGE("no AVX2 refinement in this build (not x86-64 GCC/Clang)");
#endif
}

TEST_CASE("the LM in lockstep (portable and AVX2) gives every pixel its single-pixel result") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::standard(), 96, 72);
  std::mt19937_64 r0(8);
  const auto s = rayslam_test::make_pair(P, r0, 5.0, 0.08, 21);
  const int W = 96, H = 72;
  std::vector<float> rays(std::size_t(W) * H * 9);
  match::ray_image_into(exec::seq, s.pred.ii.points(), ImageView<float, 9>(rays.data(), W, H));
  const ImageView<const float, 9> rv(rays.data(), W, H);
  check_property("lockstep LM", 1000, [&](auto& rng, int t) {
    std::uniform_real_distribution<float> pu(-5.f, W + 5.f), pv(-5.f, H + 5.f), near(-2.f, 2.f);
    std::uniform_int_distribution<int> pix(0, W * H - 1), iters(0, 12);
    match::MatchParams prm;
    prm.max_iter = iters(rng);
    prm.simd = t % 2 == 0;  // even trials take the AVX2 lanes where the CPU has them, odd ones the portable loop
    Eigen::Vector3f q[8], q4[4];
    Eigen::Vector2f p4[4], p8[8], p1[8];
    bool c4[4], c8[8];
    for (int k = 0; k < 8; ++k) {
      const int n = pix(rng);
      q[k] = match::unit_ray(s.pred.ji.points(), n % W, n / W);  // NaN where the pixel images nothing
      // Near the pixel itself (where the LM converges) or anywhere, off the image too.
      p8[k] = p1[k] = t % 3 ? Eigen::Vector2f(float(n % W) + near(rng), float(n / W) + near(rng))
                            : Eigen::Vector2f(pu(rng), pv(rng));
      if (k < 4) p4[k] = p8[k], q4[k] = q[k];
    }
    match::project_rays_lockstep<4>(rv, q4, p4, c4, prm);
    match::project_rays_on_host<8>(rv, q, p8, c8, prm);
    int bad = 0;
    auto same = [](const Eigen::Vector2f& a, const Eigen::Vector2f& b) {
      return (a.array() == b.array()).all() || (!a.allFinite() && !b.allFinite());
    };
    for (int k = 0; k < 8; ++k) {
      const bool c1 = match::project_ray(rv, q[k], p1[k], prm);
      bad += !same(p1[k], p8[k]) || c1 != c8[k];
      if (k < 4) bad += !same(p1[k], p4[k]) || c1 != c4[k];
    }
    return Trial{double(bad), 0.0, "pixels whose lockstep LM differs from the single one"};
  });
  // project_rays_into (groups of eight and a tail) equals project_ray pixel by pixel, in place too.
  const int count = 1003;
  std::vector<float> q(3 * count), p(2 * count), p_out(2 * count);
  std::vector<std::uint8_t> conv(count);
  std::mt19937_64 rng(77);
  std::uniform_real_distribution<float> pu(0.f, float(W)), pv(0.f, float(H));
  for (int n = 0; n < count; ++n) {
    const Eigen::Vector3f r = match::unit_ray(s.pred.ji.points(), n % W, n / W);
    for (int c = 0; c < 3; ++c) q[std::size_t(3 * n + c)] = r[c];
    p[std::size_t(2 * n)] = n % 17 ? pu(rng) : NAN;
    p[std::size_t(2 * n + 1)] = pv(rng);
  }
  std::vector<float> p_in = p;
  match::project_rays_into(exec::seq, match::MatchParams{}, rv, q.data(), p.data(), count, p_out.data(), conv.data());
  match::project_rays_into(exec::seq, match::MatchParams{}, rv, q.data(), p.data(), count, p.data(), conv.data());
  int bad = 0;
  for (int n = 0; n < count; ++n) {
    Eigen::Vector3f qn;
    Eigen::Vector2f pn;
    match::project_ray_start(n, q.data(), p_in.data(), qn, pn);
    const bool cn = match::project_ray(rv, qn, pn, match::MatchParams{});
    bad += pn.x() != p_out[std::size_t(2 * n)] || pn.y() != p_out[std::size_t(2 * n + 1)] || cn != bool(conv[n]);
    bad += p[std::size_t(2 * n)] != p_out[std::size_t(2 * n)] || p[std::size_t(2 * n + 1)] != p_out[std::size_t(2 * n + 1)];
  }
  CHECK(bad == 0);
}
