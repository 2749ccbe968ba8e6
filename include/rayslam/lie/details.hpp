#pragma once
/// \file details.hpp
/// Closed forms shared by SO(3), SE(3) and Sim(3).
///
/// Everything rests on one matrix function of the Sim(3) generator, for σ ∈ ℝ and ω ∈ ℝ³ with θ = ‖ω‖:
///
///   W(σ, ω) = ∫₀¹ e^{σs} exp(s·ω^) ds = a·I + b·ω^ + c·ω^²                                   (W)
///   a = ∫₀¹ e^{σs} ds,  b = ∫₀¹ e^{σs} sin(θs)/θ ds,  c = ∫₀¹ e^{σs} (1 − cos θs)/θ² ds.
///
/// With σ = 0 this is the SO(3) left Jacobian (a = 1, b = (1−cosθ)/θ², c = (θ−sinθ)/θ³) and the SE(3) "V"
/// matrix; with σ ≠ 0 it is the Sim(3) translation map t = W·τ. The Jacobians of Exp(ξ) also need the partial
/// derivatives of a, b, c with respect to σ and θ, which are integrals of the same kind.
///
/// Evaluation, exact in every regime (no truncated series in the group, see lietorch's Sim3 for the anti-example):
///  * θ ≥ 0.5: the integrals in closed form through z = σ + iθ, E_m = ∫₀¹ s^m e^{zs} ds, E₀ = (e^z−1)/z,
///    E₁ = (e^z−E₀)/z. |z| ≥ 0.5, so neither the division nor the recurrence loses precision.
///  * θ < 0.5: the kernels sin(x)/x, (1−cos x)/x², … expanded in x = θs (entire functions; 8 terms reach 1e-17 at
///    θ = 0.5), integrated term by term against P_n(σ) = ∫₀¹ s^n e^{σs} ds.
///  * P_n(σ): positive series for |σ| ≤ 24, the upward recurrence P_n = (e^σ − n·P_{n−1})/σ beyond
///    (moment_integrals).
/// The θ-series is written in θ² so that automatic differentiation (ceres::Jet) is exact at θ = 0.
#include <Eigen/Core>

#include "rayslam/core/hd.hpp"
#include "rayslam/core/scalar.hpp"

namespace rayslam {
namespace lie {
namespace details {

template <class S>
using Vec3 = Eigen::Matrix<S, 3, 1>;
template <class S>
using Mat3 = Eigen::Matrix<S, 3, 3>;

/// ω^ (cross-product matrix): ω^·v = ω × v.
template <class S>
RAYSLAM_HD inline Mat3<S> hat3(const Vec3<S>& w) {
  Mat3<S> m;
  m << S(0), -w.z(), w.y(), w.z(), S(0), -w.x(), -w.y(), w.x(), S(0);
  return m;
}

template <class S>
RAYSLAM_HD inline Vec3<S> vee3(const Mat3<S>& m) {
  return Vec3<S>(S(0.5) * (m(2, 1) - m(1, 2)), S(0.5) * (m(0, 2) - m(2, 0)), S(0.5) * (m(1, 0) - m(0, 1)));
}

/// Coefficients of W(σ, ω) and their partial derivatives.
template <class S>
struct WCoeffs {
  S a, b, c;        ///< W = a·I + b·ω^ + c·ω^²
  S a_s, b_s, c_s;  ///< ∂a/∂σ, ∂b/∂σ, ∂c/∂σ
  S b_t, c_t;       ///< (∂b/∂θ)/θ, (∂c/∂θ)/θ  (so ∂b/∂ω = b_t·ωᵀ)
};

/// 1/k for k = 0 … 127 (1/0 read as 0), so that the moment series multiply instead of dividing: a table on the
/// host, computed on the device (the same correctly rounded quotients).
struct Reciprocals {
#if RAYSLAM_DEVICE_PASS
  RAYSLAM_HD double operator[](int k) const { return k ? 1.0 / double(k) : 0.0; }
#else
  const double* r;
  Reciprocals() : r(table()) {}
  double operator[](int k) const { return r[k]; }
  static const double* table() {
    struct Table {
      double r[128];
      Table() {
        r[0] = 0;
        for (int k = 1; k < 128; ++k) r[k] = 1.0 / double(k);
      }
    };
    static const Table t;
    return t.r;
  }
#endif
};

/// P_n(σ) = ∫₀¹ s^n e^{σs} ds for n = 0 … N−1 (N ≤ 24), each to a few ε relative:
///  * 0 ≤ σ ≤ 24: P_n = Σ_j σ^j / (j!(n+j+1)), all terms positive;
///  * −24 ≤ σ < 0: substituting s → 1 − s, P_{N−1} = e^σ·(N−1)!·Σ_j (−σ)^j/(N+j)!, again all terms positive; then
///    downward, P_{n−1} = (e^σ − σ·P_n)/n, a sum of two positive terms (no cancellation, no error growth);
///  * |σ| > 24: upward, P_0 = (e^σ − 1)/σ, P_n = (e^σ − n·P_{n−1})/σ, stable while n < |σ| (an error in P_{n−1}
///    enters P_n times n/|σ|).
template <class S, int N>
RAYSLAM_HD inline void moment_integrals(const S& sigma, S (&P)[N]) {
  static_assert(N >= 1 && N <= 24, "moment_integrals: the upward recurrence beyond |σ| = 24 needs N ≤ 24");
  const S eps = sm::epsilon<S>();
  const Reciprocals inv;
  constexpr int kMaxTerms = 100;  // σ = ±24 needs ≈ 85 terms to reach ε relative
  if (sigma >= S(0) && sigma <= S(24)) {
    for (int n = 0; n < N; ++n) P[n] = S(0);
    S term(1);  // σ^j / j!
    for (int j = 0; j < kMaxTerms; ++j) {
      for (int n = 0; n < N; ++n) P[n] += term * S(inv[n + j + 1]);
      term *= sigma * S(inv[j + 1]);
      if (term < eps * S(1e-2) * P[N - 1]) break;  // P_{N−1} is the smallest
    }
  } else if (sigma < S(0) && sigma >= S(-24)) {
    const S m = -sigma, es = sm::exp(sigma);
    S u = S(inv[N]), sum(0);  // u_j = (N−1)!·m^j/(N+j)!
    for (int j = 0; j < kMaxTerms; ++j) {
      sum += u;
      u *= m * S(inv[N + j + 1]);
      if (u < eps * S(1e-2) * sum) break;
    }
    P[N - 1] = es * sum;
    for (int n = N - 1; n >= 1; --n) P[n - 1] = (es + m * P[n]) * S(inv[n]);
  } else {
    const S es = sm::exp(sigma);
    P[0] = sm::expm1(sigma) / sigma;
    for (int n = 1; n < N; ++n) P[n] = (es - S(n) * P[n - 1]) / sigma;
  }
}

/// W's coefficients at (σ, θ²); WithDerivatives = false leaves a_s … c_t zero and skips their work (Exp and Log
/// without Jacobians need a, b, c only).
template <bool WithDerivatives = true, class S>
RAYSLAM_HD inline WCoeffs<S> w_coeffs(const S& sigma, const S& theta2) {
  WCoeffs<S> k;
  constexpr int kTerms = 8;                                  // θ-series terms, exact to ~1e-17 at θ = 0.5
  constexpr int kN = 2 * kTerms + (WithDerivatives ? 3 : 1);  // highest moment: c_t uses P_{2j+4}, c P_{2j+2}
  k.a_s = k.b_s = k.c_s = k.b_t = k.c_t = S(0);
  if (theta2 < S(0.25)) {
    S P[kN];
    moment_integrals<S, kN>(sigma, P);
    k.a = P[0];
    if constexpr (WithDerivatives) k.a_s = P[1];
    k.b = k.c = S(0);
    S tk(1);         // θ^{2k}
    double f1 = 1.0;  // 1/(2k+1)!
    double f2 = 0.5;  // 1/(2k+2)!
    double f3 = 1.0 / 6.0;   // 1/(2k+3)!
    double f4 = 1.0 / 24.0;  // 1/(2k+4)!
    for (int j = 0; j < kTerms; ++j) {
      const double sg = (j % 2 == 0) ? 1.0 : -1.0;
      k.b += tk * S(sg * f1) * P[2 * j + 1];
      k.c += tk * S(sg * f2) * P[2 * j + 2];
      if constexpr (WithDerivatives) {
        k.b_s += tk * S(sg * f1) * P[2 * j + 2];
        k.c_s += tk * S(sg * f2) * P[2 * j + 3];
        k.b_t += tk * S(-sg * (2 * j + 2) * f3) * P[2 * j + 3];
        k.c_t += tk * S(-sg * (2 * j + 2) * f4) * P[2 * j + 4];
      }
      tk *= theta2;
      f1 /= double((2 * j + 2) * (2 * j + 3));
      f2 /= double((2 * j + 3) * (2 * j + 4));
      f3 /= double((2 * j + 4) * (2 * j + 5));
      f4 /= double((2 * j + 5) * (2 * j + 6));
    }
    return k;
  }
  const S theta = sm::sqrt(theta2);
  S P[WithDerivatives ? 2 : 1];
  moment_integrals(sigma, P);
  // e^z with z = σ + iθ; E0 = (e^z − 1)/z, E1 = (e^z − E0)/z in real arithmetic.
  const S es = sm::exp(sigma);
  const S ezr = es * sm::cos(theta), ezi = es * sm::sin(theta);
  const S inv_z2 = S(1) / (sigma * sigma + theta2);
  auto cdiv = [&](const S& pr, const S& pi, S& qr, S& qi) {  // (pr + i·pi) / z
    qr = (pr * sigma + pi * theta) * inv_z2;
    qi = (pi * sigma - pr * theta) * inv_z2;
  };
  S C0, S0;
  cdiv(ezr - S(1), ezi, C0, S0);
  const S inv_t2 = S(1) / theta2;
  k.a = P[0];
  k.b = S0 / theta;
  k.c = (P[0] - C0) * inv_t2;
  if constexpr (WithDerivatives) {
    S C1, S1;
    cdiv(ezr - C0, ezi - S0, C1, S1);
    k.a_s = P[WithDerivatives ? 1 : 0];
    k.b_s = S1 / theta;
    k.c_s = (P[WithDerivatives ? 1 : 0] - C1) * inv_t2;
    k.b_t = (theta * C1 - S0) * inv_t2 / theta;
    k.c_t = (theta * S1 - S(2) * (P[0] - C0)) * inv_t2 * inv_t2;
  }
  return k;
}

/// W⁻¹ = α·I + β·ω^ + γ·ω^². On ω, W acts as a; on the plane ⊥ ω as the complex number p + iq with
/// p = a − cθ², q = bθ, so α = 1/a, β = −b/(p²+q²), γ = (b² − p·c)/(a(p²+q²)) (no cancellation at θ → 0).
/// p + iq = (e^z − 1)/z vanishes only at σ = 0, θ = 2πk, outside the principal branch θ ≤ π.
template <class S>
struct WInvCoeffs {
  S alpha, beta, gamma;
};

template <class S>
RAYSLAM_HD inline WInvCoeffs<S> w_inv_coeffs(const WCoeffs<S>& k, const S& theta2) {
  const S p = k.a - k.c * theta2;
  const S n2 = p * p + k.b * k.b * theta2;
  WInvCoeffs<S> r;
  r.alpha = S(1) / k.a;
  r.beta = -k.b / n2;
  r.gamma = (k.b * k.b - p * k.c) / (k.a * n2);
  return r;
}

/// α·I + β·ω^ + γ·ω^² as a matrix.
template <class S>
RAYSLAM_HD inline Mat3<S> poly3(const S& alpha, const S& beta, const S& gamma, const Vec3<S>& w) {
  const Mat3<S> W = hat3(w);
  return alpha * Mat3<S>::Identity() + beta * W + gamma * (W * W);
}

/// (α·I + β·ω^ + γ·ω^²)·v without forming the matrix.
template <class S>
RAYSLAM_HD inline Vec3<S> poly3_apply(const S& alpha, const S& beta, const S& gamma, const Vec3<S>& w,
                                      const Vec3<S>& v) {
  const Vec3<S> wv = w.cross(v);
  return alpha * v + beta * wv + gamma * w.cross(wv);
}

/// ∂(W(σ,ω)·τ)/∂ω for fixed σ and τ:  b·(−τ^) + c·[(ω·τ)I + ωτᵀ − 2τωᵀ] + (ω×τ)·b_t·ωᵀ + (ω×(ω×τ))·c_t·ωᵀ.
template <class S>
RAYSLAM_HD inline Mat3<S> d_wtau_d_omega(const WCoeffs<S>& k, const Vec3<S>& w, const Vec3<S>& tau) {
  const Vec3<S> wt = w.cross(tau);
  const Vec3<S> wwt = w.cross(wt);
  Mat3<S> d2 = w.dot(tau) * Mat3<S>::Identity() + w * tau.transpose() - S(2) * tau * w.transpose();
  return -k.b * hat3(tau) + k.c * d2 + (k.b_t * wt + k.c_t * wwt) * w.transpose();
}

/// ∂(W(σ,ω)·τ)/∂σ.
template <class S>
RAYSLAM_HD inline Vec3<S> d_wtau_d_sigma(const WCoeffs<S>& k, const Vec3<S>& w, const Vec3<S>& tau) {
  return poly3_apply(k.a_s, k.b_s, k.c_s, w, tau);
}

}  // namespace details
}  // namespace lie
}  // namespace rayslam
