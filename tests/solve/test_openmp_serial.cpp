// The scoped OpenMP guard used around CHOLMOD's factorisation (solve/openmp_serial.hpp).
#include <doctest/doctest.h>

#include <dlfcn.h>

#include "rayslam/solve/linear_solver.hpp"
#include "rayslam/solve/openmp_serial.hpp"

using rayslam::solve::ScopedOpenMPSerial;

namespace {
int max_active_levels() {
  auto get = reinterpret_cast<int (*)()>(dlsym(RTLD_DEFAULT, "omp_get_max_active_levels"));
  return get ? get() : -1;
}
}  // namespace

TEST_CASE("ScopedOpenMPSerial sets max-active-levels to 0 for its scope and restores it, nested too") {
#ifdef RAYSLAM_HAS_CHOLMOD
  // Debian's CHOLMOD links libgomp, so the runtime is in this process.
  const bool runtime_expected = dlsym(RTLD_DEFAULT, "omp_get_max_active_levels") != nullptr;
  CHECK(ScopedOpenMPSerial::available() == runtime_expected);
#endif
  if (!ScopedOpenMPSerial::available()) {
    MESSAGE("no OpenMP runtime loaded: the guard is a no-op, checked that it constructs");
    const ScopedOpenMPSerial guard;
    return;
  }
  const int before = max_active_levels();
  REQUIRE(before > 0);
  {
    const ScopedOpenMPSerial outer;
    CHECK(max_active_levels() == 0);
    {
      const ScopedOpenMPSerial inner;
      CHECK(max_active_levels() == 0);
    }
    CHECK(max_active_levels() == 0);
    const ScopedOpenMPSerial disabled(false);
    CHECK(max_active_levels() == 0);
  }
  CHECK(max_active_levels() == before);
  {
    const ScopedOpenMPSerial disabled(false);
    CHECK(max_active_levels() == before);
  }
}

TEST_CASE("LinearSolver factorises the same with CHOLMOD's OpenMP regions serial or not") {
  // A 1-D Laplacian plus identity: SPD, banded, big enough for several supernodes.
  const int n = 600;
  std::vector<Eigen::Triplet<double>> t;
  for (int i = 0; i < n; ++i) {
    t.emplace_back(i, i, 3.0);
    if (i + 1 < n) t.emplace_back(i, i + 1, -1.0);
    if (i + 7 < n) t.emplace_back(i, i + 7, -0.5);
  }
  Eigen::SparseMatrix<double> H(n, n);
  H.setFromTriplets(t.begin(), t.end());
  const Eigen::VectorXd b = Eigen::VectorXd::LinSpaced(n, -1.0, 2.0);
  const Eigen::MatrixXd Hd = Eigen::MatrixXd(H).selfadjointView<Eigen::Upper>();
  for (const bool serial : {true, false}) {
    rayslam::solve::LinearSolver s;
    s.set_serial_cholmod(serial);
    REQUIRE(s.factorize(H));
    const Eigen::VectorXd x = s.solve(b);
    CHECK((Hd * x - b).norm() <= 1e-10 * b.norm());
  }
}
