#pragma once
/// \file sim3.hpp
/// Sim(3), similarity transforms X ↦ s·R·X + t.
///
/// Storage: [tx, ty, tz, qx, qy, qz, qw, s] — the lietorch / MASt3R-SLAM layout, so Map<Sim3f> sits directly on a
/// (…, 8) float buffer. Tangent ξ = [τ(3), ω(3), σ(1)]. Exp(ξ) = (s = e^σ, R = Exp_SO3(ω), t = W(σ, ω)·τ) with W
/// from details.hpp (exact in every regime). Left perturbation T ← Exp(δ)·T; Jacobians as documented in so3.hpp.
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "rayslam/core/error.hpp"
#include "rayslam/core/hd.hpp"
#include "rayslam/core/scalar.hpp"
#include "rayslam/lie/details.hpp"
#include "rayslam/lie/map.hpp"
#include "rayslam/lie/so3.hpp"

namespace rayslam {
namespace lie {

template <class S>
class Sim3;

template <class Derived, class S>
class Sim3Base {
 public:
  using Scalar = S;
  static constexpr int DoF = 7;
  static constexpr int num_parameters = 8;
  using Tangent = Eigen::Matrix<S, 7, 1>;
  using Point = Eigen::Matrix<S, 3, 1>;
  using Vector3 = Eigen::Matrix<S, 3, 1>;
  using Jacobian = Eigen::Matrix<S, 7, 7>;
  using Matrix3 = Eigen::Matrix<S, 3, 3>;
  using Matrix4 = Eigen::Matrix<S, 4, 4>;
  using ActJacobian = Eigen::Matrix<S, 3, 7>;

  RAYSLAM_HD const S* data() const { return derived().data(); }
  RAYSLAM_HD Eigen::Map<const Vector3> translation() const { return Eigen::Map<const Vector3>(data()); }
  RAYSLAM_HD Map<const SO3<S>> so3() const { return Map<const SO3<S>>(data() + 3); }
  RAYSLAM_HD Eigen::Map<const Eigen::Quaternion<S>> quaternion() const { return so3().quaternion(); }
  RAYSLAM_HD const S& scale() const { return data()[7]; }
  RAYSLAM_HD Eigen::Map<const Eigen::Matrix<S, 8, 1>> params() const {
    return Eigen::Map<const Eigen::Matrix<S, 8, 1>>(data());
  }
  RAYSLAM_HD Matrix3 rotation_matrix() const { return so3().matrix(); }
  /// [[s·R, t], [0, 1]].
  RAYSLAM_HD Matrix4 matrix() const {
    Matrix4 m = Matrix4::Identity();
    m.template topLeftCorner<3, 3>() = scale() * rotation_matrix();
    m.template topRightCorner<3, 1>() = translation();
    return m;
  }

  /// Log with J_xi_this = J_l⁻¹(ξ). σ = ln s, ω = Log_SO3(R), τ = W⁻¹·t.
  RAYSLAM_HD Tangent log(Jacobian* J_xi_this = nullptr) const {
    const Vector3 w = so3().log();
    const S sigma = sm::log(scale());
    const S t2 = w.squaredNorm();
    const auto ik = details::w_inv_coeffs(details::w_coeffs<false>(sigma, t2), t2);
    Tangent xi;
    xi.template head<3>() = details::poly3_apply(ik.alpha, ik.beta, ik.gamma, w, Vector3(translation()));
    xi.template segment<3>(3) = w;
    xi[6] = sigma;
    if (J_xi_this) *J_xi_this = Sim3<S>::left_jacobian_inverse(xi);
    return xi;
  }

  /// (s, R, t)⁻¹ = (1/s, Rᵀ, −Rᵀt/s), J_inv_this = −Adj(T⁻¹).
  RAYSLAM_HD Sim3<S> inverse(Jacobian* J_inv_this = nullptr) const {
    const SO3<S> ri = so3().inverse();
    const S si = S(1) / scale();
    const Sim3<S> out(ri, -si * ri.act(translation()), si);
    if (J_inv_this) *J_inv_this = -out.Adj();
    return out;
  }

  /// a·b = (s_a s_b, R_a R_b, s_a R_a t_b + t_a), J_ab_a = I, J_ab_b = Adj(a).
  template <class OD>
  RAYSLAM_HD Sim3<S> compose(const Sim3Base<OD, S>& b, Jacobian* J_ab_a = nullptr,
                             Jacobian* J_ab_b = nullptr) const {
    if (J_ab_a) J_ab_a->setIdentity();
    if (J_ab_b) *J_ab_b = Adj();
    return Sim3<S>(so3() * b.so3(), scale() * so3().act(b.translation()) + translation(), scale() * b.scale());
  }

  /// T·p = s·R·p + t with J_out_this = [I | −(T·p)^ | T·p] and J_out_p = s·R.
  RAYSLAM_HD Point act(const Point& p, ActJacobian* J_out_this = nullptr, Matrix3* J_out_p = nullptr) const {
    const Point out = scale() * so3().act(p) + translation();
    if (J_out_this) {
      J_out_this->template leftCols<3>().setIdentity();
      J_out_this->template middleCols<3>(3) = -details::hat3(out);
      J_out_this->col(6) = out;
    }
    if (J_out_p) *J_out_p = scale() * rotation_matrix();
    return out;
  }

  /// Adj(T) = [[s·R, t^·R, −t], [0, R, 0], [0, 0, 1]]: T·Exp(ξ)·T⁻¹ = Exp(Adj·ξ).
  RAYSLAM_HD Jacobian Adj() const {
    const Matrix3 R = rotation_matrix();
    const Vector3 t = translation();
    Jacobian a = Jacobian::Zero();
    a.template block<3, 3>(0, 0) = scale() * R;
    a.template block<3, 3>(0, 3) = details::hat3(t) * R;
    a.template block<3, 1>(0, 6) = -t;
    a.template block<3, 3>(3, 3) = R;
    a(6, 6) = S(1);
    return a;
  }

  template <class OD>
  RAYSLAM_HD Sim3<S> operator*(const Sim3Base<OD, S>& b) const { return compose(b); }
  RAYSLAM_HD Point operator*(const Point& p) const { return act(p); }

  template <class T>
  RAYSLAM_HD Sim3<T> cast() const {
    Sim3<T> r;
    for (int i = 0; i < 8; ++i) r.data()[i] = T(data()[i]);
    return r;
  }

  /// Renormalises the quaternion in place; false (NaN left) when it cannot be normalised or s is not a finite
  /// positive number.
  RAYSLAM_HD bool normalize() {
    const bool q_ok = Map<SO3<S>>(derived().data() + 3).normalize();
    const S s = derived().data()[7];
    return q_ok && sm::isfinite(s) && s > S(0);
  }

  template <class OD>
  RAYSLAM_HD Derived& operator=(const Sim3Base<OD, S>& o) {
    for (int i = 0; i < 8; ++i) derived().data()[i] = o.data()[i];
    return derived();
  }

 private:
  RAYSLAM_HD const Derived& derived() const { return static_cast<const Derived&>(*this); }
  RAYSLAM_HD Derived& derived() { return static_cast<Derived&>(*this); }
};

template <class S>
class Sim3 : public Sim3Base<Sim3<S>, S> {
  using Base = Sim3Base<Sim3<S>, S>;

 public:
  using typename Base::ActJacobian;
  using typename Base::Jacobian;
  using typename Base::Matrix3;
  using typename Base::Matrix4;
  using typename Base::Point;
  using typename Base::Tangent;
  using typename Base::Vector3;
  using Base::operator=;

  RAYSLAM_HD Sim3() { p_ << S(0), S(0), S(0), S(0), S(0), S(0), S(1), S(1); }
  template <class OD>
  RAYSLAM_HD Sim3(const SO3Base<OD, S>& r, const Vector3& t, const S& s) {
    p_.template head<3>() = t;
    for (int i = 0; i < 4; ++i) p_[3 + i] = r.data()[i];
    p_[7] = s;
  }
  /// From a quaternion (normalised here), a translation and a scale.
  RAYSLAM_HD Sim3(const Eigen::Quaternion<S>& q, const Vector3& t, const S& s) : Sim3(SO3<S>(q), t, s) {}
  template <class OD>
  RAYSLAM_HD Sim3(const Sim3Base<OD, S>& o) {
    for (int i = 0; i < 8; ++i) p_[i] = o.data()[i];
  }
  RAYSLAM_HD Sim3(const Sim3& o) = default;
  RAYSLAM_HD Sim3& operator=(const Sim3& o) = default;

  RAYSLAM_HD const S* data() const { return p_.data(); }
  RAYSLAM_HD S* data() { return p_.data(); }

  RAYSLAM_HD static Sim3 identity() { return Sim3(); }

  /// Exp(ξ) with J_out_xi = J_l(ξ).
  RAYSLAM_HD static Sim3 exp(const Tangent& xi, Jacobian* J_out_xi = nullptr) {
    const Vector3 tau = xi.template head<3>(), w = xi.template segment<3>(3);
    const S sigma = xi[6];
    const auto k = details::w_coeffs<false>(sigma, w.squaredNorm());
    if (J_out_xi) *J_out_xi = left_jacobian(xi);
    return Sim3(SO3<S>::exp(w), details::poly3_apply(k.a, k.b, k.c, w, tau), sm::exp(sigma));
  }

  /// 4×4 generator [[ω^ + σI, τ], [0, 0]].
  RAYSLAM_HD static Matrix4 hat(const Tangent& xi) {
    Matrix4 m = Matrix4::Zero();
    m.template topLeftCorner<3, 3>() =
        details::hat3(Vector3(xi.template segment<3>(3))) + xi[6] * Matrix3::Identity();
    m.template topRightCorner<3, 1>() = xi.template head<3>();
    return m;
  }
  RAYSLAM_HD static Tangent vee(const Matrix4& m) {
    Tangent xi;
    xi.template head<3>() = m.template topRightCorner<3, 1>();
    xi.template segment<3>(3) = details::vee3(Matrix3(m.template topLeftCorner<3, 3>()));
    xi[6] = (m(0, 0) + m(1, 1) + m(2, 2)) / S(3);
    return xi;
  }
  /// Small adjoint ad(ξ) = [[ω^ + σI, τ^, −τ], [0, ω^, 0], [0, 0, 0]].
  RAYSLAM_HD static Jacobian ad(const Tangent& xi) {
    const Vector3 tau = xi.template head<3>(), w = xi.template segment<3>(3);
    Jacobian a = Jacobian::Zero();
    a.template block<3, 3>(0, 0) = details::hat3(w) + xi[6] * Matrix3::Identity();
    a.template block<3, 3>(0, 3) = details::hat3(tau);
    a.template block<3, 1>(0, 6) = -tau;
    a.template block<3, 3>(3, 3) = details::hat3(w);
    return a;
  }

  /// J_l(ξ) = [[W, Q, u], [0, J_l^SO3(ω), 0], [0, 0, 1]] with t = W·τ,
  /// Q = ∂(Wτ)/∂ω + t^·J_l^SO3(ω), u = ∂(Wτ)/∂σ − t (exact; from Exp(ξ+δ) = Exp(J_l δ)·Exp(ξ)).
  RAYSLAM_HD static Jacobian left_jacobian(const Tangent& xi) {
    const Vector3 tau = xi.template head<3>(), w = xi.template segment<3>(3);
    const S t2 = w.squaredNorm();
    const auto k = details::w_coeffs(xi[6], t2);
    const auto k0 = details::w_coeffs(S(0), t2);
    const Matrix3 Jw = details::poly3(S(1), k0.b, k0.c, w);
    const Vector3 t = details::poly3_apply(k.a, k.b, k.c, w, tau);
    Jacobian J = Jacobian::Zero();
    J.template block<3, 3>(0, 0) = details::poly3(k.a, k.b, k.c, w);
    J.template block<3, 3>(0, 3) = details::d_wtau_d_omega(k, w, tau) + details::hat3(t) * Jw;
    J.template block<3, 1>(0, 6) = details::d_wtau_d_sigma(k, w, tau) - t;
    J.template block<3, 3>(3, 3) = Jw;
    J(6, 6) = S(1);
    return J;
  }
  /// J_l⁻¹(ξ) = [[W⁻¹, −W⁻¹·Q·J_SO3⁻¹, −W⁻¹·u], [0, J_SO3⁻¹, 0], [0, 0, 1]] (block back-substitution).
  RAYSLAM_HD static Jacobian left_jacobian_inverse(const Tangent& xi) {
    const Vector3 tau = xi.template head<3>(), w = xi.template segment<3>(3);
    const S t2 = w.squaredNorm();
    const auto k = details::w_coeffs(xi[6], t2);
    const auto k0 = details::w_coeffs(S(0), t2);
    const auto ik = details::w_inv_coeffs(k, t2);
    const auto ik0 = details::w_inv_coeffs(k0, t2);
    const Matrix3 Jw = details::poly3(S(1), k0.b, k0.c, w);
    const Matrix3 Jwi = details::poly3(ik0.alpha, ik0.beta, ik0.gamma, w);
    const Matrix3 Wi = details::poly3(ik.alpha, ik.beta, ik.gamma, w);
    const Vector3 t = details::poly3_apply(k.a, k.b, k.c, w, tau);
    const Matrix3 Q = details::d_wtau_d_omega(k, w, tau) + details::hat3(t) * Jw;
    const Vector3 u = details::d_wtau_d_sigma(k, w, tau) - t;
    Jacobian J = Jacobian::Zero();
    J.template block<3, 3>(0, 0) = Wi;
    J.template block<3, 3>(0, 3) = -Wi * Q * Jwi;
    J.template block<3, 1>(0, 6) = -Wi * u;
    J.template block<3, 3>(3, 3) = Jwi;
    J(6, 6) = S(1);
    return J;
  }
  RAYSLAM_HD static Jacobian right_jacobian(const Tangent& xi) { return left_jacobian(-xi); }
  RAYSLAM_HD static Jacobian right_jacobian_inverse(const Tangent& xi) { return left_jacobian_inverse(-xi); }

  /// From a 4×4 (or 3×4) matrix [[A, t], …]: s = |det A|^{1/3}, R = nearest rotation to A/s. Host only; throws on
  /// non-finite input or a singular A.
  template <class M>
  static Sim3 from_matrix(const Eigen::MatrixBase<M>& m) {
    RAYSLAM_CHECK(m.rows() >= 3 && m.cols() == 4, "Sim3::from_matrix: expected a 3x4 or 4x4 matrix, got "
                                                       << m.rows() << "x" << m.cols());
    RAYSLAM_CHECK(m.allFinite(), "Sim3::from_matrix: matrix has non-finite entries");
    const Matrix3 A = m.template topLeftCorner<3, 3>();
    using std::abs;
    using std::cbrt;
    const S s = S(cbrt(abs(A.determinant())));
    RAYSLAM_CHECK(s > S(0), "Sim3::from_matrix: the 3x3 block is singular, no scale");
    return Sim3(SO3<S>::from_matrix(A / s), Vector3(m.template block<3, 1>(0, 3)), s);
  }

  /// Uniform rotation, translation uniform in [−t_max, t_max]³, ln s uniform in [−log_s_max, log_s_max].
  template <class Rng>
  static Sim3 sample_uniform(Rng& rng, double t_max = 1.0, double log_s_max = 0.5) {
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    const SO3<S> r = SO3<S>::sample_uniform(rng);
    const double x = u(rng) * t_max, y = u(rng) * t_max, z = u(rng) * t_max, ls = u(rng) * log_s_max;
    return Sim3(r, Vector3(S(x), S(y), S(z)), S(std::exp(ls)));
  }

 private:
  Eigen::Matrix<S, 8, 1> p_;
};

template <class S>
class Map<Sim3<S>> : public Sim3Base<Map<Sim3<S>>, S> {
  using Base = Sim3Base<Map<Sim3<S>>, S>;

 public:
  using Base::operator=;
  RAYSLAM_HD explicit Map(S* p) : p_(p) {}
  RAYSLAM_HD Map& operator=(const Map& o) {
    for (int i = 0; i < 8; ++i) p_[i] = o.p_[i];
    return *this;
  }
  RAYSLAM_HD const S* data() const { return p_; }
  RAYSLAM_HD S* data() { return p_; }

 private:
  S* p_;
};

template <class S>
class Map<const Sim3<S>> : public Sim3Base<Map<const Sim3<S>>, S> {
 public:
  RAYSLAM_HD explicit Map(const S* p) : p_(p) {}
  RAYSLAM_HD const S* data() const { return p_; }

 private:
  const S* p_;
};

using Sim3f = Sim3<float>;
using Sim3d = Sim3<double>;

}  // namespace lie
}  // namespace rayslam
