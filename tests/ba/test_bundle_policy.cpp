// Bundle adjustment under exec::par (ba/bundle_evaluator.hpp, solve/schur_solver.hpp): the cost, the Schur system,
// the reduced camera system, the step and the solved state equal seq's bit for bit, for every thread count, on random problems with rigs, free intrinsics, robust losses, repeated
// observations and pinned variables (1000 seeded trials), and invalid points give +∞ under both.
#include <doctest/doctest.h>

#include <cstring>
#include <limits>
#include <random>
#include <string>

#include "rayslam/ba/bal_bundle.hpp"
#include "rayslam/ba/bundle_problem.hpp"
#include "rayslam/camera/pinhole.hpp"
#include "rayslam/camera/radial_tangential.hpp"
#include "rayslam/exec/policy.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/solve/nonlinear_solver.hpp"
#include "rayslam/solve/schur_solver.hpp"
#include "support/property.hpp"
#include "support/random_bundle.hpp"

using namespace rayslam;
using rayslam_test::check_property;
using rayslam_test::Trial;

namespace {

template <class T>
bool same_bits(const T& a, const T& b) {
  return std::memcmp(&a, &b, sizeof(T)) == 0;
}

template <int Dc>
bool same_system(const solve::SchurSystem<Dc>& a, const solve::SchurSystem<Dc>& b) {
  for (int i = 0; i < a.free_cameras(); ++i)
    if (!same_bits(a.U(i), b.U(i))) return false;
  for (int q = 0; q < a.free_points(); ++q) {
    if (!same_bits(a.V(q), b.V(q))) return false;
    for (int k = a.cross_begin(q); k < a.cross_end(q); ++k)
      if (!same_bits(a.W(k), b.W(k))) return false;
  }
  return a.g().size() == b.g().size() && std::memcmp(a.g().data(), b.g().data(), sizeof(double) * a.g().size()) == 0;
}

/// Linearises one random problem under seq and under par on `pool`; 0 when cost and system agree bit for bit.
template <class Cam, class Loss, int K>
double seq_par_mismatch(std::mt19937_64& rng, exec::ThreadPool& pool, const Cam& cam, const Loss& loss,
                        const ba::IntrinsicsMap<Cam, K>& A, bool rig) {
  const auto b = rayslam_test::random_bundle(rng, cam, rig, K > 0);
  ba::BundleProblem<Cam, Loss, K> seq(b.poses, b.obs, b.fixed_cameras, b.fixed_points, loss, A, b.T_CB);
  ba::BundleProblem<Cam, Loss, K, exec::Par> par(b.poses, b.obs, b.fixed_cameras, b.fixed_points, loss, A, b.T_CB,
                                                 exec::Par(pool));
  solve::SchurSystem<6 + K> s1, s2;
  seq.structure(s1);
  par.structure(s2);
  const double F1 = seq.linearize(b.x, s1), F2 = par.linearize(b.x, s2);
  const double C1 = seq.cost(b.x), C2 = par.cost(b.x);
  if (!same_bits(F1, F2) || !same_bits(C1, C2) || !same_bits(F1, C1)) return 1;
  if (!same_system(s1, s2)) return 1;
  // The reduced camera system formed under par: the same S and the same step.
  s1.damp(1e-4), s2.damp(1e-4);
  solve::SchurSolver<6 + K> l1;
  solve::SchurSolver<6 + K, exec::Par> l2(solve::default_linear_solver(), exec::Par(pool));
  l1.analyze(s1), l2.analyze(s2);
  const bool ok1 = l1.factorize(s1), ok2 = l2.factorize(s2);
  if (ok1 != ok2) return 1;
  if (!ok1) return 0;
  const Eigen::SparseMatrix<double>& S1 = l1.reduced().H();
  const Eigen::SparseMatrix<double>& S2 = l2.reduced().H();
  if (S1.nonZeros() != S2.nonZeros() ||
      std::memcmp(S1.valuePtr(), S2.valuePtr(), sizeof(double) * std::size_t(S1.nonZeros())) != 0)
    return 1;
  const Eigen::VectorXd d1 = l1.solve(s1, s1.g()), d2 = l2.solve(s2, s2.g());
  return d1.size() == d2.size() && std::memcmp(d1.data(), d2.data(), sizeof(double) * std::size_t(d1.size())) == 0
             ? 0
             : 1;
}

}  // namespace

TEST_CASE("Bundle adjustment under par: cost and Schur system equal seq's bit for bit") {
  exec::ThreadPool pool2(2), pool3(3);
  robust::Huber<double> huber;
  huber.k = 3.0;
  robust::Cauchy<double> cauchy;
  cauchy.k = 2.0;
  const auto pinhole = camera::Pinhole<double>::make(500, 480, 320, 240, 640, 480);
  check_property("ba par = seq, pinhole", 1000, [&](std::mt19937_64& rng, int trial) {
    exec::ThreadPool& pool = trial % 2 ? pool2 : pool3;
    const bool rig = trial % 3 == 0;
    const double e = trial % 2 ? seq_par_mismatch<camera::Pinhole<double>, robust::Huber<double>, 0>(
                                     rng, pool, pinhole, huber, {}, rig)
                               : seq_par_mismatch<camera::Pinhole<double>, robust::Cauchy<double>, 0>(
                                     rng, pool, pinhole, cauchy, {}, rig);
    return Trial{e, 0, rig ? "rig" : "one sensor"};
  });
  check_property("ba par = seq, BAL intrinsics", 1000, [&](std::mt19937_64& rng, int trial) {
    ba::BalCameraModel rt;
    typename ba::BalCameraModel::Params p;
    p << 500, 500, 0, 0, -0.05, 0.01, 0, 0, 0;
    rt.set_params(p);
    exec::ThreadPool& pool = trial % 2 ? pool2 : pool3;
    const double e = seq_par_mismatch<ba::BalCameraModel, robust::Huber<double>, 3>(rng, pool, rt, huber,
                                                                                   ba::bal_intrinsics(), false);
    return Trial{e, 0, "BAL camera, K = 3"};
  });
}

TEST_CASE("Bundle adjustment under par: the solve equals seq's bit for bit, and invalid points cost +inf") {
  exec::ThreadPool pool(2);
  const auto cam = camera::Pinhole<double>::make(500, 480, 320, 240, 640, 480);
  robust::Huber<double> huber;
  huber.k = 3.0;
  std::mt19937_64 rng(20261224);
  for (int trial = 0; trial < 20; ++trial) {
    CAPTURE(trial);
    auto b = rayslam_test::random_bundle(rng, cam, trial % 2 == 0, false);
    b.fixed_cameras[0] = true;
    using Seq = ba::BundleProblem<camera::Pinhole<double>, robust::Huber<double>>;
    using Par = ba::BundleProblem<camera::Pinhole<double>, robust::Huber<double>, 0, exec::Par>;
    Seq seq(b.poses, b.obs, b.fixed_cameras, b.fixed_points, huber, {}, b.T_CB);
    Par par(b.poses, b.obs, b.fixed_cameras, b.fixed_points, huber, {}, b.T_CB, exec::Par(pool));
    solve::SolverOptions opt;
    opt.method = solve::Method::levenberg_marquardt;
    opt.max_iterations = 15;
    auto run = [&](auto& problem, auto& solver) {
      auto x = b.x;
      solve::SchurSystem<6> sys;
      problem.structure(sys);
      const solve::SolveSummary r = solve::minimize(problem, x, sys, solver, opt);
      return std::make_pair(x, r);
    };
    solve::SchurSolver<6> seq_solver;
    solve::SchurSolver<6, exec::Par> par_solver(solve::default_linear_solver(), exec::Par(pool));
    const auto [x1, r1] = run(seq, seq_solver);
    const auto [x2, r2] = run(par, par_solver);
    CHECK(r1.status == r2.status);
    CHECK(r1.iterations == r2.iterations);
    CHECK(same_bits(r1.final_cost, r2.final_cost));
    for (std::size_t c = 0; c < x1.T_CW.size(); ++c) CHECK(x1.T_CW[c].params() == x2.T_CW[c].params());
    for (std::size_t p = 0; p < x1.X.size(); ++p) CHECK(x1.X[p] == x2.X[p]);

    // A point moved behind the first camera: +∞ under both (the driver then rejects such a step).
    auto bad = b.x;
    const int p = b.obs.front().point;
    bad.X[std::size_t(p)] = b.x.T_CW[std::size_t(b.obs.front().camera)].inverse().act(Eigen::Vector3d(0, 0, -2));
    CHECK(seq.cost(bad) == std::numeric_limits<double>::infinity());
    CHECK(par.cost(bad) == std::numeric_limits<double>::infinity());
  }
}
