// core/cholesky.hpp against Eigen's LLT: random symmetric positive-definite matrices of fixed and dynamic sizes in
// double and float (1000 seeded trials, the seed printed on failure), near-singular and non-definite inputs.
#include <doctest/doctest.h>

#include <random>

#include <Eigen/Cholesky>
#include <Eigen/QR>

#include "rayslam/core/cholesky.hpp"

using namespace rayslam;

namespace {

template <class M>
M random_spd(std::mt19937& rng, int n, double condition) {
  std::normal_distribution<double> g(0, 1);
  Eigen::MatrixXd Q = Eigen::MatrixXd::NullaryExpr(n, n, [&] { return g(rng); });
  Q = Eigen::HouseholderQR<Eigen::MatrixXd>(Q).householderQ();
  Eigen::VectorXd d(n);
  for (int i = 0; i < n; ++i) d[i] = std::pow(condition, n > 1 ? -double(i) / (n - 1) : 0.0);
  const Eigen::MatrixXd A = Q * d.asDiagonal() * Q.transpose();
  return (0.5 * (A + A.transpose())).cast<typename M::Scalar>();
}

template <class M>
void check_trials(int n, double tol) {
  for (unsigned seed = 0; seed < 1000; ++seed) {
    CAPTURE(seed);
    CAPTURE(n);
    std::mt19937 rng(seed);
    const M A = random_spd<M>(rng, n, 1e3);
    M L = A;
    REQUIRE(cholesky_in_place(L));
    const M L_eigen = A.llt().matrixL();
    CHECK((L - L_eigen).norm() <= tol * L_eigen.norm());
    CHECK(L.template triangularView<Eigen::StrictlyUpper>().toDenseMatrix().isZero(0));
    M inv(n, n);
    REQUIRE(spd_inverse(A, inv));
    CHECK((A * inv - M::Identity(n, n)).norm() <= 1e3 * tol * n);
    Eigen::Matrix<typename M::Scalar, M::RowsAtCompileTime, 2> B(n, 2), X(n, 2);
    B.setRandom();
    X = B;
    solve_lower_in_place(L, X);
    CHECK((L * X - B).norm() <= tol * 10 * B.norm() * n);
    X = B;
    solve_lower_transposed_in_place(L, X);
    CHECK((L.transpose() * X - B).norm() <= tol * 10 * B.norm() * n);
  }
}

}  // namespace

TEST_CASE("cholesky_in_place, the triangular solves and spd_inverse equal Eigen's on random SPD matrices") {
  check_trials<Eigen::Matrix<double, 3, 3>>(3, 1e-13);
  check_trials<Eigen::Matrix<double, 6, 6>>(6, 1e-13);
  check_trials<Eigen::Matrix<double, 15, 15>>(15, 1e-13);
  check_trials<Eigen::MatrixXd>(9, 1e-13);
  check_trials<Eigen::MatrixXd>(1, 1e-13);
  check_trials<Eigen::Matrix<float, 6, 6>>(6, 2e-5f);
  check_trials<Eigen::MatrixXf>(9, 2e-5f);
}

TEST_CASE("cholesky_in_place refuses matrices that are not positive definite") {
  Eigen::Matrix3d A = Eigen::Matrix3d::Identity();
  A(2, 2) = 0;
  CHECK_FALSE(cholesky_in_place(A));
  Eigen::Matrix3d B = -Eigen::Matrix3d::Identity();
  CHECK_FALSE(cholesky_in_place(B));
  Eigen::Matrix2d C;
  C << 1, 2, 2, 1;  // indefinite
  CHECK_FALSE(cholesky_in_place(C));
  Eigen::Matrix2d D;
  D << std::nan(""), 0, 0, 1;
  CHECK_FALSE(cholesky_in_place(D));
  Eigen::Matrix2d I;
  CHECK_FALSE(spd_inverse(C, I));
  Eigen::MatrixXd E(0, 0);
  CHECK(cholesky_in_place(E));  // the empty matrix is its own factor
}
