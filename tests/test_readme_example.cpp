// The README's usage example, compiled and checked so that it stays true.
#include <doctest/doctest.h>

#include <rayslam/rayslam.hpp>

TEST_CASE("README usage example") {
  using namespace rayslam;
  // ---- begin README snippet ----
  float poses[8] = {0, 0, 0, 0, 0, 0, 1, 1};
  lie::Map<lie::Sim3f> T(poses);

  lie::Sim3f::Tangent delta;
  delta << 0.01f, 0, 0, 0, 0.02f, 0, 0.001f;
  T = lie::Sim3f::exp(delta) * T;

  const Eigen::Vector3f X(0.1f, -0.2f, 2.0f);
  lie::Sim3f::ActJacobian J_P_T;
  const Eigen::Vector3f P = T.act(X, &J_P_T);

  camera::CentralRay<float> ray_cam;
  camera::CentralRay<float>::ProjectJacobian J_psi_P;
  const Eigen::Vector3f psi = ray_cam.project(P, &J_psi_P);
  const Eigen::Matrix<float, 3, 7> J = J_psi_P * J_P_T;

  const robust::Huber<float> huber;
  const float w = huber.weight(psi.squaredNorm());
  // ---- end README snippet ----
  CHECK(poses[7] == doctest::Approx(std::exp(0.001f)));  // the view wrote the caller's buffer
  CHECK(poses[0] == doctest::Approx(0.01f).epsilon(1e-3));
  CHECK(psi.norm() == doctest::Approx(1.0f));
  CHECK((J_P_T.leftCols<3>() - Eigen::Matrix3f::Identity()).norm() == 0.0f);
  CHECK(J.allFinite());
  CHECK(w == 1.0f);
}
