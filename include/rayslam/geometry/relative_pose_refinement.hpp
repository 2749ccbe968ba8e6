#pragma once
/// \file relative_pose_refinement.hpp
/// The relative pose of two views refined on the Sampson error of its correspondences, a problem for the one driver
/// on SO(3) × S² (five degrees of freedom: the scale of t is free):
///   F(R, t) = ½ Σ_i ρ(r_i²),  r_i = e_i/√g_i,  e_i = f₂ᵀ·[t]×·R·f₁,
///   g_i = ‖P₂·[t]×·R·f₁‖² + ‖P₁·Rᵀ·(f₂ × t)‖²   (P_k = I − f_k·f_kᵀ: the gradient on each bearing's tangent plane),
/// the first-order distance of the correspondence to the epipolar constraint (essential.hpp's sampson_error2). The
/// update is R ← Exp(ω)·R and t ← (t + B_t·β)/‖·‖ with B_t two unit directions orthogonal to t; the Jacobian is
/// exact, g's derivative included:
///   with a = R·f₁, u = t × a, v = f₂ × t, w = Rᵀ·v:
///   ∂e/∂ω = (a × v)ᵀ, ∂e/∂t = (a × f₂)ᵀ; ∂u/∂ω = −[t]×[a]×, ∂u/∂t = −[a]×; ∂w/∂ω = Rᵀ[v]×, ∂w/∂t = Rᵀ[f₂]×;
///   ∂g = 2(P₂u)ᵀ∂u + 2(P₁w)ᵀ∂w;  ∂r = ∂e/√g − e·∂g/(2g^{3/2}).
#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Core>

#include "rayslam/geometry/triangulation.hpp"
#include "rayslam/lie/details.hpp"
#include "rayslam/lie/so3.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/solve/nonlinear_solver.hpp"
#include "rayslam/solve/small_dense_system.hpp"

namespace rayslam {
namespace geometry {

struct RelativePoseState {
  lie::SO3d R;
  Eigen::Vector3d t = Eigen::Vector3d::UnitZ();  ///< unit
};

namespace detail {
/// Two unit directions orthogonal to the unit t (triangulation.hpp's tangent basis), a fixed function of t.
inline Eigen::Matrix<double, 3, 2> sphere_basis(const Eigen::Vector3d& t) {
  Eigen::Vector3d u, w;
  tangent_basis(t, &u, &w);
  Eigen::Matrix<double, 3, 2> B;
  B << u, w;
  return B;
}
}  // namespace detail

/// r_i and, optionally, ∂r_i/∂(ω, β) of one correspondence; false where the Sampson error is undefined (g = 0).
inline bool sampson_residual(const RelativePoseState& x, const Eigen::Vector3d& f1, const Eigen::Vector3d& f2, double* r,
                             Eigen::Matrix<double, 1, 5>* J) {
  using lie::details::hat3;
  const Eigen::Matrix3d R = x.R.matrix();
  const Eigen::Vector3d a = R * f1, u = x.t.cross(a), v = f2.cross(x.t), w = R.transpose() * v;
  const Eigen::Vector3d p2u = u - f2 * f2.dot(u), p1w = w - f1 * f1.dot(w);
  const double e = f2.dot(u), g = p2u.squaredNorm() + p1w.squaredNorm();
  if (!(g > 0) || !std::isfinite(g)) return false;
  const double sg = std::sqrt(g);
  *r = e / sg;
  if (J) {
    const Eigen::Matrix<double, 3, 2> B = detail::sphere_basis(x.t);
    Eigen::Matrix<double, 1, 3> de_w = a.cross(v).transpose(), de_t = a.cross(f2).transpose();
    const Eigen::Matrix3d du_w = -hat3(x.t) * hat3(a), du_t = -hat3(a);
    const Eigen::Matrix3d dw_w = R.transpose() * hat3(v), dw_t = R.transpose() * hat3(f2);
    const Eigen::Matrix<double, 1, 3> dg_w = 2 * p2u.transpose() * du_w + 2 * p1w.transpose() * dw_w;
    const Eigen::Matrix<double, 1, 3> dg_t = 2 * p2u.transpose() * du_t + 2 * p1w.transpose() * dw_t;
    const double k = e / (2 * g * sg);
    J->leftCols<3>() = de_w / sg - k * dg_w;
    J->rightCols<2>() = (de_t / sg - k * dg_t) * B;
  }
  return std::isfinite(*r);
}

template <class Loss>
class RelativePoseRefinementProblem {
 public:
  using State = RelativePoseState;
  using System = solve::SmallDenseSystem<5>;

  RelativePoseRefinementProblem(const Eigen::Vector3d* f1, const Eigen::Vector3d* f2, const int* idx, int n,
                                const Loss& loss)
      : f1_(f1), f2_(f2), idx_(idx), n_(n), loss_(loss) {}

  void structure(System& s) const { s.clear(); }
  double linearize(const State& x, System& s) { return evaluate(x, &s); }
  double cost(const State& x) { return evaluate(x, nullptr); }
  void retract(State& x, const Eigen::VectorXd& d, const System&) const {
    const Eigen::Matrix<double, 3, 2> B = detail::sphere_basis(x.t);
    x.R = lie::SO3d::exp(d.head<3>()) * x.R;
    x.t = (x.t + B * d.tail<2>()).normalized();
  }

 private:
  double evaluate(const State& x, System* s) const {
    if (s) s->clear();
    double F = 0, r = 0;
    Eigen::Matrix<double, 1, 5> J;
    for (int k = 0; k < n_; ++k) {
      const int i = idx_ ? idx_[k] : k;
      if (!sampson_residual(x, f1_[i], f2_[i], &r, s ? &J : nullptr)) return std::numeric_limits<double>::infinity();
      const auto l = loss_(r * r);
      F += 0.5 * l.rho;
      if (s) s->add<1>(J, Eigen::Matrix<double, 1, 1>(r), l.d1);
    }
    return F;
  }

  const Eigen::Vector3d* f1_;
  const Eigen::Vector3d* f2_;
  const int* idx_;
  int n_;
  Loss loss_;
};

struct RefinedRelativePose {
  RelativePoseState x;
  Status status = Status::invalid_input;
  solve::SolveSummary summary;
};

/// Refines (R, t) on correspondences idx[0..n) of the unit bearings f1, f2 (idx null: the first n).
template <class Loss = robust::NoLoss<double>>
RefinedRelativePose refine_relative_pose(const Eigen::Vector3d* f1, const Eigen::Vector3d* f2, const int* idx, int n,
                                         const RelativePoseState& x0, const Loss& loss = Loss(),
                                         solve::SolverOptions opt = {}) {
  RefinedRelativePose out;
  out.x = x0;
  if (n < 5) {
    out.status = Status::too_few_matches;
    return out;
  }
  if (!x0.t.allFinite() || !(x0.t.norm() > 0)) return out;
  out.x.t.normalize();
  if (opt.absolute_cost == 0) opt.absolute_cost = 1e-24 * n;  // exact data: residuals of about 1e-12
  RelativePoseRefinementProblem<Loss> problem(f1, f2, idx, n, loss);
  out.summary = solve::minimize_small(problem, out.x, opt);
  out.status = out.summary.status;
  return out;
}

}  // namespace geometry
}  // namespace rayslam
