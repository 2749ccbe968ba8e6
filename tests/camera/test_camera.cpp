// Camera models: derivative checks, round trips, border and validity tests, and one piece of code written against
// the camera concept that runs unchanged with both models.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <random>

#include "rayslam/camera/camera.hpp"
#include "rayslam/lie.hpp"
#include "support/camera_numeric.hpp"
#include "support/property.hpp"

using namespace rayslam::camera;
using rayslam_test::check_property;
using rayslam_test::numeric_project_jacobian;
using rayslam_test::Trial;

namespace {

template <class S>
constexpr double ftol(double d, double f) {
  return std::is_same<S, float>::value ? f : d;
}

template <class Rng>
Eigen::Vector3d point_in_front(Rng& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), z(0.2, 10.0);
  const double d = z(rng);
  return Eigen::Vector3d(u(rng) * d, u(rng) * d * 0.75, d);
}

/// Written once against the camera concept: the measurement of point X_c = T·X and its Jacobian with respect to a
/// left perturbation of T (chain rule ∂m/∂X_c · ∂X_c/∂T). Both camera models use it unchanged.
template <class Cam, class Group>
Eigen::Matrix<typename Cam::Scalar, Cam::MeasurementDim, Group::DoF> measurement_jacobian(
    const Cam& cam, const Group& T, const Eigen::Matrix<typename Cam::Scalar, 3, 1>& X,
    typename Cam::Measurement* m) {
  static_assert(is_camera_model_v<Cam>, "Cam must satisfy the camera concept");
  typename Group::ActJacobian J_p_T;
  const auto P = T.act(X, &J_p_T);
  typename Cam::ProjectJacobian J_m_p;
  *m = cam.project(P, &J_m_p);
  return J_m_p * J_p_T;
}

template <class Cam>
void check_concept_chain(const Cam& cam, const std::string& name) {
  using rayslam::lie::Sim3d;
  check_property(name + " measurement chain through Sim3", 1000, [&](auto& rng, int) {
    const Sim3d T = Sim3d::exp(0.1 * Sim3d::Tangent::Random());
    const Eigen::Vector3d X = T.inverse().act(point_in_front(rng));
    typename Cam::Measurement m;
    const auto J = measurement_jacobian(cam, T, X, &m);
    Eigen::Matrix<double, Cam::MeasurementDim, 7> Jn;
    for (int i = 0; i < 7; ++i) {
      Sim3d::Tangent d = Sim3d::Tangent::Zero();
      d[i] = 1e-6;
      Jn.col(i) = (cam.project((Sim3d::exp(d) * T).act(X)) - cam.project((Sim3d::exp(-d) * T).act(X))) / 2e-6;
    }
    return Trial{(J - Jn).norm() / std::max(1.0, J.norm()), 1e-6, "d m / d T"};
  });
}

}  // namespace

TEST_CASE_TEMPLATE("central ray: psi and range derivatives, round trip", S, float, double) {
  const CentralRay<S> cam;
  const CentralRay<double> camd;
  check_property("CentralRay project Jacobian", 1000, [&](auto& rng, int i) {
    std::normal_distribution<double> g(0.0, 1.0);
    // Any direction, ranges from 1e-3 to 1e3 (the model is not limited to points in front).
    const double r = std::pow(10.0, 6.0 * (i % 100) / 100.0 - 3.0);
    const Eigen::Vector3d Xd = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized() * r;
    const Eigen::Matrix<S, 3, 1> X = Xd.cast<S>();
    typename CentralRay<S>::ProjectJacobian J;
    const auto psi = cam.project(X, &J);
    Eigen::Matrix<S, 1, 3> Jr;
    const S range = cam.range(X, &Jr);
    const Eigen::Vector3d Xr = X.template cast<double>();
    double e = 0.0;
    if (std::is_same<S, double>::value) {
      e = (J.template cast<double>() - numeric_project_jacobian(camd, Xr)).norm() * r;  // J scales as 1/r
    } else {
      Eigen::Matrix3d Jd;
      camd.project(Xr, &Jd);
      e = (J.template cast<double>() - Jd).norm() * r;
    }
    e += std::abs(double(psi.norm()) - 1.0) + (Jr.template cast<double>() - Xr.normalized().transpose()).norm();
    e += (cam.unproject(psi, range).template cast<double>() - Xr).norm() / r;
    return Trial{e, ftol<S>(1e-7, 1e-5), "dpsi/dX, unit norm, d|X|/dX, unproject"};
  });
}

TEST_CASE("central ray: degenerate points are invalid, not crashes") {
  const CentralRayd cam;
  CHECK_FALSE(cam.valid_point(Eigen::Vector3d::Zero()));
  CHECK_FALSE(cam.valid_point(Eigen::Vector3d(1e-9, 0, 0)));
  CHECK_FALSE(cam.valid_point(Eigen::Vector3d(std::numeric_limits<double>::quiet_NaN(), 0, 1)));
  CHECK_FALSE(cam.valid_point(Eigen::Vector3d(std::numeric_limits<double>::infinity(), 0, 1)));
  CHECK(cam.valid_point(Eigen::Vector3d(0, 0, -1)));  // behind the camera is fine for a central model
  CHECK_FALSE(cam.project(Eigen::Vector3d::Zero()).allFinite());
  CHECK(cam.constrain_to_ray(Eigen::Vector3d(1, 2, 3), 4.0, 5.0) == Eigen::Vector3d(1, 2, 3));
}

TEST_CASE_TEMPLATE("pinhole: projection derivatives, unprojection, constrain_to_ray", S, float, double) {
  const auto cam = Pinhole<S>::make(S(500), S(480), S(255.5), S(191.5), 512, 384);
  const auto camd = Pinhole<double>::make(500, 480, 255.5, 191.5, 512, 384);
  check_property("Pinhole project Jacobian", 1000, [&](auto& rng, int) {
    const Eigen::Vector3d Xd = point_in_front(rng).template cast<S>().template cast<double>();
    typename Pinhole<S>::ProjectJacobian J;
    const auto uv = cam.project(Xd.cast<S>(), &J);
    double e = 0.0;
    if (std::is_same<S, double>::value) {
      e = (J.template cast<double>() - numeric_project_jacobian(camd, Xd)).norm() / J.template cast<double>().norm();
    } else {
      Eigen::Matrix<double, 2, 3> Jd;
      camd.project(Xd, &Jd);
      e = (J.template cast<double>() - Jd).norm() / Jd.norm();
    }
    // unproject(π(X), z) = X.
    e += (cam.unproject(uv, S(Xd.z())).template cast<double>() - Xd).norm() / Xd.norm();
    // constrain_to_ray keeps z and lands on the chosen pixel's ray.
    std::uniform_real_distribution<double> pu(0.0, 511.0), pv(0.0, 383.0);
    const S u = S(pu(rng)), v = S(pv(rng));
    const auto Xc = cam.constrain_to_ray(Xd.cast<S>(), u, v);
    e += std::abs(double(Xc.z()) - Xd.z()) / Xd.z();
    e += (cam.project(Xc).template cast<double>() - Eigen::Vector2d(double(u), double(v))).norm() / 512.0;
    return Trial{e, ftol<S>(1e-8, 1e-5), "dpi/dX, unproject, constrain_to_ray"};
  });
}

TEST_CASE("pinhole: image-border tests and invalid points") {
  const auto cam = Pinholed::make(500, 500, 255.5, 191.5, 512, 384);
  using M = Pinholed::Measurement;
  CHECK(cam.in_image(M(0, 0)));
  CHECK(cam.in_image(M(511, 383)));
  CHECK_FALSE(cam.in_image(M(-1e-9, 10)));
  CHECK_FALSE(cam.in_image(M(511 + 1e-9, 10)));
  CHECK_FALSE(cam.in_image(M(10, 383.5)));
  CHECK(cam.in_image(M(-9.5, 392.5), -10.0));  // MASt3R-SLAM's permissive border
  CHECK_FALSE(cam.in_image(M(-10.5, 5), -10.0));
  CHECK_FALSE(cam.in_image(M(2, 2), 3.0));
  // A point that projects exactly onto the last pixel column is inside.
  const Eigen::Vector3d X = cam.unproject(M(511, 100), 2.0);
  CHECK(cam.in_image(cam.project(X)));
  CHECK(cam.project(X).x() == doctest::Approx(511.0));
  // Behind / on the camera plane / non-finite: invalid.
  CHECK_FALSE(cam.valid_point(Eigen::Vector3d(0, 0, 0)));
  CHECK_FALSE(cam.valid_point(Eigen::Vector3d(1, 1, -1)));
  CHECK_FALSE(cam.valid_point(Eigen::Vector3d(1, std::numeric_limits<double>::quiet_NaN(), 1)));
  CHECK(cam.valid_point(Eigen::Vector3d(1, 1, 1e-3)));
}

TEST_CASE("pinhole: invalid intrinsics are rejected with rayslam::Error") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(Pinholed::make(nan, 500, 256, 192, 512, 384), rayslam::Error);
  CHECK_THROWS_AS(Pinholed::make(500, -1, 256, 192, 512, 384), rayslam::Error);
  CHECK_THROWS_AS(Pinholed::make(500, 500, std::numeric_limits<double>::infinity(), 192, 512, 384), rayslam::Error);
  CHECK_THROWS_AS(Pinholed::make(500, 500, 256, 192, 0, 384), rayslam::Error);
  CHECK_THROWS_AS(Pinholed::make(500, 500, 256, 192, 512, -5), rayslam::Error);
  CHECK_NOTHROW(Pinholed::make(500, 500, 256, 192, 512, 384));
}

TEST_CASE("the camera concept: one piece of code, both models") {
  static_assert(is_camera_model_v<CentralRayd> && is_camera_model_v<Pinholed>);
  static_assert(!is_camera_model_v<int> && !is_camera_model_v<Eigen::Vector3d>);
  check_concept_chain(CentralRayd{}, "CentralRay");
  check_concept_chain(Pinholed::make(500, 480, 255.5, 191.5, 512, 384), "Pinhole");
}
