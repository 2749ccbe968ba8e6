#pragma once
/// \file ray_lanes_avx2.hpp
/// The tracker's normal equations for residual::RayDistance<double> four correspondences at a time, in the double
/// lanes of AVX2 registers with fused multiply–adds, on x86-64 CPUs with AVX2 and FMA (chosen at run time,
/// TrackParams::simd; core/x86_simd.hpp). Lane k computes what residual::accumulate_pose_moments computes for its
/// correspondence — the same residual r = [ψ(P) − ψ(X_m); ‖P‖ − ‖X_m‖] with √information √q/σ, the same gates
/// (‖P‖ > min_range, finite rows), the same IRLS weights and robust cost under either weighting — into the same
/// moments (MomentNormalEquations7), using the symmetry of A = J_r_Pᵀ·W·J_r_P (6 of its 9 entries) and of
/// J_ψ = (I − ψψᵀ)/‖P‖. The pose-independent parts (ψ(X_m), ‖X_m‖, √q/σ) are computed once per tracking call, in
/// the model's own arithmetic.
///
/// Rounding differs from the portable path (fused products, P = (sR)·X + t instead of the quaternion rotation,
/// four partial sums per block): H and g agree to ~1e-12 of their largest entry, the residual rows ψ(P) − ψ(X_m)
/// magnifying P's rounding (tested). The order of every sum is fixed, so a
/// result is deterministic, and seq and par agree whenever they agree on the portable path.
#include <cmath>
#include <cstddef>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

#include "rayslam/core/x86_simd.hpp"
#include "rayslam/lie/sim3.hpp"
#include "rayslam/residual/linearize.hpp"
#include "rayslam/residual/models.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/robust/weighting.hpp"

namespace rayslam {
namespace track {
namespace detail {

/// True for the models that have a lane form here.
template <class Model>
constexpr bool has_ray_lanes = std::is_same<Model, residual::RayDistance<double>>::value;

/// The tracker's usable correspondences in structure-of-arrays form for the lanes: the source point, ψ(X_m), ‖X_m‖
/// and the rows' √information, each array padded with four zero entries (a zero point fails the range gate).
struct RayLaneData {
  std::vector<double> xs[3], psi_m[3], range_m, s_ray, s_dist;
  std::ptrdiff_t size = 0;

  void clear() {
    for_each([](std::vector<double>& v) { v.clear(); });
    size = 0;
  }
  /// Appends a correspondence the model accepts at some pose (X_m valid, q > 0): false when it never can.
  bool push(const residual::RayDistance<double>& model, const Eigen::Vector3d& Xs, const Eigen::Vector3d& Xm,
            double q) {
    if (!model.cam.valid_point(Xm) || !(q > 0.0)) return false;
    if (xs[0].size() != std::size_t(size)) for_each([&](std::vector<double>& v) { v.resize(std::size_t(size)); });
    const Eigen::Vector3d pm = model.cam.project(Xm);
    const double sq = sm::sqrt(q);
    for (int c = 0; c < 3; ++c) {
      xs[c].push_back(Xs[c]);
      psi_m[c].push_back(pm[c]);
    }
    range_m.push_back(model.cam.range(Xm));
    s_ray.push_back(sq / model.sigma_ray);
    s_dist.push_back(sq / model.sigma_dist);
    ++size;
    return true;
  }
  /// The four zero entries after the last correspondence that the lanes may read (a later push replaces them).
  void pad() {
    for_each([&](std::vector<double>& v) { v.resize(std::size_t(size) + 4, 0.0); });
  }

 private:
  template <class Fn>
  void for_each(Fn&& fn) {
    for (auto* v : {&xs[0], &xs[1], &xs[2], &psi_m[0], &psi_m[1], &psi_m[2], &range_m, &s_ray, &s_dist}) fn(*v);
  }
};

#if RAYSLAM_X86_SIMD

#define RAYSLAM_AVX2_FMA_FN __attribute__((target("avx2,fma"))) inline

/// A loss's IRLS weight ρ′(s) and ρ(s) for four values of s: one scalar call per lane, for any loss.
template <class Loss>
struct LaneLoss {
  RAYSLAM_AVX2_FMA_FN static void eval(const Loss& loss, __m256d s, __m256d& weight, __m256d& rho) {
    alignas(32) double x[4], w[4], r[4];
    _mm256_store_pd(x, s);
    for (int k = 0; k < 4; ++k) {
      w[k] = loss.weight(x[k]);
      r[k] = loss(x[k]).rho;
    }
    weight = _mm256_load_pd(w);
    rho = _mm256_load_pd(r);
  }
};

/// Huber in lanes: s ≤ k² gives (1, s), otherwise (k/√s, 2k√s − k²).
template <>
struct LaneLoss<robust::Huber<double>> {
  RAYSLAM_AVX2_FMA_FN static void eval(const robust::Huber<double>& loss, __m256d s, __m256d& weight, __m256d& rho) {
    const __m256d k = _mm256_set1_pd(loss.k), k2 = _mm256_set1_pd(loss.k * loss.k);
    const __m256d inlier = _mm256_cmp_pd(s, k2, _CMP_LE_OQ);
    const __m256d r = _mm256_sqrt_pd(s);
    weight = _mm256_blendv_pd(_mm256_div_pd(k, r), _mm256_set1_pd(1.0), inlier);
    rho = _mm256_blendv_pd(_mm256_fmsub_pd(_mm256_add_pd(k, k), r, k2), s, inlier);
  }
};

/// The tracker's graduated scale: ρ_μ(s) = μ²ρ(s/μ²), ρ′_μ(s) = ρ′(s/μ²).
template <class Loss>
struct LaneLoss<robust::Scaled<Loss>> {
  RAYSLAM_AVX2_FMA_FN static void eval(const robust::Scaled<Loss>& l, __m256d s, __m256d& weight, __m256d& rho) {
    const __m256d mu2 = _mm256_set1_pd(l.mu2);
    LaneLoss<Loss>::eval(l.loss, _mm256_div_pd(s, mu2), weight, rho);
    rho = _mm256_mul_pd(mu2, rho);
  }
};

/// Index of the symmetric 3×3 entry (k, l) in the packed order 00 01 02 11 12 22.
constexpr int sym3(int k, int l) {
  return k <= l ? (k == 0 ? l : (k == 1 ? 2 + l : 5)) : sym3(l, k);
}

/// Lane accumulators: A0 (6), A1[k] (3 × 6), A2[kl] (6 × 6), b0 (3), b1 column k (3 × 3), cost, rows.
constexpr int kA0 = 0, kA1 = 6, kA2 = 24, kB0 = 60, kB1 = 63, kCost = 72, kRows = 73, kLaneAcc = 74;

/// The moments of correspondences [lo, hi) of `d` at T (MomentNormalEquations7 of accumulate_pose_moments).
template <class Loss>
RAYSLAM_AVX2_FMA_FN residual::MomentNormalEquations7<double> ray_moments_avx2(
    const residual::RayDistance<double>& model, const Loss& loss, robust::Weighting mode, const lie::Sim3d& T,
    const RayLaneData& d, std::ptrdiff_t lo, std::ptrdiff_t hi) {
  const Eigen::Matrix3d sR = T.scale() * T.rotation_matrix();
  __m256d R[3][3], t[3];
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) R[r][c] = _mm256_set1_pd(sR(r, c));
    t[r] = _mm256_set1_pd(T.translation()[r]);
  }
  const __m256d zero = _mm256_setzero_pd(), one = _mm256_set1_pd(1.0), half = _mm256_set1_pd(0.5);
  const __m256d min2 = _mm256_set1_pd(model.cam.min_range * model.cam.min_range);
  const __m256d inf = _mm256_set1_pd(HUGE_VAL);
  const __m256d lane = _mm256_set_pd(3.0, 2.0, 1.0, 0.0);
  const bool per_block = mode == robust::Weighting::per_block;
  __m256d acc[kLaneAcc];
  for (auto& a : acc) a = zero;

  for (std::ptrdiff_t k = lo; k < hi; k += 4) {
    __m256d X[3], P[3], pm[3];
    for (int c = 0; c < 3; ++c) {
      X[c] = _mm256_loadu_pd(d.xs[c].data() + k);
      pm[c] = _mm256_loadu_pd(d.psi_m[c].data() + k);
    }
    for (int r = 0; r < 3; ++r)
      P[r] = _mm256_fmadd_pd(R[r][0], X[0], _mm256_fmadd_pd(R[r][1], X[1], _mm256_fmadd_pd(R[r][2], X[2], t[r])));
    const __m256d n2 = _mm256_fmadd_pd(P[0], P[0], _mm256_fmadd_pd(P[1], P[1], _mm256_mul_pd(P[2], P[2])));
    // The lanes in [lo, hi) whose point passes CentralRay::valid_point (finite, beyond min_range).
    __m256d m = _mm256_and_pd(_mm256_cmp_pd(n2, min2, _CMP_GT_OQ), _mm256_cmp_pd(n2, inf, _CMP_LT_OQ));
    m = _mm256_and_pd(m, _mm256_cmp_pd(_mm256_add_pd(_mm256_set1_pd(double(k - lo)), lane),
                                       _mm256_set1_pd(double(hi - lo)), _CMP_LT_OQ));
    const __m256d n = _mm256_sqrt_pd(n2), inv = _mm256_div_pd(one, n);
    __m256d psi[3], r[4], G[6];
    for (int c = 0; c < 3; ++c) {
      psi[c] = _mm256_mul_pd(P[c], inv);
      r[c] = _mm256_sub_pd(psi[c], pm[c]);
    }
    r[3] = _mm256_sub_pd(n, _mm256_loadu_pd(d.range_m.data() + k));
    for (int a = 0; a < 3; ++a)
      for (int b = a; b < 3; ++b)
        G[sym3(a, b)] = _mm256_mul_pd(_mm256_fnmadd_pd(psi[a], psi[b], a == b ? one : zero), inv);  // J_ψ
    const __m256d sr = _mm256_loadu_pd(d.s_ray.data() + k), sd = _mm256_loadu_pd(d.s_dist.data() + k);
    const __m256d s[4] = {sr, sr, sr, sd};
    __m256d w2[4];
    for (int i = 0; i < 4; ++i) {
      const __m256d w = _mm256_mul_pd(s[i], r[i]);
      w2[i] = _mm256_mul_pd(w, w);
    }
    // Rows with a non-finite whitened residual are rejected (weigh_correspondence); their s are zeroed for the loss.
    const __m256d wsum = _mm256_add_pd(_mm256_add_pd(w2[0], w2[1]), _mm256_add_pd(w2[2], w2[3]));
    m = _mm256_and_pd(m, _mm256_cmp_pd(wsum, inf, _CMP_LT_OQ));
    __m256d a[4], cost;
    if (per_block) {
      __m256d wt, rho;
      LaneLoss<Loss>::eval(loss, _mm256_and_pd(m, wsum), wt, rho);
      for (int i = 0; i < 4; ++i) a[i] = _mm256_mul_pd(_mm256_mul_pd(s[i], s[i]), wt);
      cost = _mm256_mul_pd(half, rho);
    } else {
      __m256d rho_sum = zero;
      for (int i = 0; i < 4; ++i) {
        __m256d wt, rho;
        LaneLoss<Loss>::eval(loss, _mm256_and_pd(m, w2[i]), wt, rho);
        a[i] = _mm256_mul_pd(_mm256_mul_pd(s[i], s[i]), wt);
        rho_sum = _mm256_add_pd(rho_sum, rho);
      }
      cost = _mm256_mul_pd(half, rho_sum);
    }
    // Rejected lanes contribute exact zeros: their weights, point and rows are masked to 0.
    for (int i = 0; i < 4; ++i) {
      a[i] = _mm256_and_pd(m, a[i]);
      r[i] = _mm256_and_pd(m, r[i]);
    }
    for (int c = 0; c < 3; ++c) {
      P[c] = _mm256_and_pd(m, P[c]);
      psi[c] = _mm256_and_pd(m, psi[c]);
    }
    for (auto& g : G) g = _mm256_and_pd(m, g);
    // A = Σ_i a_i J_iᵀJ_i and b = Σ_i a_i J_iᵀ r_i with rows J_i = J_ψ row i (i < 3) and ψᵀ (the range row).
    __m256d aG[3][3], a3psi[3];
    for (int i = 0; i < 3; ++i)
      for (int c = 0; c < 3; ++c) aG[i][c] = _mm256_mul_pd(a[i], G[sym3(i, c)]);
    for (int c = 0; c < 3; ++c) a3psi[c] = _mm256_mul_pd(a[3], psi[c]);
    __m256d A[6], bv[3];
    for (int p = 0; p < 3; ++p) {
      for (int q = p; q < 3; ++q) {
        __m256d x = _mm256_mul_pd(a3psi[p], psi[q]);
        for (int i = 0; i < 3; ++i) x = _mm256_fmadd_pd(aG[i][p], G[sym3(i, q)], x);
        A[sym3(p, q)] = x;
      }
      __m256d y = _mm256_mul_pd(a3psi[p], r[3]);
      for (int i = 0; i < 3; ++i) y = _mm256_fmadd_pd(aG[i][p], r[i], y);
      bv[p] = y;
    }
    // The moments (MomentNormalEquations7::add_point).
    for (int e = 0; e < 6; ++e) acc[kA0 + e] = _mm256_add_pd(acc[kA0 + e], A[e]);
    int kl = 0;
    for (int p = 0; p < 3; ++p) {
      for (int e = 0; e < 6; ++e) acc[kA1 + 6 * p + e] = _mm256_fmadd_pd(P[p], A[e], acc[kA1 + 6 * p + e]);
      for (int q = p; q < 3; ++q, ++kl) {
        const __m256d pp = _mm256_mul_pd(P[p], P[q]);
        for (int e = 0; e < 6; ++e) acc[kA2 + 6 * kl + e] = _mm256_fmadd_pd(pp, A[e], acc[kA2 + 6 * kl + e]);
      }
      for (int i = 0; i < 3; ++i) acc[kB1 + 3 * p + i] = _mm256_fmadd_pd(P[p], bv[i], acc[kB1 + 3 * p + i]);
    }
    for (int i = 0; i < 3; ++i) acc[kB0 + i] = _mm256_add_pd(acc[kB0 + i], bv[i]);
    acc[kCost] = _mm256_add_pd(acc[kCost], _mm256_and_pd(m, cost));
    acc[kRows] = _mm256_add_pd(acc[kRows], _mm256_and_pd(m, one));
  }

  // Lanes 0 + 1 + 2 + 3, in that order.
  double v[kLaneAcc];
  for (int e = 0; e < kLaneAcc; ++e) {
    alignas(32) double x[4];
    _mm256_store_pd(x, acc[e]);
    v[e] = ((x[0] + x[1]) + x[2]) + x[3];
  }
  auto sym = [&](int base) {
    Eigen::Matrix3d M;
    for (int p = 0; p < 3; ++p)
      for (int q = 0; q < 3; ++q) M(p, q) = v[base + sym3(p, q)];
    return M;
  };
  residual::MomentNormalEquations7<double> out;
  out.A0 = sym(kA0);
  for (int p = 0; p < 3; ++p) out.A1[p] = sym(kA1 + 6 * p);
  for (int e = 0; e < 6; ++e) out.A2[e] = sym(kA2 + 6 * e);
  for (int i = 0; i < 3; ++i) {
    out.b0[i] = v[kB0 + i];
    for (int p = 0; p < 3; ++p) out.b1(i, p) = v[kB1 + 3 * p + i];
  }
  out.cost = v[kCost];
  out.rows = int(v[kRows] + 0.5);
  return out;
}

#undef RAYSLAM_AVX2_FMA_FN
#endif  // RAYSLAM_X86_SIMD

}  // namespace detail
}  // namespace track
}  // namespace rayslam
