#pragma once
/// \file so3.hpp
/// SO(3), the rotation group.
///
/// Storage: a unit quaternion [qx, qy, qz, qw] (Eigen's coefficient order). Tangent: ω ∈ ℝ³, θ = ‖ω‖.
/// Convention (the whole library): **left perturbation**, R ← Exp(δ)·R. Every Jacobian J_out_in is a tangent-space
/// Jacobian for left perturbations of group-valued inputs and outputs:
///   out(Exp(δ)·in) = Exp(J_out_in·δ)·out(in) + O(δ²)        (group → group)
///   out(Exp(δ)·in) = out(in) + J_out_in·δ + O(δ²)            (group → vector, e.g. act, log)
/// A right-perturbation Jacobian follows as J^R = Adj(out)⁻¹·J·Adj(in) (see right_from_left_jacobian in lie.hpp).
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "rayslam/core/hd.hpp"
#include "rayslam/core/scalar.hpp"
#include "rayslam/lie/details.hpp"
#include "rayslam/lie/map.hpp"

namespace rayslam {
namespace lie {

template <class S>
class SO3;

/// Storage-agnostic SO(3) operations; Derived provides data() (4 scalars: x, y, z, w).
template <class Derived, class S>
class SO3Base {
 public:
  using Scalar = S;
  static constexpr int DoF = 3;
  static constexpr int num_parameters = 4;
  using Tangent = Eigen::Matrix<S, 3, 1>;
  using Point = Eigen::Matrix<S, 3, 1>;
  using Jacobian = Eigen::Matrix<S, 3, 3>;
  using ActJacobian = Eigen::Matrix<S, 3, 3>;
  using Matrix3 = Eigen::Matrix<S, 3, 3>;
  using Quaternion = Eigen::Quaternion<S>;

  RAYSLAM_HD const S* data() const { return derived().data(); }
  RAYSLAM_HD Eigen::Map<const Quaternion> quaternion() const { return Eigen::Map<const Quaternion>(data()); }
  RAYSLAM_HD Eigen::Map<const Eigen::Matrix<S, 4, 1>> params() const {
    return Eigen::Map<const Eigen::Matrix<S, 4, 1>>(data());
  }

  RAYSLAM_HD Matrix3 matrix() const { return quaternion().toRotationMatrix(); }

  /// Log: ω with θ ∈ [0, π]. Uses 2·atan2(‖v‖, w), well conditioned at θ → 0 and θ → π.
  /// J_w_this = J_l⁻¹(ω).
  RAYSLAM_HD Tangent log(Jacobian* J_w_this = nullptr) const {
    S qw = data()[3];
    Tangent v(data()[0], data()[1], data()[2]);
    if (qw < S(0)) {  // q and −q are the same rotation; pick the one with θ ≤ π
      qw = -qw;
      v = -v;
    }
    const S n2 = v.squaredNorm();
    S factor;
    if (n2 < sm::sqrt(sm::epsilon<S>()) * S(1e-4)) {
      // 2·atan(n/w)/n = 2/w − (2/3)·n²/w³ + O(n⁴), valid as w → 1.
      factor = S(2) / qw - S(2) / S(3) * n2 / (qw * qw * qw);
    } else {
      const S n = sm::sqrt(n2);
      factor = S(2) * sm::atan2(n, qw) / n;
    }
    const Tangent w = factor * v;
    if (J_w_this) *J_w_this = SO3<S>::left_jacobian_inverse(w);
    return w;
  }

  RAYSLAM_HD SO3<S> inverse(Jacobian* J_inv_this = nullptr) const {
    if (J_inv_this) *J_inv_this = -matrix().transpose();  // −Adj(R⁻¹)
    return SO3<S>::from_params_unchecked(-data()[0], -data()[1], -data()[2], data()[3]);
  }

  /// a·b with J_ab_a = I, J_ab_b = Adj(a) = R_a.
  template <class OD>
  RAYSLAM_HD SO3<S> compose(const SO3Base<OD, S>& b, Jacobian* J_ab_a = nullptr, Jacobian* J_ab_b = nullptr) const {
    if (J_ab_a) J_ab_a->setIdentity();
    if (J_ab_b) *J_ab_b = matrix();
    Quaternion q = quaternion() * b.quaternion();
    return SO3<S>::from_params_unchecked(q.x(), q.y(), q.z(), q.w());
  }

  /// R·p with J_out_this = −(R·p)^ and J_out_p = R.
  RAYSLAM_HD Point act(const Point& p, Jacobian* J_out_this = nullptr, Matrix3* J_out_p = nullptr) const {
    const Point out = quaternion()._transformVector(p);
    if (J_out_this) *J_out_this = -details::hat3(out);
    if (J_out_p) *J_out_p = matrix();
    return out;
  }

  /// Adj(R) = R: R·Exp(ω)·R⁻¹ = Exp(R·ω).
  RAYSLAM_HD Jacobian Adj() const { return matrix(); }

  template <class OD>
  RAYSLAM_HD SO3<S> operator*(const SO3Base<OD, S>& b) const { return compose(b); }
  RAYSLAM_HD Point operator*(const Point& p) const { return act(p); }

  template <class T>
  RAYSLAM_HD SO3<T> cast() const {
    return SO3<T>::from_params_unchecked(T(data()[0]), T(data()[1]), T(data()[2]), T(data()[3]));
  }

  /// Renormalises the stored quaternion in place. Returns false (and leaves NaN) when its norm is zero or not finite.
  RAYSLAM_HD bool normalize() {
    S* d = derived().data();
    const S n = sm::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2] + d[3] * d[3]);
    const bool ok = sm::isfinite(n) && n > S(0);
    const S inv = ok ? S(1) / n : sm::quiet_nan<S>();
    for (int i = 0; i < 4; ++i) d[i] *= inv;
    return ok;
  }

  /// Copies the parameters of another SO(3) of the same scalar into this storage.
  template <class OD>
  RAYSLAM_HD Derived& operator=(const SO3Base<OD, S>& o) {
    for (int i = 0; i < 4; ++i) derived().data()[i] = o.data()[i];
    return derived();
  }

 private:
  RAYSLAM_HD const Derived& derived() const { return static_cast<const Derived&>(*this); }
  RAYSLAM_HD Derived& derived() { return static_cast<Derived&>(*this); }
};

/// Owning SO(3).
template <class S>
class SO3 : public SO3Base<SO3<S>, S> {
  using Base = SO3Base<SO3<S>, S>;

 public:
  using typename Base::Jacobian;
  using typename Base::Matrix3;
  using typename Base::Point;
  using typename Base::Quaternion;
  using typename Base::Tangent;
  using Base::operator=;

  RAYSLAM_HD SO3() : q_(S(0), S(0), S(0), S(1)) {}
  /// From any non-zero quaternion (normalised here; a zero or non-finite one gives NaN).
  RAYSLAM_HD explicit SO3(const Quaternion& q) : q_(q.x(), q.y(), q.z(), q.w()) { this->normalize(); }
  template <class OD>
  RAYSLAM_HD SO3(const SO3Base<OD, S>& o) : q_(o.data()[0], o.data()[1], o.data()[2], o.data()[3]) {}
  RAYSLAM_HD SO3(const SO3& o) = default;
  RAYSLAM_HD SO3& operator=(const SO3& o) = default;

  RAYSLAM_HD const S* data() const { return q_.data(); }
  RAYSLAM_HD S* data() { return q_.data(); }

  /// Trusted parameters (already unit): no normalisation.
  RAYSLAM_HD static SO3 from_params_unchecked(const S& x, const S& y, const S& z, const S& w) {
    SO3 r;
    r.q_ << x, y, z, w;
    return r;
  }

  RAYSLAM_HD static SO3 identity() { return SO3(); }

  /// Exp(ω) with J_out_w = J_l(ω).
  RAYSLAM_HD static SO3 exp(const Tangent& w, Jacobian* J_out_w = nullptr) {
    const S t2 = w.squaredNorm();
    S half_sinc, c;
    if (t2 < sm::sqrt(sm::epsilon<S>())) {
      half_sinc = S(0.5) - t2 / S(48) + t2 * t2 / S(3840);  // sin(θ/2)/θ
      c = S(1) - t2 / S(8) + t2 * t2 / S(384);               // cos(θ/2)
    } else {
      const S t = sm::sqrt(t2);
      half_sinc = sm::sin(t / S(2)) / t;
      c = sm::cos(t / S(2));
    }
    if (J_out_w) *J_out_w = left_jacobian(w);
    return from_params_unchecked(half_sinc * w.x(), half_sinc * w.y(), half_sinc * w.z(), c);
  }

  RAYSLAM_HD static Matrix3 hat(const Tangent& w) { return details::hat3(w); }
  RAYSLAM_HD static Tangent vee(const Matrix3& m) { return details::vee3(m); }
  /// Small adjoint ad(ω) = ω^ (the Lie bracket [a, b] = a × b).
  RAYSLAM_HD static Jacobian ad(const Tangent& w) { return details::hat3(w); }

  /// J_l(ω) = I + b·ω^ + c·ω^² (Exp(ω + δ) = Exp(J_l δ)·Exp(ω)).
  RAYSLAM_HD static Jacobian left_jacobian(const Tangent& w) {
    const auto k = details::w_coeffs<false>(S(0), w.squaredNorm());
    return details::poly3(S(1), k.b, k.c, w);
  }
  RAYSLAM_HD static Jacobian left_jacobian_inverse(const Tangent& w) {
    const S t2 = w.squaredNorm();
    const auto k = details::w_coeffs<false>(S(0), t2);
    const auto ik = details::w_inv_coeffs(k, t2);
    return details::poly3(ik.alpha, ik.beta, ik.gamma, w);
  }
  /// J_r(ω) = J_l(−ω) (Exp(ω + δ) = Exp(ω)·Exp(J_r δ)).
  RAYSLAM_HD static Jacobian right_jacobian(const Tangent& w) { return left_jacobian(-w); }
  RAYSLAM_HD static Jacobian right_jacobian_inverse(const Tangent& w) { return left_jacobian_inverse(-w); }

  /// Nearest rotation (Frobenius) to a 3×3 matrix: projects slightly non-orthonormal input, never aborts.
  /// Throws rayslam::Error for non-finite or rank < 2 input. Host only.
  static SO3 from_matrix(const Matrix3& m);

  /// Uniform rotation (Shoemake). `rng` is a UniformRandomBitGenerator.
  template <class Rng>
  static SO3 sample_uniform(Rng& rng);

 private:
  Eigen::Matrix<S, 4, 1> q_;
};

/// View of SO(3) parameters in caller memory (4 scalars, x y z w). Writes go straight to that memory.
template <class S>
class Map<SO3<S>> : public SO3Base<Map<SO3<S>>, S> {
  using Base = SO3Base<Map<SO3<S>>, S>;

 public:
  using Base::operator=;
  RAYSLAM_HD explicit Map(S* p) : p_(p) {}
  RAYSLAM_HD Map& operator=(const Map& o) {
    for (int i = 0; i < 4; ++i) p_[i] = o.p_[i];
    return *this;
  }
  RAYSLAM_HD const S* data() const { return p_; }
  RAYSLAM_HD S* data() { return p_; }

 private:
  S* p_;
};

template <class S>
class Map<const SO3<S>> : public SO3Base<Map<const SO3<S>>, S> {
 public:
  RAYSLAM_HD explicit Map(const S* p) : p_(p) {}
  RAYSLAM_HD const S* data() const { return p_; }

 private:
  const S* p_;
};

using SO3f = SO3<float>;
using SO3d = SO3<double>;

}  // namespace lie
}  // namespace rayslam

#include "rayslam/lie/so3_host.hpp"
