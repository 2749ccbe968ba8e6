#pragma once
/// \file loss.hpp
/// Robust loss kernels as stateless, device-callable policies (parameters are plain members).
///
/// Convention (Ceres's): a kernel maps the squared whitened residual s = ‖r‖² ≥ 0 to ρ(s); the cost of a residual
/// is ½·ρ(s). Every kernel has ρ(0) = 0 and, except Student-t, ρ′(0) = 1 (so for small residuals it is least
/// squares). ρ′(s) is the IRLS weight: minimising Σ½ρ(‖rᵢ‖²) by Gauss–Newton with weights ρ′ is IRLS.
/// operator()(s) returns {ρ, ρ′, ρ″}; weight(s) returns ρ′ alone (what the hot loops need); cast<T>() the same kernel
/// in scalar T.
#include <type_traits>
#include <utility>

#include "rayslam/core/hd.hpp"
#include "rayslam/core/scalar.hpp"

namespace rayslam {
namespace robust {

template <class S>
struct LossValue {
  S rho, d1, d2;  ///< ρ(s), ρ′(s), ρ″(s)
};

/// ρ(s) = s.
template <class S>
struct NoLoss {
  using Scalar = S;
  template <class T>
  RAYSLAM_HD NoLoss<T> cast() const {
    return {};
  }
  RAYSLAM_HD LossValue<S> operator()(const S& s) const { return {s, S(1), S(0)}; }
  RAYSLAM_HD S weight(const S&) const { return S(1); }
};

/// Huber: ρ = s for s ≤ k², 2k√s − k² beyond. IRLS weight 1 or k/|r| (MASt3R-SLAM's, k = 1.345).
template <class S>
struct Huber {
  using Scalar = S;
  template <class T>
  RAYSLAM_HD Huber<T> cast() const {
    Huber<T> l;
    l.k = T(k);
    return l;
  }
  S k = S(1.345);
  RAYSLAM_HD LossValue<S> operator()(const S& s) const {
    if (s <= k * k) return {s, S(1), S(0)};
    const S r = sm::sqrt(s);
    return {S(2) * k * r - k * k, k / r, -k / (S(2) * s * r)};
  }
  RAYSLAM_HD S weight(const S& s) const { return s <= k * k ? S(1) : k / sm::sqrt(s); }
};

/// Cauchy: ρ = k²·ln(1 + s/k²), ρ′ = 1/(1 + s/k²). k = 2.3849 gives 95 % efficiency on Gaussian noise.
template <class S>
struct Cauchy {
  using Scalar = S;
  template <class T>
  RAYSLAM_HD Cauchy<T> cast() const {
    Cauchy<T> l;
    l.k = T(k);
    return l;
  }
  S k = S(2.3849);
  RAYSLAM_HD LossValue<S> operator()(const S& s) const {
    const S c2 = k * k, u = S(1) + s / c2;
    return {c2 * sm::log(u), S(1) / u, -S(1) / (c2 * u * u)};
  }
  RAYSLAM_HD S weight(const S& s) const { return S(1) / (S(1) + s / (k * k)); }
};

/// Tukey's biweight: ρ = (k²/3)·(1 − (1 − s/k²)³) for s ≤ k², k²/3 beyond; ρ′ = (1 − s/k²)². k = 4.6851.
template <class S>
struct Tukey {
  using Scalar = S;
  template <class T>
  RAYSLAM_HD Tukey<T> cast() const {
    Tukey<T> l;
    l.k = T(k);
    return l;
  }
  S k = S(4.6851);
  RAYSLAM_HD LossValue<S> operator()(const S& s) const {
    const S c2 = k * k;
    if (s >= c2) return {c2 / S(3), S(0), S(0)};
    const S u = S(1) - s / c2;
    return {c2 / S(3) * (S(1) - u * u * u), u * u, -S(2) * u / c2};
  }
  RAYSLAM_HD S weight(const S& s) const {
    const S c2 = k * k;
    if (s >= c2) return S(0);
    const S u = S(1) - s / c2;
    return u * u;
  }
};

/// Geman–McClure: ρ = s·k²/(k² + s), ρ′ = k⁴/(k² + s)².
template <class S>
struct GemanMcClure {
  using Scalar = S;
  template <class T>
  RAYSLAM_HD GemanMcClure<T> cast() const {
    GemanMcClure<T> l;
    l.k = T(k);
    return l;
  }
  S k = S(1);
  RAYSLAM_HD LossValue<S> operator()(const S& s) const {
    const S c2 = k * k, d = c2 + s;
    return {s * c2 / d, c2 * c2 / (d * d), -S(2) * c2 * c2 / (d * d * d)};
  }
  RAYSLAM_HD S weight(const S& s) const {
    const S c2 = k * k, d = c2 + s;
    return c2 * c2 / (d * d);
  }
};

/// Student-t with ν degrees of freedom and scale k (twice its negative log-likelihood):
/// ρ = k²(ν+1)·ln(1 + s/(νk²)), ρ′ = (ν+1)/(ν + s/k²) — the classic IRLS weight, (ν+1)/ν at s = 0.
template <class S>
struct StudentT {
  using Scalar = S;
  template <class T>
  RAYSLAM_HD StudentT<T> cast() const {
    StudentT<T> l;
    l.nu = T(nu);
    l.k = T(k);
    return l;
  }
  S nu = S(5);
  S k = S(1);
  RAYSLAM_HD LossValue<S> operator()(const S& s) const {
    const S c2 = k * k, d = nu + s / c2;
    return {c2 * (nu + S(1)) * sm::log(d / nu), (nu + S(1)) / d, -(nu + S(1)) / (c2 * d * d)};
  }
  RAYSLAM_HD S weight(const S& s) const { return (nu + S(1)) / (nu + s / (k * k)); }
};

/// ρ_μ(s) = μ²·ρ(s/μ²): the same kernel with its scale widened by μ ≥ 1 (ρ′_μ(s) = ρ′(s/μ²)). Graduated
/// schemes (used by the tracker's optional annealing) start wide and shrink μ to 1, so redescending kernels can be
/// used from far initial values.
template <class Loss>
struct Scaled {
  using Scalar = typename Loss::Scalar;
  Loss loss{};
  Scalar mu2 = Scalar(1);
  /// The same kernel in scalar T (needs Loss::cast).
  template <class T>
  RAYSLAM_HD auto cast() const {
    Scaled<decltype(loss.template cast<T>())> l;
    l.loss = loss.template cast<T>();
    l.mu2 = T(mu2);
    return l;
  }
  RAYSLAM_HD LossValue<Scalar> operator()(const Scalar& s) const {
    const LossValue<Scalar> v = loss(s / mu2);
    return {mu2 * v.rho, v.d1, v.d2 / mu2};
  }
  RAYSLAM_HD Scalar weight(const Scalar& s) const { return loss.weight(s / mu2); }
};

/// True when L is a loss kernel of this file's convention: Scalar, operator()(s) → LossValue, weight(s).
template <class L, class = void>
struct is_loss : std::false_type {};
template <class L>
struct is_loss<L, std::void_t<typename L::Scalar,
                              decltype(std::declval<const L&>()(std::declval<const typename L::Scalar&>()).rho),
                              decltype(std::declval<const L&>().weight(std::declval<const typename L::Scalar&>()))>>
    : std::true_type {};

}  // namespace robust
}  // namespace rayslam
