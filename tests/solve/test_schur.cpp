// The Schur-complement system and solver (schur_system.hpp, schur_solver.hpp) against the full normal equations on
// random two-kind problems: random cameras, points, links, camera couplings and pinned variables (1000 seeded
// trials per property), every linear solver for the reduced camera system, with and without damping.
#include <doctest/doctest.h>

#include <algorithm>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "rayslam/solve/problem.hpp"
#include "rayslam/solve/schur_pcg_solver.hpp"
#include "rayslam/solve/schur_solver.hpp"
#include "support/property.hpp"
#include "support/random_schur_problem.hpp"

using namespace rayslam;
using namespace rayslam::solve;
using rayslam_test::check_property;
using rayslam_test::Trial;

namespace {

constexpr int Dc = 6;
using rayslam_test::make_problem;
using RandomProblem = rayslam_test::RandomSchurProblem<Dc>;
static_assert(solve::detail::is_linear_system<SchurSystem<Dc>>::value, "SchurSystem is a linear system for the driver");
static_assert(solve::detail::is_linear_solver_for<SchurSolver<Dc>, SchurSystem<Dc>>::value,
              "SchurSolver solves a SchurSystem for the driver");

std::vector<LinearSolverKind> kinds() {
  std::vector<LinearSolverKind> k = {LinearSolverKind::eigen_ldlt, LinearSolverKind::dense};
#ifdef RAYSLAM_HAS_CHOLMOD
  k.push_back(LinearSolverKind::cholmod_supernodal);
  k.push_back(LinearSolverKind::cholmod_simplicial);
#endif
  return k;
}

}  // namespace

TEST_CASE("Schur system: H times v and the gradient equal the dense normal equations") {
  check_property("schur multiply", 1000, [](std::mt19937_64& rng, int) {
    RandomProblem rp = make_problem(rng);
    const int n = rp.sys.dim();
    if (n == 0) return Trial{0, 0, "nothing free"};
    const Eigen::VectorXd v = Eigen::VectorXd::Random(n);
    const double e = (rp.sys.multiply(v) - rp.H * v).norm() / std::max(1.0, (rp.H * v).norm()) +
                     (rp.sys.g() - rp.g).norm() / std::max(1.0, rp.g.norm());
    return Trial{e, 1e-12, "dim " + std::to_string(n)};
  });
}

TEST_CASE("Schur solver: the step equals the full normal equations' for every reduced-system solver, damped or not") {
  for (LinearSolverKind kind : kinds()) {
    check_property(std::string("schur solve ") + to_string(kind), 1000, [&](std::mt19937_64& rng, int trial) {
      RandomProblem rp = make_problem(rng);
      const int n = rp.sys.dim();
      if (n == 0) return Trial{0, 0, "nothing free"};
      const Eigen::MatrixXd H = rayslam_test::damp_on_odd_trials(rp, trial);
      SchurSolver<Dc> solver(kind);
      solver.analyze(rp.sys);
      if (!solver.factorize(rp.sys)) return Trial{1e9, 0, "factorize failed"};
      const Eigen::VectorXd b = -rp.g;
      const Eigen::VectorXd x = solver.solve(rp.sys, b), x_ref = H.ldlt().solve(b);
      const double e = (x - x_ref).norm() / std::max(1e-300, x_ref.norm());
      return Trial{e, 1e-9, "dim " + std::to_string(n)};
    });
  }
}

TEST_CASE("Schur PCG: the implicit-Schur conjugate-gradient step equals the full normal equations' to its tolerance") {
  static_assert(solve::detail::is_linear_solver_for<SchurPcgSolver<Dc>, SchurSystem<Dc>>::value,
                "SchurPcgSolver solves a SchurSystem for the driver");
  check_property("schur pcg", 1000, [&](std::mt19937_64& rng, int trial) {
    RandomProblem rp = make_problem(rng);
    const int n = rp.sys.dim();
    if (n == 0) return Trial{0, 0, "nothing free"};
    const Eigen::MatrixXd H = rayslam_test::damp_on_odd_trials(rp, trial);
    SchurPcgOptions opt;
    opt.tolerance = 1e-13;
    SchurPcgSolver<Dc> solver(opt);
    solver.analyze(rp.sys);
    if (!solver.factorize(rp.sys)) return Trial{1e9, 0, "factorize failed"};
    const Eigen::VectorXd b = -rp.g;
    const Eigen::VectorXd x = solver.solve(rp.sys, b), x_ref = H.ldlt().solve(b);
    // CG's residual tolerance bounds the error by the condition number: compare the residuals of the full system.
    const double e = (H * x - b).norm() / std::max(1e-300, b.norm());
    return Trial{e, 1e-9, "dim " + std::to_string(n) + ", " + std::to_string(solver.last_iterations()) +
                              " CG iterations, step error " + std::to_string((x - x_ref).norm() / x_ref.norm())};
  });
}

TEST_CASE("Schur solver: all cameras pinned, an indefinite point block, links outside the structure") {
  SchurSystem<Dc> sys;
  sys.set_structure(2, 2, {{0, 0}, {1, 1}}, {}, {true, true}, {false, false});
  CHECK(sys.dim() == 6);
  sys.add_point(0, Eigen::Matrix3d::Identity());
  sys.add_point(1, 2 * Eigen::Matrix3d::Identity());
  sys.add_point_gradient(1, Eigen::Vector3d(2, 4, 6));
  SchurSolver<Dc> solver(LinearSolverKind::dense);
  solver.analyze(sys);
  REQUIRE(solver.factorize(sys));
  const Eigen::VectorXd x = solver.solve(sys, -sys.g());
  CHECK((x.tail<3>() - Eigen::Vector3d(-1, -2, -3)).norm() < 1e-15);
  sys.add_point(0, -5 * Eigen::Matrix3d::Identity());  // V₀ indefinite: a status, not a step
  CHECK_FALSE(solver.factorize(sys));
  SchurSystem<Dc> s2;
  s2.set_structure(2, 1, {{0, 0}}, {}, {false, false}, {false});
  CHECK_THROWS_AS(s2.add_cross(1, 0, Eigen::Matrix<double, Dc, 3>::Zero()), Error);
  CHECK_THROWS_AS(s2.add_cameras(0, 1, Eigen::Matrix<double, Dc, Dc>::Zero()), Error);
  CHECK_THROWS_AS(s2.set_structure(2, 1, {{2, 0}}, {}, {false, false}, {false}), Error);
  CHECK_THROWS_AS(s2.set_structure(2, 1, {{0, 0}}, {}, {false}, {false}), Error);
}
