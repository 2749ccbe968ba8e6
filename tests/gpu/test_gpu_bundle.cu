// Bundle adjustment on exec::Cuda (cuda/bundle.cuh, cuda/schur_former.cuh, cuda/dense_cholesky.cuh) against
// exec::seq: the cost, the Schur system and the reduced camera system on random problems (rigs, BAL intrinsics,
// robust losses, repeated observations, pinned variables; 1000 seeded trials each); the device's dense Cholesky on
// random SPD matrices and the Schur step through it against the full normal equations; whole BAL solves on a
// synthetic ring with S factorised on the host and on the device; +inf for invalid points. Exit code 77 without a
// CUDA device.
#include "gpu_test_main.hpp"  // doctest with the GPU tests' main

#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "rayslam/ba/bal_bundle.hpp"
#include "rayslam/camera/pinhole.hpp"
#include "rayslam/cuda.cuh"
#include "rayslam/synth/bal_scene.hpp"
#include "support/property.hpp"
#include "dense_reference.hpp"
#include "support/random_bundle.hpp"
#include "support/random_schur_problem.hpp"

using namespace rayslam;
using rayslam_test::check_property;
using rayslam_test::Trial;

namespace {

cuda::Context& context() { return rayslam_test::gpu_context(); }

/// cuda against seq on one random problem: the largest difference over its bound (≤ 1 passes).
template <class Cam, class Loss, int K>
double cuda_seq_difference(std::mt19937_64& rng, const Cam& cam, const Loss& loss, const ba::IntrinsicsMap<Cam, K>& A,
                           bool rig) {
  const auto b = rayslam_test::random_bundle(rng, cam, rig, K > 0);
  ba::BundleProblem<Cam, Loss, K> seq(b.poses, b.obs, b.fixed_cameras, b.fixed_points, loss, A, b.T_CB);
  ba::BundleProblem<Cam, Loss, K, exec::Cuda> gpu(b.poses, b.obs, b.fixed_cameras, b.fixed_points, loss, A, b.T_CB,
                                                  exec::Cuda(context()));
  solve::SchurSystem<6 + K> s1, s2;
  seq.structure(s1);
  gpu.structure(s2);
  const double F1 = seq.linearize(b.x, s1), F2 = gpu.linearize(b.x, s2), C2 = gpu.cost(b.x);
  // Each difference over its bound, so the property's tolerance is 1: the cost and U, V, W, g within 1e-12 of
  // seq; S within 1e-10 of the largest entry of U or S (S = U − W·V⁻¹·Wᵀ cancels: its rounding scales with U's
  // entries and V's conditioning, not with S's own; 8.4e-12 of S's largest entry seen on an H100).
  const double cost = std::max(std::abs(F1 - F2), std::abs(F1 - C2)) / std::max(1.0, std::abs(F1));
  double e = std::max(cost, rayslam_test::system_difference(s1, s2)) / 1e-12;
  // The reduced camera system formed on the device (from the host's system, so that only S's forming is compared).
  s1.damp(1e-4);
  solve::SchurSolver<6 + K> l1;
  solve::SchurSolver<6 + K, exec::Cuda> l2(solve::default_linear_solver(), exec::Cuda(context()));
  l1.analyze(s1), l2.analyze(s1);
  const bool ok1 = l1.factorize(s1), ok2 = l2.factorize(s1);
  if (ok1 != ok2) return 1e9;
  if (ok1 && l1.reduced().H().nonZeros() > 0) {
    const Eigen::SparseMatrix<double>& S1 = l1.reduced().H();
    const Eigen::SparseMatrix<double> D = S1 - l2.reduced().H();
    double diff = 0, scale = 0;
    for (int k = 0; k < D.nonZeros(); ++k) diff = std::max(diff, std::abs(D.valuePtr()[k]));
    for (int k = 0; k < S1.nonZeros(); ++k) scale = std::max(scale, std::abs(S1.valuePtr()[k]));
    for (int a = 0; a < s1.free_cameras(); ++a) scale = std::max(scale, s1.U(a).cwiseAbs().maxCoeff());
    e = std::max(e, diff / scale / 1e-10);
  }
  return e;
}

/// A on the device's dense Cholesky, then x = A⁻¹·b: false when the factorisation fails.
bool device_dense_solve(cuda::DenseCholesky& chol, const Eigen::MatrixXd& A, const Eigen::VectorXd& b,
                        Eigen::VectorXd& x) {
  const int n = int(A.rows());
  x.resize(n);
  cuda::DeviceBuffer<double> v;
  cuda::with_host_views(context(), [&](cuda::Context& ctx) {
    const cudaStream_t st = ctx.stream();
    chol.reset(n, st);
    RAYSLAM_CUDA_CHECK(cudaMemcpy2DAsync(chol.data(), chol.ld() * sizeof(double), A.data(), std::size_t(n) * sizeof(double),
                                         std::size_t(n) * sizeof(double), std::size_t(n), cudaMemcpyHostToDevice, st));
    chol.factorize(st);
    v.upload(b.data(), std::size_t(n), st);
    chol.solve(v.data(), v.data(), st);
    ctx.download(x.data(), v.data(), std::size_t(n));
  });
  return !chol.failed();
}

}  // namespace

TEST_CASE("Dense Cholesky on the device: random SPD systems solve to rounding; indefinite and NaN matrices fail") {
  cuda::DenseCholesky chol;  // one object over every size: reset() resizes it
  const std::vector<int> edges = {1, 2, 63, 64, 65, 127, 128, 129, 200, 257, 640, 1000};
  check_property("device dense cholesky", 1000, [&](std::mt19937_64& rng, int trial) {
    const int n = trial < int(edges.size()) ? edges[std::size_t(trial)]
                                            : std::uniform_int_distribution<int>(1, 300)(rng);
    std::uniform_real_distribution<double> u(-1, 1), shift(0.01, 1);
    Eigen::MatrixXd M(n, n);
    for (int c = 0; c < n; ++c)
      for (int r = 0; r < n; ++r) M(r, c) = u(rng);
    // Eigenvalues in [shift, shift + ~4]: condition numbers up to ~500.
    const Eigen::MatrixXd A = M * M.transpose() / n + shift(rng) * Eigen::MatrixXd::Identity(n, n);
    Eigen::VectorXd b(n);
    for (int k = 0; k < n; ++k) b[k] = u(rng);
    Eigen::VectorXd x;
    if (!device_dense_solve(chol, A, b, x)) return Trial{1e9, 1.0, "factorisation failed, n = " + std::to_string(n)};
    const Eigen::VectorXd x_ref = rayslam_test::llt_solve(A, b);
    // Backward error (‖A·x − b‖ over ‖A‖·‖x‖, bound 1e-13 ≈ 500 ε) and forward error against Eigen's LLT (cond·n·ε).
    const double backward = (A * x - b).norm() / (A.norm() * x.norm()) / 1e-13;
    const double forward = (x - x_ref).norm() / x_ref.norm() / 1e-9;
    return Trial{std::max(backward, forward), 1.0, "n = " + std::to_string(n)};
  });
  for (int n : {1, 70, 300}) {
    Eigen::MatrixXd A = Eigen::MatrixXd::Identity(n, n);
    const Eigen::VectorXd b = Eigen::VectorXd::Ones(n);
    Eigen::VectorXd x;
    A(n - 1, n - 1) = -1;  // indefinite: the last pivot
    CHECK_FALSE(device_dense_solve(chol, A, b, x));
    A(n - 1, n - 1) = 0;  // singular
    CHECK_FALSE(device_dense_solve(chol, A, b, x));
    A(n - 1, n - 1) = 1;
    if (n > 1) {
      A(n - 1, 0) = std::numeric_limits<double>::quiet_NaN();  // a NaN in the lower triangle
      CHECK_FALSE(device_dense_solve(chol, A, b, x));
      A(n - 1, 0) = 0;
    }
    REQUIRE(device_dense_solve(chol, A, b, x));  // the flag is cleared for the next factorisation
    CHECK((x - b).norm() == 0.0);
  }
  // An order whose matrix cannot fit (2²² → 140 TB) is refused by name, and the object still works.
  std::string message;
  try {
    chol.reset(1 << 22, context().stream());
  } catch (const Error& e) {
    message = e.what();
  }
  CHECK(message.find("GB of device memory") != std::string::npos);
  Eigen::VectorXd x;
  REQUIRE(device_dense_solve(chol, Eigen::MatrixXd::Identity(5, 5), Eigen::VectorXd::Ones(5), x));
  CHECK(x == Eigen::VectorXd::Ones(5));
}

TEST_CASE("Schur solver on exec::Cuda: the step equals the full normal equations', S factorised on the host or the device") {
  for (solve::LinearSolverKind kind : {solve::default_linear_solver(), solve::LinearSolverKind::dense}) {
    const std::string name = std::string("cuda schur solve ") + solve::to_string(kind);
    check_property(name.c_str(), 1000, [&](std::mt19937_64& rng, int trial) {
      auto rp = rayslam_test::make_problem<6>(rng, 40, 240);  // S up to 240 × 240: four tiles of the dense factor
      const int n = rp.sys.dim();
      if (n == 0) return Trial{0, 0, "nothing free"};
      const Eigen::MatrixXd H = rayslam_test::damp_on_odd_trials(rp, trial);
      solve::SchurSolver<6> host;
      solve::SchurSolver<6, exec::Cuda> gpu(kind, exec::Cuda(context()));
      host.analyze(rp.sys), gpu.analyze(rp.sys);
      if (!host.factorize(rp.sys) || !gpu.factorize(rp.sys)) return Trial{1e9, 1.0, "factorize failed"};
      const Eigen::VectorXd b = -rp.g;
      const Eigen::VectorXd x = gpu.solve(rp.sys, b), x_ref = rayslam_test::ldlt_solve(H, b);
      double e = (x - x_ref).norm() / std::max(1e-300, x_ref.norm()) / 1e-9;
      // reduced(): the device's S (downloaded on request when it was factorised there) is the host's.
      const Eigen::SparseMatrix<double>& S1 = host.reduced().H();
      if (S1.nonZeros() > 0) {
        const Eigen::SparseMatrix<double> D = S1 - gpu.reduced().H();
        double diff = 0, scale = 0;
        for (int k = 0; k < D.nonZeros(); ++k) diff = std::max(diff, std::abs(D.valuePtr()[k]));
        for (int k = 0; k < S1.nonZeros(); ++k) scale = std::max(scale, std::abs(S1.valuePtr()[k]));
        for (int a = 0; a < rp.sys.free_cameras(); ++a) scale = std::max(scale, rp.sys.U(a).cwiseAbs().maxCoeff());
        e = std::max(e, diff / scale / 1e-10);  // S cancels: its rounding scales with U (as above)
      }
      return Trial{e, 1.0, "dim " + std::to_string(n)};
    });
  }
}

TEST_CASE("Bundle adjustment on the GPU: cost, Schur system and reduced camera system equal seq's") {
  robust::Huber<double> huber;
  huber.k = 3.0;
  robust::Cauchy<double> cauchy;
  cauchy.k = 2.0;
  const auto pinhole = camera::Pinhole<double>::make(500, 480, 320, 240, 640, 480);
  check_property("ba cuda = seq, pinhole", 1000, [&](std::mt19937_64& rng, int trial) {
    const bool rig = trial % 3 == 0;
    const double e = trial % 2 ? cuda_seq_difference<camera::Pinhole<double>, robust::Huber<double>, 0>(
                                     rng, pinhole, huber, {}, rig)
                               : cuda_seq_difference<camera::Pinhole<double>, robust::Cauchy<double>, 0>(
                                     rng, pinhole, cauchy, {}, rig);
    return Trial{e, 1.0, rig ? "rig" : "one sensor"};
  });
  check_property("ba cuda = seq, BAL intrinsics", 1000, [&](std::mt19937_64& rng, int) {
    ba::BalCameraModel rt;
    typename ba::BalCameraModel::Params p;
    p << 500, 500, 0, 0, -0.05, 0.01, 0, 0, 0;
    rt.set_params(p);
    const double e = cuda_seq_difference<ba::BalCameraModel, robust::Huber<double>, 3>(rng, rt, huber,
                                                                                      ba::bal_intrinsics(), false);
    return Trial{e, 1.0, "BAL camera, K = 3"};
  });
}

TEST_CASE("Bundle adjustment on the GPU: a BAL ring solves to seq's cost, and invalid points cost +inf") {
  synth::BalSceneParams prm;
  prm.cameras = 40;
  prm.points = 1500;
  prm.outlier_fraction = 0.02;
  prm.seed = 11;
  const io::BalProblem bp = synth::make_bal_scene(prm).start;
  robust::Huber<double> huber;
  huber.k = 2.0;
  // Eight LM iterations: the free gauge (every camera free, as in BAL) makes the tail of a long run wander along
  // near-flat directions, where rounding differences of 1e-16 grow; eight steps stay on one path.
  ba::BalSolveOptions opt;
  opt.solver.max_iterations = 8;
  const ba::BalSolution a = ba::solve_bal(bp, opt, huber);
  const ba::BalSolution b = ba::solve_bal(bp, opt, huber, exec::Cuda(context()));
  std::printf("ring40: seq %d iterations, cost %.12g in %.3f s; cuda %d iterations, cost %.12g in %.3f s\n",
              a.summary.iterations, a.summary.final_cost, a.time_s, b.summary.iterations, b.summary.final_cost,
              b.time_s);
  CHECK(a.summary.status == b.summary.status);
  CHECK(a.summary.iterations == b.summary.iterations);
  CHECK(std::abs(a.summary.final_cost - b.summary.final_cost) <= 1e-9 * a.summary.final_cost);
  CHECK(std::abs(a.summary.initial_cost - b.summary.initial_cost) <= 1e-12 * a.summary.initial_cost);
  // S factorised on the device (dense) instead of by the host's CHOLMOD: another factorisation's rounding, the
  // same steps.
  ba::BalSolveOptions dense = opt;
  dense.linear = solve::LinearSolverKind::dense;
  const ba::BalSolution c = ba::solve_bal(bp, dense, huber, exec::Cuda(context()));
  std::printf("ring40: cuda with S on the device: %d iterations, cost %.12g in %.3f s\n", c.summary.iterations,
              c.summary.final_cost, c.time_s);
  CHECK(a.summary.status == c.summary.status);
  CHECK(a.summary.iterations == c.summary.iterations);
  CHECK(std::abs(a.summary.final_cost - c.summary.final_cost) <= 1e-8 * a.summary.final_cost);

  const auto cam = camera::Pinhole<double>::make(500, 480, 320, 240, 640, 480);
  std::mt19937_64 rng(5);
  const auto r = rayslam_test::random_bundle(rng, cam, false, false);
  ba::BundleProblem<camera::Pinhole<double>, robust::NoLoss<double>, 0, exec::Cuda> gpu(
      r.poses, r.obs, r.fixed_cameras, r.fixed_points, {}, {}, {}, exec::Cuda(context()));
  auto bad = r.x;
  const ba::Observation& o = r.obs.front();
  bad.X[std::size_t(o.point)] = r.x.T_CW[std::size_t(o.camera)].inverse().act(Eigen::Vector3d(0, 0, -2));
  CHECK(gpu.cost(bad) == std::numeric_limits<double>::infinity());
  solve::SchurSystem<6> sys;
  gpu.structure(sys);
  CHECK(gpu.linearize(bad, sys) == std::numeric_limits<double>::infinity());
  CHECK(std::isfinite(gpu.linearize(r.x, sys)));  // the same problem recovers on a valid state
}

int main(int argc, char** argv) { return rayslam_test::run_gpu_doctest(argc, argv); }
