#pragma once
/// Generic property suite for SO3, SE3 and Sim3 in float and double: group axioms, exp/log round trips, the
/// adjoint identity, hat/vee, the matrix exponential, the Lie bracket, and every tangent-space Jacobian against
/// central differences (double) or against the double-precision analytic Jacobian (float). Each property runs over
/// the angle / scale regimes where closed forms usually break: θ = 0, θ < 1e-8, θ at the series/closed-form switch,
/// θ within 1e-6 of π, σ → 0 and |σ| ≥ 8.
#include <cmath>
#include <string>
#include <type_traits>

#include <Eigen/Core>
#include <unsupported/Eigen/MatrixFunctions>

#include "rayslam/lie.hpp"
#include "support/property.hpp"

namespace rayslam_test {

using rayslam::lie::SE3;
using rayslam::lie::Sim3;
using rayslam::lie::SO3;

enum class Regime { generic, zero_angle, small_angle, branch_angle, near_pi, small_sigma, large_sigma };

inline const char* regime_name(Regime r) {
  switch (r) {
    case Regime::generic: return "generic";
    case Regime::zero_angle: return "theta=0";
    case Regime::small_angle: return "theta<1e-8";
    case Regime::branch_angle: return "theta~0.5";
    case Regime::near_pi: return "pi-theta<1e-6";
    case Regime::small_sigma: return "sigma->0";
    case Regime::large_sigma: return "|sigma|>=8";
  }
  return "?";
}

constexpr double kPi = 3.141592653589793238462643383279502884;

/// How a group's tangent is laid out: [ω], [τ, ω] or [τ, ω, σ].
template <class G>
struct Layout;
template <class S>
struct Layout<SO3<S>> {
  static constexpr bool has_translation = false, has_scale = false;
  static typename SO3<S>::Tangent make(const Eigen::Vector3d&, const Eigen::Vector3d& w, double) {
    return w.cast<S>();
  }
};
template <class S>
struct Layout<SE3<S>> {
  static constexpr bool has_translation = true, has_scale = false;
  static typename SE3<S>::Tangent make(const Eigen::Vector3d& t, const Eigen::Vector3d& w, double) {
    typename SE3<S>::Tangent x;
    x << t.cast<S>(), w.cast<S>();
    return x;
  }
};
template <class S>
struct Layout<Sim3<S>> {
  static constexpr bool has_translation = true, has_scale = true;
  static typename Sim3<S>::Tangent make(const Eigen::Vector3d& t, const Eigen::Vector3d& w, double s) {
    typename Sim3<S>::Tangent x;
    x << t.cast<S>(), w.cast<S>(), S(s);
    return x;
  }
};

/// A tangent of the double-precision group G in the given regime.
template <class G, class Rng>
typename G::Tangent sample_tangent(Rng& rng, Regime r) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Eigen::Vector3d axis(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5);
  axis /= axis.norm();
  double theta = u(rng) * (kPi - 0.05);
  if (r == Regime::zero_angle) theta = 0.0;
  if (r == Regime::small_angle) theta = u(rng) * 1e-8;
  if (r == Regime::branch_angle) theta = 0.5 + (u(rng) - 0.5) * 2e-3;
  if (r == Regime::near_pi) theta = kPi - (0.1 + 0.9 * u(rng)) * 1e-6;
  double sigma = 2.0 * u(rng) - 1.0;
  if (r == Regime::small_sigma) {
    const int pick = static_cast<int>(u(rng) * 4.0);
    sigma = pick == 0 ? 0.0 : (pick == 1 ? 1e-14 : (u(rng) - 0.5) * 2e-10);
  }
  if (r == Regime::large_sigma) sigma = (u(rng) < 0.5 ? -1.0 : 1.0) * (8.0 + 2.0 * u(rng));
  const Eigen::Vector3d tau(4.0 * u(rng) - 2.0, 4.0 * u(rng) - 2.0, 4.0 * u(rng) - 2.0);
  return Layout<G>::make(tau, theta * axis, sigma);
}

template <class G>
std::vector<Regime> regimes_for() {
  std::vector<Regime> r = {Regime::generic, Regime::zero_angle, Regime::small_angle, Regime::branch_angle,
                           Regime::near_pi};
  if (Layout<G>::has_scale) {
    r.push_back(Regime::small_sigma);
    r.push_back(Regime::large_sigma);
  }
  return r;
}

template <class A, class B>
double rel_diff(const Eigen::MatrixBase<A>& a, const Eigen::MatrixBase<B>& b) {
  return (a.template cast<double>() - b.template cast<double>()).norm() /
         std::max(1.0, b.template cast<double>().norm());
}

/// Homogeneous action through matrix(): the independent reference for act().
template <class G>
typename G::Point act_by_matrix(const G& X, const typename G::Point& p) {
  const auto M = X.matrix();
  if constexpr (std::decay_t<decltype(M)>::RowsAtCompileTime == 3) {
    return M * p;
  } else {
    return M.template topLeftCorner<3, 3>() * p + M.template topRightCorner<3, 1>();
  }
}

// ---- central differences (double) ----

/// f: group → group, left perturbations on both sides.
template <class G, class F>
auto numjac_g2g(F f, const G& X, double h) {
  using G2 = decltype(f(X));
  const G2 Yi = f(X).inverse();
  Eigen::Matrix<double, G2::DoF, G::DoF> J;
  for (int i = 0; i < G::DoF; ++i) {
    typename G::Tangent d = G::Tangent::Zero();
    d[i] = h;
    J.col(i) = ((f(G::exp(d) * X) * Yi).log() - (f(G::exp(-d) * X) * Yi).log()) / (2 * h);
  }
  return J;
}

/// f: group → vector.
template <class G, class F>
auto numjac_g2v(F f, const G& X, double h) {
  using V = decltype(f(X));
  Eigen::Matrix<double, V::RowsAtCompileTime, G::DoF> J;
  for (int i = 0; i < G::DoF; ++i) {
    typename G::Tangent d = G::Tangent::Zero();
    d[i] = h;
    J.col(i) = (f(G::exp(d) * X) - f(G::exp(-d) * X)) / (2 * h);
  }
  return J;
}

/// f: tangent → group; `right` selects the right-perturbation output Log(f(ξ)⁻¹·f(ξ+δ)).
template <class G, class F>
typename G::Jacobian numjac_t2g(F f, const typename G::Tangent& xi, double h, bool right = false) {
  const G Yi = f(xi).inverse();
  typename G::Jacobian J;
  for (int i = 0; i < G::DoF; ++i) {
    typename G::Tangent d = G::Tangent::Zero();
    d[i] = h;
    if (right) {
      J.col(i) = ((Yi * f(xi + d)).log() - (Yi * f(xi - d)).log()) / (2 * h);
    } else {
      J.col(i) = ((f(xi + d) * Yi).log() - (f(xi - d) * Yi).log()) / (2 * h);
    }
  }
  return J;
}

template <class F>
Eigen::Matrix3d numjac_v2v(F f, const Eigen::Vector3d& p, double h) {
  Eigen::Matrix3d J;
  for (int i = 0; i < 3; ++i) {
    Eigen::Vector3d d = Eigen::Vector3d::Zero();
    d[i] = h;
    J.col(i) = (f(p + d) - f(p - d)) / (2 * h);
  }
  return J;
}

template <class S>
constexpr double tol(double for_double, double for_float) {
  return std::is_same<S, float>::value ? for_float : for_double;
}

/// The whole suite for group GS (scalar S). Jacobians are checked against central differences in double and
/// against the double analytic Jacobian in float.
template <class GS>
void run_group_properties(const std::string& group_name, int trials = 1000) {
  using S = typename GS::Scalar;
  using GD = decltype(GS().template cast<double>());
  using TS = typename GS::Tangent;
  using TD = typename GD::Tangent;
  constexpr bool is_double = std::is_same<S, double>::value;

  for (const Regime reg : regimes_for<GD>()) {
    const std::string pfx = group_name + "/" + regime_name(reg) + "/";
    // Samples are drawn in double and rounded to S once; references are computed on the rounded values.
    auto draw = [&](auto& rng, TS& xs, TD& xd) {
      xd = sample_tangent<GD>(rng, reg);
      xs = xd.template cast<S>();
      xd = xs.template cast<double>();
    };
    auto draw_group = [&](auto& rng, GS& Xs, GD& Xd) {
      TS xs;
      TD xd;
      draw(rng, xs, xd);
      Xs = GS::exp(xs);
      Xd = Xs.template cast<double>();
    };
    // The second factor of a product. With |σ| ≥ 8 on both factors the product spans scales of 1e8, beyond what a
    // double central difference resolves; products only involve Adj (no σ branches), so one large factor suffices.
    auto draw_second = [&](auto& rng, GS& Xs, GD& Xd) {
      const TD xd = sample_tangent<GD>(rng, reg == Regime::large_sigma ? Regime::generic : reg);
      Xs = GS::exp(xd.template cast<S>());
      Xd = Xs.template cast<double>();
    };
    // Rounding-error scale of a product of matrices: ε·‖A‖·‖B‖ (backward-stable bound), so errors are divided by it.
    auto mnorm = [](const auto& X) { return X.matrix().template cast<double>().norm(); };
    auto draw_point = [](auto& rng) {
      std::uniform_real_distribution<double> u(-3.0, 3.0);
      return Eigen::Vector3d(u(rng), u(rng), u(rng));
    };

    check_property(pfx + "axioms", trials, [&](auto& rng, int) {
      GS A, B, C;
      GD ad, bd, cd;
      draw_group(rng, A, ad);
      draw_second(rng, B, bd);
      draw_second(rng, C, cd);
      const double assoc = rel_diff(((A * B) * C).matrix(), (A * (B * C)).matrix()) /
                           std::max(1.0, mnorm(A) * mnorm(B) * mnorm(C) / mnorm(A * B * C));
      const double ident = rel_diff((A * GS::identity()).matrix(), A.matrix()) +
                           rel_diff((GS::identity() * A).matrix(), A.matrix());
      const double kinv = mnorm(A) * mnorm(A.inverse());
      const double inv = (rel_diff((A * A.inverse()).matrix(), GS::identity().matrix()) +
                          rel_diff((A.inverse() * A).matrix(), GS::identity().matrix())) / kinv;
      return Trial{assoc + ident + inv, tol<S>(1e-11, 2e-5), "associativity + identity + inverse"};
    });

    check_property(pfx + "log(exp(xi))=xi", trials, [&](auto& rng, int) {
      TS xs;
      TD xd;
      draw(rng, xs, xd);
      const TS back = GS::exp(xs).log();
      // Near π a float rounding of θ can cross π (then log returns the antipodal ω); compare groups there.
      const double e = rel_diff(back, xs);
      const double eg = rel_diff(GS::exp(back).matrix(), GS::exp(xs).matrix());
      return Trial{reg == Regime::near_pi && !is_double ? eg : e, tol<S>(1e-10, 5e-5), "round trip"};
    });

    check_property(pfx + "exp(log(X))=X", trials, [&](auto& rng, int) {
      GS X;
      GD Xd;
      draw_group(rng, X, Xd);
      return Trial{rel_diff(GS::exp(X.log()).matrix(), X.matrix()), tol<S>(1e-11, 5e-5), "round trip"};
    });

    check_property(pfx + "Exp(Adj xi)=X Exp(xi) X^-1", trials, [&](auto& rng, int) {
      GS X;
      GD Xd;
      draw_group(rng, X, Xd);
      TS xs;
      TD xd;
      draw(rng, xs, xd);
      const TS ax = X.Adj() * xs;
      return Trial{rel_diff(GS::exp(ax).matrix(), (X * GS::exp(xs) * X.inverse()).matrix()), tol<S>(1e-10, 1e-4),
                   "adjoint"};
    });

    check_property(pfx + "act=matrix, (AB)p=A(Bp)", trials, [&](auto& rng, int) {
      GS A, B;
      GD ad, bd;
      draw_group(rng, A, ad);
      draw_second(rng, B, bd);
      const typename GS::Point p = draw_point(rng).template cast<S>();
      const double e1 = rel_diff(A.act(p), act_by_matrix(A, p));
      const double e2 = rel_diff((A * B).act(p), A.act(B.act(p)));
      return Trial{e1 + e2, tol<S>(1e-11, 2e-5), "act"};
    });

    check_property(pfx + "hat/vee, bracket", trials, [&](auto& rng, int) {
      TS a, b;
      TD ad, bd;
      draw(rng, a, ad);
      draw(rng, b, bd);
      const auto Ha = GS::hat(a), Hb = GS::hat(b);
      const double e1 = rel_diff(GS::vee(Ha), a);
      const double e2 = rel_diff(GS::ad(a) * b, GS::vee(Ha * Hb - Hb * Ha));
      return Trial{e1 + e2, tol<S>(1e-12, 1e-5), "vee(hat) and ad"};
    });

    if constexpr (is_double) {
      check_property(pfx + "exp = matrix exponential", trials, [&](auto& rng, int) {
        TS xs;
        TD xd;
        draw(rng, xs, xd);
        const auto M = GS::hat(xs);
        const decltype(M) E = M.exp();
        return Trial{rel_diff(GS::exp(xs).matrix(), E), 1e-10, "Eigen MatrixFunctions exp"};
      });

      // Step: 1e-6, except where a perturbation must not carry θ across π (there θ ≤ π − 1e-7).
      // With |σ| ≥ 8 (scales up to e^10) rounding dominates small steps (its error ∝ ε·‖X‖‖X⁻¹‖/h); there a 1e-4
      // step keeps the truncation error (∝ h²) below 1e-8.
      const double h = reg == Regime::near_pi ? 1e-8 : (reg == Regime::large_sigma ? 1e-4 : 1e-6);
      const double jtol = 1e-6;

      check_property(pfx + "J compose", trials, [&](auto& rng, int) {
        GD A, B;
        draw_group(rng, A, A);
        draw_second(rng, B, B);
        typename GD::Jacobian Ja, Jb;
        A.compose(B, &Ja, &Jb);
        const double ea = rel_diff(Ja, numjac_g2g([&](const GD& x) { return x * B; }, A, h));
        const double eb = rel_diff(Jb, numjac_g2g([&](const GD& x) { return A * x; }, B, h));
        return Trial{std::max(ea, eb), jtol, "J_ab_a, J_ab_b"};
      });
      check_property(pfx + "J inverse", trials, [&](auto& rng, int) {
        GD A;
        draw_group(rng, A, A);
        typename GD::Jacobian J;
        A.inverse(&J);
        return Trial{rel_diff(J, numjac_g2g([](const GD& x) { return x.inverse(); }, A, h)), jtol, "J_inv_this"};
      });
      check_property(pfx + "J act", trials, [&](auto& rng, int) {
        GD A;
        draw_group(rng, A, A);
        const Eigen::Vector3d p = draw_point(rng);
        typename GD::ActJacobian Jx;
        Eigen::Matrix3d Jp;
        A.act(p, &Jx, &Jp);
        const double ex = rel_diff(Jx, numjac_g2v([&](const GD& x) { return x.act(p); }, A, h));
        const double ep = rel_diff(Jp, numjac_v2v([&](const Eigen::Vector3d& q) { return A.act(q); }, p, 1e-6));
        return Trial{std::max(ex, ep), jtol, "J_out_this, J_out_p"};
      });
      check_property(pfx + "J exp = left Jacobian", trials, [&](auto& rng, int) {
        TD x;
        draw(rng, x, x);
        typename GD::Jacobian J;
        GD::exp(x, &J);
        const double e1 = rel_diff(J, numjac_t2g<GD>([](const TD& v) { return GD::exp(v); }, x, h));
        const double e2 = rel_diff(GD::left_jacobian(x), J);
        return Trial{std::max(e1, e2), jtol, "J_out_xi"};
      });
      check_property(pfx + "right Jacobian", trials, [&](auto& rng, int) {
        TD x;
        draw(rng, x, x);
        const auto Jr = GD::right_jacobian(x);
        return Trial{rel_diff(Jr, numjac_t2g<GD>([](const TD& v) { return GD::exp(v); }, x, h, true)), jtol,
                     "Exp(xi+d) = Exp(xi) Exp(Jr d)"};
      });
      check_property(pfx + "J log = left Jacobian inverse", trials, [&](auto& rng, int) {
        GD A;
        draw_group(rng, A, A);
        typename GD::Jacobian J;
        const TD x = A.log(&J);
        const double e1 = rel_diff(J, numjac_g2v([](const GD& v) { return v.log(); }, A, h));
        const double e2 = rel_diff(GD::left_jacobian_inverse(x) * GD::left_jacobian(x), GD::Jacobian::Identity());
        const double e3 = rel_diff(GD::right_jacobian_inverse(x) * GD::right_jacobian(x), GD::Jacobian::Identity());
        return Trial{std::max(e1, std::max(e2, e3)), jtol, "J_xi_this, Jl^-1 Jl = I, Jr^-1 Jr = I"};
      });
      check_property(pfx + "right-perturbation conversion", trials, [&](auto& rng, int) {
        GD A, B;
        draw_group(rng, A, A);
        draw_second(rng, B, B);
        typename GD::Jacobian Ja, Jb;
        const GD AB = A.compose(B, &Ja, &Jb);
        // Under right perturbations: J^R_ab_a = Adj(B⁻¹), J^R_ab_b = I.
        const double ea = rel_diff(rayslam::lie::right_from_left_jacobian(AB, A, Ja), B.inverse().Adj());
        const double eb = rel_diff(rayslam::lie::right_from_left_jacobian(AB, B, Jb), GD::Jacobian::Identity());
        const double ec = rel_diff(rayslam::lie::left_from_right_jacobian(AB, A, B.inverse().Adj()), Ja);
        return Trial{ea + eb + ec, 1e-9, "right_from_left_jacobian"};
      });
    } else {
      // float: the analytic Jacobians against the double ones at the same (rounded) input.
      check_property(pfx + "float Jacobians = double Jacobians", trials, [&](auto& rng, int) {
        TS xs;
        TD xd;
        draw(rng, xs, xd);
        GS A;
        GD Ad;
        draw_group(rng, A, Ad);
        const Eigen::Vector3d p = draw_point(rng).template cast<float>().template cast<double>();
        double e = 0.0;
        e = std::max(e, rel_diff(GS::left_jacobian(xs), GD::left_jacobian(xd)));
        e = std::max(e, rel_diff(GS::right_jacobian(xs), GD::right_jacobian(xd)));
        if (reg != Regime::near_pi) {  // float θ may round across π, where the inverse has no limit to agree on
          e = std::max(e, rel_diff(GS::left_jacobian_inverse(xs), GD::left_jacobian_inverse(xd)));
        }
        typename GS::ActJacobian Jxs;
        typename GD::ActJacobian Jxd;
        A.act(p.cast<S>(), &Jxs);
        Ad.act(p, &Jxd);
        e = std::max(e, rel_diff(Jxs, Jxd));
        e = std::max(e, rel_diff(A.Adj(), Ad.Adj()));
        return Trial{e, 1e-4, "Jl, Jr, Jl^-1, J_act, Adj"};
      });
    }
  }
}

}  // namespace rayslam_test
