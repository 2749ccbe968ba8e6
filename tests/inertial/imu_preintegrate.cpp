// Reads IMU readings on stdin, preintegrates them with inertial::ImuPreintegration<double> and prints the deltas,
// their covariance, the bias Jacobian and the IMU factor's residual at given states, for gtsam_imu_crosscheck.py.
//
//   stdin:  σ_g σ_a σ_bg σ_ba                     noise densities
//           ba_x ba_y ba_z bg_x bg_y bg_z         the integration bias
//           N, then N lines "gx gy gz ax ay az dt"
//           M, then M lines "qx qy qz qw px py pz vx vy vz" twice (states i and j) plus "ba(3) bg(3)" (bias i)
//   stdout: dt; ΔR (9, row-major); Δp; Δv; covariance (81, row-major); bias Jacobian (54); M residuals (9 each)
#include <cstdio>
#include <iostream>

#include "rayslam/inertial/imu_factor.hpp"

using namespace rayslam;
using namespace rayslam::inertial;

namespace {
template <class M>
void print(const M& m) {
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) std::printf("%.17g ", m(r, c));
  std::printf("\n");
}
NavState<double> read_state(std::istream& in) {
  double q[4], p[3], v[3];
  for (double& x : q) in >> x;
  for (double& x : p) in >> x;
  for (double& x : v) in >> x;
  NavState<double> s;
  s.pose = lie::SE3d(Eigen::Quaterniond(q[3], q[0], q[1], q[2]), Eigen::Vector3d(p[0], p[1], p[2]));
  s.velocity = Eigen::Vector3d(v[0], v[1], v[2]);
  return s;
}
}  // namespace

int main() {
  try {
    ImuNoise nz;
    std::cin >> nz.gyro_noise_density >> nz.accel_noise_density >> nz.gyro_random_walk >> nz.accel_random_walk;
    Eigen::Matrix<double, 6, 1> b;
    for (int i = 0; i < 6; ++i) std::cin >> b[i];
    ImuPreintegration<double> pre(nz, ImuBias<double>::from_vector(b));
    int n = 0;
    std::cin >> n;
    for (int k = 0; k < n; ++k) {
      Eigen::Vector3d g, a;
      double dt;
      std::cin >> g.x() >> g.y() >> g.z() >> a.x() >> a.y() >> a.z() >> dt;
      pre.integrate(g, a, dt);
    }
    RAYSLAM_CHECK(std::cin, "imu_preintegrate: malformed input");
    std::printf("%.17g\n", pre.dt());
    print(pre.delta_R().matrix());
    print(pre.delta_p().transpose());
    print(pre.delta_v().transpose());
    print(pre.covariance());
    print(pre.bias_jacobian());
    int m = 0;
    std::cin >> m;
    for (int k = 0; k < m; ++k) {
      const NavState<double> xi = read_state(std::cin), xj = read_state(std::cin);
      for (int i = 0; i < 6; ++i) std::cin >> b[i];
      print(imu_residual(pre, xi, xj, ImuBias<double>::from_vector(b), Eigen::Vector3d(0, 0, -9.81)).transpose());
    }
    return std::cin ? 0 : 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
  }
}
