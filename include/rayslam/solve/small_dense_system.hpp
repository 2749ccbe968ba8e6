#pragma once
/// \file small_dense_system.hpp
/// A linear system of N variables held dense, and its Cholesky solver: what the driver (nonlinear_solver.hpp) needs
/// for the small problems of multi-view geometry (a landmark's 3 coordinates, a pose's 6, a similarity's 7), where a
/// sparse matrix would cost more than the solve. The same damping and H·v as block_sparse.hpp's system.
/// N = Eigen::Dynamic holds a size chosen at run time (resize(n) in the problem's structure()), for small problems of
/// varying size such as a visual–inertial alignment over a handful of keyframes.
#include <algorithm>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "rayslam/solve/nonlinear_solver.hpp"

namespace rayslam {
namespace solve {

template <int N>
class SmallDenseSystem {
 public:
  using Matrix = Eigen::Matrix<double, N, N>;
  using Vector = Eigen::Matrix<double, N, 1>;
  static constexpr int size = N;

  SmallDenseSystem() { resize(N == Eigen::Dynamic ? 0 : N); }
  explicit SmallDenseSystem(int n) { resize(n); }

  /// Sets the size (fixed-size systems only to N) and zeroes H and g.
  void resize(int n) {
    RAYSLAM_CHECK(n >= 0 && (N == Eigen::Dynamic || n == N), "SmallDenseSystem: size " << n << " for N = " << N);
    H_ = Matrix::Zero(n, n);
    g_ = Eigen::VectorXd::Zero(n);
  }

  void clear() {
    H_.setZero();
    g_.setZero();
  }
  /// H += JᵀwJ and g += Jᵀw·r for one residual block of R rows.
  template <int R>
  void add(const Eigen::Matrix<double, R, N>& J, const Eigen::Matrix<double, R, 1>& r, double w) {
    const Eigen::Matrix<double, N, R> wJt = w * J.transpose();
    H_.noalias() += wJt.lazyProduct(J);  // coefficient-wise: the fastest form for these small fixed sizes
    g_.noalias() += wJt * r;
  }

  int dim() const { return int(g_.size()); }
  const Eigen::VectorXd& g() const { return g_; }
  const Matrix& H() const { return H_; }
  int offset(int variable) const { return variable == 0 ? 0 : -1; }

  Eigen::VectorXd damp(double lambda, double floor = 1e-6) {
    Eigen::VectorXd old = H_.diagonal();
    for (int k = 0; k < dim(); ++k) H_(k, k) += lambda * std::max(H_(k, k), floor);
    return old;
  }
  void undo_damping(const Eigen::VectorXd& old) { H_.diagonal() = old; }
  Eigen::VectorXd diagonal() const { return H_.diagonal(); }
  Eigen::VectorXd multiply(const Eigen::VectorXd& v) const { return H_ * v; }

 private:
  Matrix H_;
  Eigen::VectorXd g_;
};

/// Cholesky (LDLᵀ) of a SmallDenseSystem; factorize fails on an indefinite or non-finite H.
template <int N>
class SmallDenseCholesky {
 public:
  void analyze(const SmallDenseSystem<N>&) {}
  bool factorize(const SmallDenseSystem<N>& s) {
    if (!s.H().allFinite()) return false;
    ldlt_.compute(s.H());
    return ldlt_.info() == Eigen::Success && ldlt_.isPositive() && (ldlt_.vectorD().array() > 0).all();
  }
  Eigen::VectorXd solve(const SmallDenseSystem<N>&, const Eigen::VectorXd& b) const {
    return ldlt_.solve(Eigen::Matrix<double, N, 1>(b));
  }

 private:
  Eigen::LDLT<Eigen::Matrix<double, N, N>> ldlt_;
};

/// The driver on a small problem (Problem::System = SmallDenseSystem<N>) with its Cholesky: x updated in place.
template <class Problem>
SolveSummary minimize_small(Problem& problem, typename Problem::State& x, const SolverOptions& opt) {
  typename Problem::System sys;
  problem.structure(sys);
  SmallDenseCholesky<Problem::System::size> chol;
  return minimize(problem, x, sys, chol, opt);
}

}  // namespace solve
}  // namespace rayslam
