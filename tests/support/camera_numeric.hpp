#pragma once
/// Central differences of a camera's project() in double, for the camera tests.
#include <Eigen/Core>

namespace rayslam_test {

template <class Cam>
Eigen::Matrix<double, Cam::MeasurementDim, 3> numeric_project_jacobian(const Cam& cam, const Eigen::Vector3d& X) {
  Eigen::Matrix<double, Cam::MeasurementDim, 3> J;
  const double h = 1e-6 * X.norm();
  for (int i = 0; i < 3; ++i) {
    Eigen::Vector3d d = Eigen::Vector3d::Zero();
    d[i] = h;
    J.col(i) = (cam.project(X + d) - cam.project(X - d)) / (2 * h);
  }
  return J;
}

}  // namespace rayslam_test
