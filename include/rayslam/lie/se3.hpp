#pragma once
/// \file se3.hpp
/// SE(3), rigid motions X ↦ R·X + t.
///
/// Storage: [tx, ty, tz, qx, qy, qz, qw] (the lietorch SE3 layout). Tangent ξ = [τ(3), ω(3)].
/// Exp(ξ) = (R = Exp_SO3(ω), t = V(ω)·τ) with V = J_l^SO3(ω). Left perturbation T ← Exp(δ)·T, tangent-space
/// Jacobians J_out_in as documented in so3.hpp.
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
class SE3;

template <class Derived, class S>
class SE3Base {
 public:
  using Scalar = S;
  static constexpr int DoF = 6;
  static constexpr int num_parameters = 7;
  using Tangent = Eigen::Matrix<S, 6, 1>;
  using Point = Eigen::Matrix<S, 3, 1>;
  using Vector3 = Eigen::Matrix<S, 3, 1>;
  using Jacobian = Eigen::Matrix<S, 6, 6>;
  using Matrix3 = Eigen::Matrix<S, 3, 3>;
  using Matrix4 = Eigen::Matrix<S, 4, 4>;
  using ActJacobian = Eigen::Matrix<S, 3, 6>;

  RAYSLAM_HD const S* data() const { return derived().data(); }
  RAYSLAM_HD Eigen::Map<const Vector3> translation() const { return Eigen::Map<const Vector3>(data()); }
  RAYSLAM_HD Map<const SO3<S>> so3() const { return Map<const SO3<S>>(data() + 3); }
  RAYSLAM_HD Eigen::Map<const Eigen::Quaternion<S>> quaternion() const { return so3().quaternion(); }
  RAYSLAM_HD Eigen::Map<const Eigen::Matrix<S, 7, 1>> params() const {
    return Eigen::Map<const Eigen::Matrix<S, 7, 1>>(data());
  }
  RAYSLAM_HD Matrix3 rotation_matrix() const { return so3().matrix(); }
  RAYSLAM_HD Matrix4 matrix() const {
    Matrix4 m = Matrix4::Identity();
    m.template topLeftCorner<3, 3>() = rotation_matrix();
    m.template topRightCorner<3, 1>() = translation();
    return m;
  }

  /// Log with J_xi_this = J_l⁻¹(ξ).
  RAYSLAM_HD Tangent log(Jacobian* J_xi_this = nullptr) const {
    const Vector3 w = so3().log();
    const S t2 = w.squaredNorm();
    const auto ik = details::w_inv_coeffs(details::w_coeffs<false>(S(0), t2), t2);
    Tangent xi;
    xi.template head<3>() = details::poly3_apply(ik.alpha, ik.beta, ik.gamma, w, Vector3(translation()));
    xi.template tail<3>() = w;
    if (J_xi_this) *J_xi_this = SE3<S>::left_jacobian_inverse(xi);
    return xi;
  }

  /// (R, t)⁻¹ = (Rᵀ, −Rᵀt), J_inv_this = −Adj(T⁻¹).
  RAYSLAM_HD SE3<S> inverse(Jacobian* J_inv_this = nullptr) const {
    const SO3<S> ri = so3().inverse();
    const SE3<S> out(ri, -ri.act(translation()));
    if (J_inv_this) *J_inv_this = -out.Adj();
    return out;
  }

  /// a·b = (R_a R_b, R_a t_b + t_a), J_ab_a = I, J_ab_b = Adj(a).
  template <class OD>
  RAYSLAM_HD SE3<S> compose(const SE3Base<OD, S>& b, Jacobian* J_ab_a = nullptr, Jacobian* J_ab_b = nullptr) const {
    if (J_ab_a) J_ab_a->setIdentity();
    if (J_ab_b) *J_ab_b = Adj();
    return SE3<S>(so3() * b.so3(), so3().act(b.translation()) + translation());
  }

  /// T·p = R·p + t with J_out_this = [I | −(T·p)^] and J_out_p = R.
  RAYSLAM_HD Point act(const Point& p, ActJacobian* J_out_this = nullptr, Matrix3* J_out_p = nullptr) const {
    const Point out = so3().act(p) + translation();
    if (J_out_this) {
      J_out_this->template leftCols<3>().setIdentity();
      J_out_this->template rightCols<3>() = -details::hat3(out);
    }
    if (J_out_p) *J_out_p = rotation_matrix();
    return out;
  }

  /// Adj(T) = [[R, t^R], [0, R]]: T·Exp(ξ)·T⁻¹ = Exp(Adj·ξ).
  RAYSLAM_HD Jacobian Adj() const {
    const Matrix3 R = rotation_matrix();
    Jacobian a;
    a.template topLeftCorner<3, 3>() = R;
    a.template topRightCorner<3, 3>() = details::hat3(Vector3(translation())) * R;
    a.template bottomLeftCorner<3, 3>().setZero();
    a.template bottomRightCorner<3, 3>() = R;
    return a;
  }

  template <class OD>
  RAYSLAM_HD SE3<S> operator*(const SE3Base<OD, S>& b) const { return compose(b); }
  RAYSLAM_HD Point operator*(const Point& p) const { return act(p); }

  template <class T>
  RAYSLAM_HD SE3<T> cast() const {
    SE3<T> r;
    for (int i = 0; i < 7; ++i) r.data()[i] = T(data()[i]);
    return r;
  }

  /// Renormalises the quaternion in place; false (NaN left) when it cannot be normalised.
  RAYSLAM_HD bool normalize() { return Map<SO3<S>>(derived().data() + 3).normalize(); }

  template <class OD>
  RAYSLAM_HD Derived& operator=(const SE3Base<OD, S>& o) {
    for (int i = 0; i < 7; ++i) derived().data()[i] = o.data()[i];
    return derived();
  }

 private:
  RAYSLAM_HD const Derived& derived() const { return static_cast<const Derived&>(*this); }
  RAYSLAM_HD Derived& derived() { return static_cast<Derived&>(*this); }
};

template <class S>
class SE3 : public SE3Base<SE3<S>, S> {
  using Base = SE3Base<SE3<S>, S>;

 public:
  using typename Base::ActJacobian;
  using typename Base::Jacobian;
  using typename Base::Matrix3;
  using typename Base::Matrix4;
  using typename Base::Point;
  using typename Base::Tangent;
  using typename Base::Vector3;
  using Base::operator=;

  RAYSLAM_HD SE3() { p_ << S(0), S(0), S(0), S(0), S(0), S(0), S(1); }
  template <class OD>
  RAYSLAM_HD SE3(const SO3Base<OD, S>& r, const Vector3& t) {
    p_.template head<3>() = t;
    for (int i = 0; i < 4; ++i) p_[3 + i] = r.data()[i];
  }
  /// From a quaternion (normalised here) and a translation.
  RAYSLAM_HD SE3(const Eigen::Quaternion<S>& q, const Vector3& t) : SE3(SO3<S>(q), t) {}
  template <class OD>
  RAYSLAM_HD SE3(const SE3Base<OD, S>& o) {
    for (int i = 0; i < 7; ++i) p_[i] = o.data()[i];
  }
  RAYSLAM_HD SE3(const SE3& o) = default;
  RAYSLAM_HD SE3& operator=(const SE3& o) = default;

  RAYSLAM_HD const S* data() const { return p_.data(); }
  RAYSLAM_HD S* data() { return p_.data(); }

  RAYSLAM_HD static SE3 identity() { return SE3(); }

  /// Exp(ξ) with J_out_xi = J_l(ξ).
  RAYSLAM_HD static SE3 exp(const Tangent& xi, Jacobian* J_out_xi = nullptr) {
    const Vector3 tau = xi.template head<3>(), w = xi.template tail<3>();
    const auto k = details::w_coeffs<false>(S(0), w.squaredNorm());
    if (J_out_xi) *J_out_xi = left_jacobian(xi);
    return SE3(SO3<S>::exp(w), details::poly3_apply(S(1), k.b, k.c, w, tau));
  }

  /// 4×4 generator [[ω^, τ], [0, 0]].
  RAYSLAM_HD static Matrix4 hat(const Tangent& xi) {
    Matrix4 m = Matrix4::Zero();
    m.template topLeftCorner<3, 3>() = details::hat3(Vector3(xi.template tail<3>()));
    m.template topRightCorner<3, 1>() = xi.template head<3>();
    return m;
  }
  RAYSLAM_HD static Tangent vee(const Matrix4& m) {
    Tangent xi;
    xi.template head<3>() = m.template topRightCorner<3, 1>();
    xi.template tail<3>() = details::vee3(Matrix3(m.template topLeftCorner<3, 3>()));
    return xi;
  }
  /// Small adjoint ad(ξ) = [[ω^, τ^], [0, ω^]]: [ξ₁, ξ₂] = ad(ξ₁)·ξ₂.
  RAYSLAM_HD static Jacobian ad(const Tangent& xi) {
    Jacobian a;
    const Matrix3 W = details::hat3(Vector3(xi.template tail<3>()));
    a.template topLeftCorner<3, 3>() = W;
    a.template topRightCorner<3, 3>() = details::hat3(Vector3(xi.template head<3>()));
    a.template bottomLeftCorner<3, 3>().setZero();
    a.template bottomRightCorner<3, 3>() = W;
    return a;
  }

  /// J_l(ξ) = [[V, Q], [0, V]], Q = ∂(V(ω)τ)/∂ω + (Vτ)^·V (exact closed form).
  RAYSLAM_HD static Jacobian left_jacobian(const Tangent& xi) {
    const Vector3 tau = xi.template head<3>(), w = xi.template tail<3>();
    const auto k = details::w_coeffs(S(0), w.squaredNorm());
    const Matrix3 V = details::poly3(S(1), k.b, k.c, w);
    const Vector3 t = V * tau;
    Jacobian J;
    J.template topLeftCorner<3, 3>() = V;
    J.template topRightCorner<3, 3>() = details::d_wtau_d_omega(k, w, tau) + details::hat3(t) * V;
    J.template bottomLeftCorner<3, 3>().setZero();
    J.template bottomRightCorner<3, 3>() = V;
    return J;
  }
  /// J_l⁻¹(ξ) = [[V⁻¹, −V⁻¹QV⁻¹], [0, V⁻¹]].
  RAYSLAM_HD static Jacobian left_jacobian_inverse(const Tangent& xi) {
    const Vector3 tau = xi.template head<3>(), w = xi.template tail<3>();
    const S t2 = w.squaredNorm();
    const auto k = details::w_coeffs(S(0), t2);
    const auto ik = details::w_inv_coeffs(k, t2);
    const Matrix3 V = details::poly3(S(1), k.b, k.c, w);
    const Matrix3 Vi = details::poly3(ik.alpha, ik.beta, ik.gamma, w);
    const Matrix3 Q = details::d_wtau_d_omega(k, w, tau) + details::hat3(Vector3(V * tau)) * V;
    Jacobian J;
    J.template topLeftCorner<3, 3>() = Vi;
    J.template topRightCorner<3, 3>() = -Vi * Q * Vi;
    J.template bottomLeftCorner<3, 3>().setZero();
    J.template bottomRightCorner<3, 3>() = Vi;
    return J;
  }
  RAYSLAM_HD static Jacobian right_jacobian(const Tangent& xi) { return left_jacobian(-xi); }
  RAYSLAM_HD static Jacobian right_jacobian_inverse(const Tangent& xi) { return left_jacobian_inverse(-xi); }

  /// From a 4×4 (or 3×4 top block) matrix; the rotation block is projected onto SO(3). Host only; throws on
  /// non-finite input.
  template <class M>
  static SE3 from_matrix(const Eigen::MatrixBase<M>& m) {
    RAYSLAM_CHECK(m.rows() >= 3 && m.cols() == 4, "SE3::from_matrix: expected a 3x4 or 4x4 matrix, got "
                                                      << m.rows() << "x" << m.cols());
    RAYSLAM_CHECK(m.allFinite(), "SE3::from_matrix: matrix has non-finite entries");
    return SE3(SO3<S>::from_matrix(Matrix3(m.template topLeftCorner<3, 3>())), Vector3(m.template block<3, 1>(0, 3)));
  }

  /// Uniform rotation, translation uniform in [−t_max, t_max]³.
  template <class Rng>
  static SE3 sample_uniform(Rng& rng, double t_max = 1.0) {
    std::uniform_real_distribution<double> u(-t_max, t_max);
    const SO3<S> r = SO3<S>::sample_uniform(rng);
    const double x = u(rng), y = u(rng), z = u(rng);
    return SE3(r, Vector3(S(x), S(y), S(z)));
  }

 private:
  Eigen::Matrix<S, 7, 1> p_;
};

template <class S>
class Map<SE3<S>> : public SE3Base<Map<SE3<S>>, S> {
  using Base = SE3Base<Map<SE3<S>>, S>;

 public:
  using Base::operator=;
  RAYSLAM_HD explicit Map(S* p) : p_(p) {}
  RAYSLAM_HD Map& operator=(const Map& o) {
    for (int i = 0; i < 7; ++i) p_[i] = o.p_[i];
    return *this;
  }
  RAYSLAM_HD const S* data() const { return p_; }
  RAYSLAM_HD S* data() { return p_; }

 private:
  S* p_;
};

template <class S>
class Map<const SE3<S>> : public SE3Base<Map<const SE3<S>>, S> {
 public:
  RAYSLAM_HD explicit Map(const S* p) : p_(p) {}
  RAYSLAM_HD const S* data() const { return p_; }

 private:
  const S* p_;
};

using SE3f = SE3<float>;
using SE3d = SE3<double>;

}  // namespace lie
}  // namespace rayslam
