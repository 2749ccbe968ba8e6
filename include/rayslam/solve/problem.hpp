#pragma once
/// \file problem.hpp
/// The contracts of the nonlinear least-squares driver (nonlinear_solver.hpp), as compile-time traits.
///
/// A **problem** owns the model of the cost F(x) = ½Σρ(‖r(x)‖²) and knows how to write its Gauss–Newton
/// linearisation into a linear system; it never solves it:
///
///   using State;                                  // the variables, e.g. std::vector<lie::Sim3d>
///   using System;                                 // what linearize() writes: H (or its blocks) and g
///   void structure(System&) const;                // the sparsity pattern and the pinned variables, set once
///   double linearize(const State&, System&);      // clears and fills H = JᵀWJ, g = JᵀWr; returns F
///   double cost(const State&);                    // F alone
///   void retract(State&, const Eigen::VectorXd& δ, const System&) const;  // x ← x ⊞ δ (the group's left update)
///
/// A **linear system** holds H and g over the free variables and offers what the driver needs besides solving:
///
///   int dim() const;  const Eigen::VectorXd& g() const;
///   Eigen::VectorXd damp(double λ);  void undo_damping(const Eigen::VectorXd&);   // Levenberg–Marquardt
///   Eigen::VectorXd diagonal() const;                                             // diag H (dog-leg's scaling)
///   Eigen::VectorXd multiply(const Eigen::VectorXd&) const;                       // H·v (the model decrease)
///   int offset(int variable) const;               // first row of a variable in δ, −1 when pinned (covariances)
///
/// A **linear solver** for that system factorises and solves it, however it likes: CHOLMOD or a dense Cholesky on the
/// whole H (linear_solver.hpp for block_sparse.hpp's system), or a Schur complement that eliminates one variable kind
/// (landmarks) and factorises the reduced system of the other (cameras), back-substituting in solve():
///
///   void analyze(const System&);  bool factorize(const System&);  Eigen::VectorXd solve(const System&, b) const;
#include <type_traits>
#include <utility>
#include <vector>

#include <Eigen/Core>

namespace rayslam {
namespace solve {

namespace detail {
using std::void_t;

template <class S, class = void>
struct is_linear_system : std::false_type {};
template <class S>
struct is_linear_system<
    S, void_t<decltype(int(std::declval<const S&>().dim())),
              decltype(Eigen::VectorXd(std::declval<const S&>().g())),
              decltype(Eigen::VectorXd(std::declval<S&>().damp(1.0))),
              decltype(std::declval<S&>().undo_damping(std::declval<const Eigen::VectorXd&>())),
              decltype(Eigen::VectorXd(std::declval<const S&>().diagonal())),
              decltype(Eigen::VectorXd(std::declval<const S&>().multiply(std::declval<const Eigen::VectorXd&>()))),
              decltype(int(std::declval<const S&>().offset(0)))>> : std::true_type {};

template <class L, class S, class = void>
struct is_linear_solver_for : std::false_type {};
template <class L, class S>
struct is_linear_solver_for<
    L, S, void_t<decltype(std::declval<L&>().analyze(std::declval<const S&>())),
                 decltype(bool(std::declval<L&>().factorize(std::declval<const S&>()))),
                 decltype(Eigen::VectorXd(std::declval<const L&>().solve(std::declval<const S&>(),
                                                                          std::declval<const Eigen::VectorXd&>())))>>
    : std::true_type {};

template <class P, class = void>
struct is_problem : std::false_type {};
template <class P>
struct is_problem<
    P, void_t<typename P::State, typename P::System,
              decltype(std::declval<const P&>().structure(std::declval<typename P::System&>())),
              decltype(double(std::declval<P&>().linearize(std::declval<const typename P::State&>(),
                                                           std::declval<typename P::System&>()))),
              decltype(double(std::declval<P&>().cost(std::declval<const typename P::State&>()))),
              decltype(std::declval<const P&>().retract(std::declval<typename P::State&>(),
                                                        std::declval<const Eigen::VectorXd&>(),
                                                        std::declval<const typename P::System&>()))>>
    : std::true_type {};
}  // namespace detail

/// True when S offers dim, g, damp/undo_damping, multiply and offset (see the top of this file).
template <class S>
struct is_linear_system : detail::is_linear_system<S> {};
/// True when L offers analyze, factorize and solve over S.
template <class L, class S>
struct is_linear_solver_for : detail::is_linear_solver_for<L, S> {};
/// True when P offers State, System, structure, linearize, cost and retract.
template <class P>
struct is_problem : detail::is_problem<P> {};

/// The left update of a vector of group elements: x_i ← Exp(δ_i)·x_i for every free variable i (pinned ones stay).
template <class Group, class System>
void retract_left(std::vector<Group>& x, const Eigen::VectorXd& dx, const System& sys) {
  constexpr int D = Group::DoF;
  for (std::size_t i = 0; i < x.size(); ++i) {
    const int o = sys.offset(int(i));
    if (o >= 0) x[i] = Group::exp(dx.template segment<D>(o)) * x[i];
  }
}

}  // namespace solve
}  // namespace rayslam
