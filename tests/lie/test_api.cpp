// Views over caller memory, layout compatibility with lietorch / MASt3R-SLAM buffers, casts, constructors.
#include <doctest/doctest.h>

#include <random>

#include "rayslam/lie.hpp"

using namespace rayslam::lie;

TEST_CASE("Sim3 Map sits on a [t, q(xyzw), s] buffer and writes through") {
  // Two poses in one flat float buffer, as MASt3R-SLAM stores them (N × 8).
  float buf[16] = {1, 2, 3, 0, 0, 0, 1, 2, /* second */ 0, 0, 0, 0, 0, 0.70710678f, 0.70710678f, 1};
  Map<Sim3f> a(buf), b(buf + 8);
  CHECK(a.translation().x() == 1.0f);
  CHECK(a.scale() == 2.0f);
  const Eigen::Vector3f p(1, 0, 0);
  const Eigen::Vector3f q = b.act(p);  // 90° about z
  CHECK(q.x() == doctest::Approx(0.0f).epsilon(1e-6));
  CHECK(q.y() == doctest::Approx(1.0f).epsilon(1e-6));
  const Sim3f c = a * b;  // owning result; buffer untouched
  CHECK(buf[7] == 2.0f);
  CHECK(c.scale() == 2.0f);
  b = Sim3f::exp(Sim3f::Tangent::Constant(0.1f));
  CHECK(buf[15] == doctest::Approx(std::exp(0.1f)));
  const float* cbuf = buf;
  Map<const Sim3f> cv(cbuf);
  CHECK(cv.params()(7) == 2.0f);
}

TEST_CASE("SE3 and SO3 Maps alias caller memory") {
  double buf[7] = {0.5, -1, 2, 0, 0, 0, 1};
  Map<SE3d> m(buf);
  m = SE3d::exp((SE3d::Tangent() << 0.1, 0.2, 0.3, 0.4, 0.5, 0.6).finished());
  const SE3d owned(m);
  for (int i = 0; i < 7; ++i) CHECK(owned.data()[i] == buf[i]);
  double q[4] = {0, 0, 0, 2};  // non-unit: normalize through the view
  Map<SO3d> r(q);
  CHECK(r.normalize());
  CHECK(q[3] == doctest::Approx(1.0));
}

TEST_CASE("cast between scalars keeps the element") {
  std::mt19937_64 rng(7);
  for (int i = 0; i < 100; ++i) {
    const Sim3d X = Sim3d::sample_uniform(rng, 2.0, 0.5);
    const Sim3f Xf = X.cast<float>();
    CHECK((Xf.cast<double>().matrix() - X.matrix()).norm() < 1e-5 * X.matrix().norm());
    const SE3d Y = SE3d::sample_uniform(rng);
    CHECK((Y.cast<float>().cast<double>().matrix() - Y.matrix()).norm() < 1e-5);
  }
}

TEST_CASE("constructors and matrix round trips") {
  std::mt19937_64 rng(11);
  for (int i = 0; i < 200; ++i) {
    const Sim3d X = Sim3d::sample_uniform(rng, 3.0, 1.0);
    const Sim3d Y = Sim3d::from_matrix(X.matrix());
    CHECK((Y.matrix() - X.matrix()).norm() < 1e-12 * X.matrix().norm());
    const SE3d A = SE3d::sample_uniform(rng, 3.0);
    CHECK((SE3d::from_matrix(A.matrix()).matrix() - A.matrix()).norm() < 1e-12);
    CHECK((SE3d::from_matrix(A.matrix().topRows<3>()).matrix() - A.matrix()).norm() < 1e-12);
    const SO3d R = SO3d::sample_uniform(rng);
    CHECK((SO3d::from_matrix(R.matrix()).matrix() - R.matrix()).norm() < 1e-12);
    CHECK(std::abs(R.quaternion().norm() - 1.0) < 1e-15);
  }
  // Identity elements.
  CHECK(SO3d().matrix().isIdentity(0));
  CHECK(SE3d().matrix().isIdentity(0));
  CHECK(Sim3d().matrix().isIdentity(0));
}

TEST_CASE("sample_uniform covers the rotation group") {
  // The mean of a uniformly distributed rotation matrix is zero; its trace is uniform in angle-density terms.
  std::mt19937_64 rng(3);
  Eigen::Matrix3d mean = Eigen::Matrix3d::Zero();
  const int n = 20000;
  for (int i = 0; i < n; ++i) mean += SO3d::sample_uniform(rng).matrix();
  mean /= n;
  CHECK(mean.cwiseAbs().maxCoeff() < 0.03);
}
