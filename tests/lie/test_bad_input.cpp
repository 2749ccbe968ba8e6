// Bad input never aborts: non-unit quaternions are normalised, non-orthonormal matrices projected, NaN gives NaN
// or rayslam::Error.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <random>

#include "rayslam/lie.hpp"

using namespace rayslam::lie;

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

bool orthonormal(const Eigen::Matrix3d& R, double tol = 1e-12) {
  return (R.transpose() * R - Eigen::Matrix3d::Identity()).norm() < tol && std::abs(R.determinant() - 1.0) < tol;
}
}  // namespace

TEST_CASE("a non-unit quaternion is normalised by every constructor") {
  const Eigen::Quaterniond q(2.0, 0.4, -1.0, 0.2);  // |q| ≠ 1
  const Eigen::Quaterniond qn = q.normalized();
  const SO3d r(q);
  CHECK(std::abs(r.quaternion().norm() - 1.0) < 1e-15);
  CHECK((r.matrix() - qn.toRotationMatrix()).norm() < 1e-14);
  const SE3d a(q, Eigen::Vector3d(1, 2, 3));
  CHECK(std::abs(a.quaternion().norm() - 1.0) < 1e-15);
  const Sim3d b(q, Eigen::Vector3d(1, 2, 3), 0.5);
  CHECK(std::abs(b.quaternion().norm() - 1.0) < 1e-15);
  CHECK(orthonormal(b.rotation_matrix()));
}

TEST_CASE("normalize() on a view renormalises caller memory, and reports what it cannot fix") {
  float ok[8] = {0, 0, 0, 0.0f, 0.0f, 0.0f, 1.001f, 1.0f};
  CHECK(Map<Sim3f>(ok).normalize());
  CHECK(ok[6] == doctest::Approx(1.0f).epsilon(1e-7));
  float zero_q[8] = {0, 0, 0, 0, 0, 0, 0, 1};
  CHECK_FALSE(Map<Sim3f>(zero_q).normalize());
  CHECK(std::isnan(zero_q[6]));
  float bad_scale[8] = {0, 0, 0, 0, 0, 0, 1, -2};
  CHECK_FALSE(Map<Sim3f>(bad_scale).normalize());
  CHECK(bad_scale[7] == -2.0f);  // scale is reported, not silently changed
}

TEST_CASE("a zero or non-finite quaternion gives NaN, never an abort") {
  const SO3d z(Eigen::Quaterniond(0, 0, 0, 0));
  CHECK(std::isnan(z.data()[3]));
  CHECK(std::isnan(z.log()[0]));
  const SO3d n(Eigen::Quaterniond(kNaN, 0, 0, 1));
  CHECK(std::isnan(n.act(Eigen::Vector3d(1, 0, 0)).x()));
}

TEST_CASE("a slightly non-orthonormal matrix is projected onto SO(3)") {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> g(0.0, 1e-3);
  for (int i = 0; i < 200; ++i) {
    const SO3d R = SO3d::sample_uniform(rng);
    Eigen::Matrix3d M = R.matrix();
    for (int k = 0; k < 9; ++k) M.data()[k] += g(rng);
    const SO3d P = SO3d::from_matrix(M);
    CHECK(orthonormal(P.matrix()));
    CHECK((P.matrix() - R.matrix()).norm() < 1e-2);
    // The projection is the nearest rotation: no rotation near R is closer to M.
    const SO3d Q = SO3d::exp(Eigen::Vector3d(1e-3, -2e-3, 1e-3)) * P;
    CHECK((P.matrix() - M).norm() <= (Q.matrix() - M).norm());
  }
  // A reflection and a scaled rotation still give a rotation.
  CHECK(orthonormal(SO3d::from_matrix(Eigen::Vector3d(1, 1, -1).asDiagonal()).matrix()));
  CHECK(orthonormal(SO3d::from_matrix(3.0 * Eigen::Matrix3d::Identity()).matrix()));
  CHECK(orthonormal(SE3d::from_matrix(Eigen::Matrix4d::Identity() * 1.01).rotation_matrix()));
}

TEST_CASE("non-finite or singular matrices throw rayslam::Error") {
  Eigen::Matrix3d M = Eigen::Matrix3d::Identity();
  M(1, 2) = kNaN;
  CHECK_THROWS_AS(SO3d::from_matrix(M), rayslam::Error);
  M(1, 2) = kInf;
  CHECK_THROWS_AS(SO3d::from_matrix(M), rayslam::Error);
  CHECK_THROWS_AS(SO3d::from_matrix(Eigen::Matrix3d::Zero()), rayslam::Error);
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T(0, 3) = kNaN;
  CHECK_THROWS_AS(SE3d::from_matrix(T), rayslam::Error);
  CHECK_THROWS_AS(Sim3d::from_matrix(T), rayslam::Error);
  Eigen::Matrix4d Z = Eigen::Matrix4d::Zero();
  CHECK_THROWS_AS(Sim3d::from_matrix(Z), rayslam::Error);
  Eigen::MatrixXd wrong(2, 4);
  wrong.setZero();
  CHECK_THROWS_AS(SE3d::from_matrix(wrong), rayslam::Error);
  try {
    SO3d::from_matrix(Eigen::Matrix3d::Zero());
  } catch (const rayslam::Error& e) {
    CHECK(std::string(e.what()).find("rank") != std::string::npos);  // says what went wrong
  }
}

TEST_CASE("NaN or Inf tangents give NaN groups, and NaN groups give NaN tangents") {
  Sim3d::Tangent x = Sim3d::Tangent::Zero();
  x[4] = kNaN;
  Sim3d::Jacobian J;
  const Sim3d X = Sim3d::exp(x, &J);
  CHECK_FALSE(X.params().allFinite());
  CHECK_FALSE(J.allFinite());
  x[4] = kInf;
  CHECK_FALSE(Sim3d::exp(x).params().allFinite());
  SE3d::Tangent y = SE3d::Tangent::Zero();
  y[0] = kNaN;
  CHECK_FALSE(SE3d::exp(y).params().allFinite());
  CHECK(std::isnan(SO3d::exp(Eigen::Vector3d(kNaN, 0, 0)).data()[0]));

  double buf[8] = {0, 0, 0, 0, 0, 0, 1, kNaN};
  const Sim3d::Tangent l = Map<const Sim3d>(buf).log();
  CHECK(std::isnan(l[6]));
  double se3buf[7] = {kNaN, 0, 0, 0, 0, 0, 1};
  CHECK(std::isnan(Map<const SE3d>(se3buf).log()[0]));
  CHECK(std::isnan(Map<const SE3d>(se3buf).act(Eigen::Vector3d(1, 2, 3)).x()));
}
