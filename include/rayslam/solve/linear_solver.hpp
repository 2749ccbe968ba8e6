#pragma once
/// \file linear_solver.hpp
/// Sparse symmetric positive-definite solvers behind one interface, for the upper-triangular H of
/// block_sparse.hpp: CHOLMOD supernodal (the default when CHOLMOD was found), CHOLMOD simplicial, Eigen's
/// SimplicialLDLT (always available) and a dense LLT for small systems. analyze() runs the symbolic factorisation
/// once per sparsity pattern; factorize() reports failure as false (a status for the caller, never a silent zero step).
#include <memory>
#include <string>
#include <utility>

#include <Eigen/Cholesky>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#ifdef RAYSLAM_HAS_CHOLMOD
#include <Eigen/CholmodSupport>
#endif

#include "rayslam/core/error.hpp"
#include "rayslam/solve/openmp_serial.hpp"

namespace rayslam {
namespace solve {

enum class LinearSolverKind { cholmod_supernodal, cholmod_simplicial, eigen_ldlt, dense };

inline LinearSolverKind default_linear_solver() {
#ifdef RAYSLAM_HAS_CHOLMOD
  return LinearSolverKind::cholmod_supernodal;
#else
  return LinearSolverKind::eigen_ldlt;
#endif
}

inline const char* to_string(LinearSolverKind k) {
  switch (k) {
    case LinearSolverKind::cholmod_supernodal: return "cholmod_supernodal";
    case LinearSolverKind::cholmod_simplicial: return "cholmod_simplicial";
    case LinearSolverKind::eigen_ldlt: return "eigen_ldlt";
    case LinearSolverKind::dense: return "dense";
  }
  return "?";
}

class LinearSolver {
 public:
  using Sparse = Eigen::SparseMatrix<double>;
  explicit LinearSolver(LinearSolverKind kind = default_linear_solver()) : kind_(kind) {
#ifndef RAYSLAM_HAS_CHOLMOD
    RAYSLAM_CHECK(kind != LinearSolverKind::cholmod_supernodal && kind != LinearSolverKind::cholmod_simplicial,
                  "LinearSolver: " << to_string(kind) << " needs CHOLMOD, which this build does not have");
#endif
  }
  LinearSolverKind kind() const { return kind_; }

  /// CHOLMOD's own OpenMP regions (per-supernode copies with a thread count fixed at SuiteSparse's build) run serial
  /// by default: they cost 4× on the 2-core box (openmp_serial.hpp). BLAS threading is not touched.
  void set_serial_cholmod(bool serial) { serial_cholmod_ = serial; }

  void analyze(const Sparse& H) {
    switch (kind_) {
#ifdef RAYSLAM_HAS_CHOLMOD
      case LinearSolverKind::cholmod_supernodal:
        sn_ = std::make_unique<Eigen::CholmodSupernodalLLT<Sparse, Eigen::Upper>>();
        amd_only(sn_->cholmod());
        sn_->analyzePattern(H);
        break;
      case LinearSolverKind::cholmod_simplicial:
        sp_ = std::make_unique<Eigen::CholmodSimplicialLLT<Sparse, Eigen::Upper>>();
        amd_only(sp_->cholmod());
        sp_->analyzePattern(H);
        break;
#endif
      case LinearSolverKind::eigen_ldlt:
        ldlt_ = std::make_unique<Eigen::SimplicialLDLT<Sparse, Eigen::Upper>>();
        ldlt_->analyzePattern(H);
        break;
      default:
        break;
    }
    analyzed_ = true;
  }

  /// Numeric factorisation; false when H is not positive definite (or the factorisation failed).
  bool factorize(const Sparse& H) {
    if (!analyzed_) analyze(H);
    switch (kind_) {
#ifdef RAYSLAM_HAS_CHOLMOD
      case LinearSolverKind::cholmod_supernodal: {
        const ScopedOpenMPSerial serial(serial_cholmod_);
        sn_->factorize(H);
        return sn_->info() == Eigen::Success;
      }
      case LinearSolverKind::cholmod_simplicial: {
        const ScopedOpenMPSerial serial(serial_cholmod_);
        sp_->factorize(H);
        return sp_->info() == Eigen::Success;
      }
#endif
      case LinearSolverKind::eigen_ldlt: {
        ldlt_->factorize(H);
        if (ldlt_->info() != Eigen::Success) return false;
        const auto d = ldlt_->vectorD();
        return d.size() == 0 || d.minCoeff() > 0.0;
      }
      case LinearSolverKind::dense: {
#if RAYSLAM_DEVICE_PASS
        return false;  // never runs: a CUDA TU's device pass, where Eigen's dynamic LLT is not device code
#else
        const Eigen::MatrixXd M = Eigen::MatrixXd(H).selfadjointView<Eigen::Upper>();
        dense_.compute(M);
        return dense_.info() == Eigen::Success;
#endif
      }
      default:
        return false;
    }
  }

  /// The same on a system that exposes its upper-triangular H() (block_sparse.hpp): the driver's interface
  /// (problem.hpp).
  template <class System>
  auto analyze(const System& s) -> decltype(s.H(), void()) {
    analyze(s.H());
  }
  template <class System>
  auto factorize(const System& s) -> decltype(s.H(), bool()) {
    return factorize(s.H());
  }
  template <class System>
  auto solve(const System&, const Eigen::VectorXd& b) const -> decltype(std::declval<const System&>().H(),
                                                                         Eigen::VectorXd()) {
    return solve(b);
  }

  Eigen::VectorXd solve(const Eigen::VectorXd& b) const {
    switch (kind_) {
#ifdef RAYSLAM_HAS_CHOLMOD
      case LinearSolverKind::cholmod_supernodal: return sn_->solve(b);
      case LinearSolverKind::cholmod_simplicial: return sp_->solve(b);
#endif
      case LinearSolverKind::eigen_ldlt: return ldlt_->solve(b);
#if !RAYSLAM_DEVICE_PASS
      case LinearSolverKind::dense: return dense_.solve(b);
#endif
      default: return Eigen::VectorXd::Zero(b.size());
    }
  }

 private:
#ifdef RAYSLAM_HAS_CHOLMOD
  /// AMD alone: on pose graphs it gives the cheapest factorisation (sphere2500: 99 ms against 109 ms for CHOLMOD's
  /// default choice and 131 ms with METIS, single-thread OpenBLAS) and the fastest analysis.
  /// Also silences CHOLMOD's own printing (its warnings went to stdout): a failed factorisation is reported by
  /// factorize()'s return value, and stdout belongs to the caller.
  static void amd_only(cholmod_common& c) {
    c.print = 0;
    c.nmethods = 1;
    c.method[0].ordering = CHOLMOD_AMD;
  }
#endif
  LinearSolverKind kind_;
  bool analyzed_ = false;
  bool serial_cholmod_ = true;
#ifdef RAYSLAM_HAS_CHOLMOD
  std::unique_ptr<Eigen::CholmodSupernodalLLT<Sparse, Eigen::Upper>> sn_;
  std::unique_ptr<Eigen::CholmodSimplicialLLT<Sparse, Eigen::Upper>> sp_;
#endif
  std::unique_ptr<Eigen::SimplicialLDLT<Sparse, Eigen::Upper>> ldlt_;
  Eigen::LLT<Eigen::MatrixXd> dense_;
};

}  // namespace solve
}  // namespace rayslam
