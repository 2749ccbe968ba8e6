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

using namespace rayslam;
using namespace rayslam::solve;
using rayslam_test::check_property;
using rayslam_test::Trial;

namespace {

constexpr int Dc = 6;
static_assert(solve::detail::is_linear_system<SchurSystem<Dc>>::value, "SchurSystem is a linear system for the driver");
static_assert(solve::detail::is_linear_solver_for<SchurSolver<Dc>, SchurSystem<Dc>>::value,
              "SchurSolver solves a SchurSystem for the driver");

/// A random problem written both into a SchurSystem and into a dense H and g over the same free variables.
struct RandomProblem {
  SchurSystem<Dc> sys;
  Eigen::MatrixXd H;
  Eigen::VectorXd g;
};

RandomProblem make_problem(std::mt19937_64& rng) {
  std::uniform_int_distribution<int> nc(1, 8), np(0, 30);
  std::uniform_real_distribution<double> u(-1, 1), unit(0, 1);
  const int C = nc(rng), P = np(rng);
  std::vector<bool> fc(static_cast<std::size_t>(C)), fp(static_cast<std::size_t>(P));
  for (int i = 0; i < C; ++i) fc[std::size_t(i)] = unit(rng) < 0.2;
  for (int p = 0; p < P; ++p) fp[std::size_t(p)] = unit(rng) < 0.1;
  // Observations: each point seen by 1-4 random cameras (repeats allowed); a few camera-camera factors.
  std::vector<std::pair<int, int>> obs, cpairs;
  for (int p = 0; p < P; ++p) {
    const int k = std::uniform_int_distribution<int>(1, 4)(rng);
    for (int j = 0; j < k; ++j) obs.push_back({std::uniform_int_distribution<int>(0, C - 1)(rng), p});
  }
  for (int k = 0; k < C / 2; ++k)
    cpairs.push_back({std::uniform_int_distribution<int>(0, C - 1)(rng), std::uniform_int_distribution<int>(0, C - 1)(rng)});
  RandomProblem rp;
  rp.sys.set_structure(C, P, obs, cpairs, fc, fp);
  const int n = rp.sys.dim();
  rp.H = Eigen::MatrixXd::Zero(n, n);
  rp.g = Eigen::VectorXd::Zero(n);
  auto dense_add = [&](int vi, int vj, const Eigen::MatrixXd& M) {  // variables (cameras, then points)
    const int a = rp.sys.offset(vi), b = rp.sys.offset(vj);
    if (a < 0 || b < 0) return;
    rp.H.block(a, b, M.rows(), M.cols()) += M;
  };
  // Each observation: a 2-row residual on (camera, point) with a random Jacobian, as H = JᵀJ, g = Jᵀr.
  for (const auto& o : obs) {
    const Eigen::Matrix<double, 2, Dc> Jc = Eigen::Matrix<double, 2, Dc>::Random();
    const Eigen::Matrix<double, 2, 3> Jp = Eigen::Matrix<double, 2, 3>::Random();
    const Eigen::Vector2d r = Eigen::Vector2d::Random();
    rp.sys.add_cameras(o.first, o.first, Jc.transpose() * Jc);
    rp.sys.add_point(o.second, Jp.transpose() * Jp);
    rp.sys.add_cross(o.first, o.second, Jc.transpose() * Jp);
    rp.sys.add_camera_gradient(o.first, Jc.transpose() * r);
    rp.sys.add_point_gradient(o.second, Jp.transpose() * r);
    dense_add(o.first, o.first, Jc.transpose() * Jc);
    dense_add(C + o.second, C + o.second, Jp.transpose() * Jp);
    dense_add(o.first, C + o.second, Jc.transpose() * Jp);
    dense_add(C + o.second, o.first, Jp.transpose() * Jc);
    const int a = rp.sys.offset(o.first), b = rp.sys.offset(C + o.second);
    if (a >= 0) rp.g.segment<Dc>(a) += Jc.transpose() * r;
    if (b >= 0) rp.g.segment<3>(b) += Jp.transpose() * r;
  }
  // Camera-camera factors (a relative-pose-like 6-row residual on two cameras).
  for (const auto& cp : cpairs) {
    if (cp.first == cp.second) continue;
    const Eigen::Matrix<double, 6, Dc> A = Eigen::Matrix<double, 6, Dc>::Random(), B = Eigen::Matrix<double, 6, Dc>::Random();
    rp.sys.add_cameras(cp.first, cp.first, A.transpose() * A);
    rp.sys.add_cameras(cp.second, cp.second, B.transpose() * B);
    rp.sys.add_cameras(cp.first, cp.second, A.transpose() * B);
    dense_add(cp.first, cp.first, A.transpose() * A);
    dense_add(cp.second, cp.second, B.transpose() * B);
    dense_add(cp.first, cp.second, A.transpose() * B);
    dense_add(cp.second, cp.first, B.transpose() * A);
  }
  // Priors on every variable make H positive definite (a camera or point seen once is then still determined).
  for (int i = 0; i < C; ++i) {
    rp.sys.add_cameras(i, i, 0.1 * Eigen::Matrix<double, Dc, Dc>::Identity());
    dense_add(i, i, 0.1 * Eigen::MatrixXd::Identity(Dc, Dc));
  }
  for (int p = 0; p < P; ++p) {
    rp.sys.add_point(p, 0.1 * Eigen::Matrix3d::Identity());
    dense_add(C + p, C + p, 0.1 * Eigen::MatrixXd::Identity(3, 3));
  }
  return rp;
}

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
      Eigen::MatrixXd H = rp.H;
      if (trial % 2) {  // Levenberg–Marquardt's damping, on both sides alike
        const double lambda = 1e-3 * (1 + trial % 7);
        rp.sys.damp(lambda);
        for (int k = 0; k < n; ++k) H(k, k) += lambda * std::max(H(k, k), 1e-6);
      }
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
    Eigen::MatrixXd H = rp.H;
    if (trial % 2) {
      const double lambda = 1e-3 * (1 + trial % 7);
      rp.sys.damp(lambda);
      for (int k = 0; k < n; ++k) H(k, k) += lambda * std::max(H(k, k), 1e-6);
    }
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
