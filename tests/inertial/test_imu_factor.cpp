// The IMU factor (inertial/imu_factor.hpp): zero at the predicted state, its Jacobians against central differences
// over the library's left pose update, velocities and biases (1000 seeded trials, float and double), and the
// whitened cost of noisy states following a χ²(9) law.
#include <doctest/doctest.h>

#include <random>
#include <string>

#include "inertial/imu_case.hpp"
#include "rayslam/inertial/imu_factor.hpp"
#include "support/property.hpp"

using namespace rayslam;
using namespace rayslam::inertial;
using rayslam_test::check_property;
using rayslam_test::Trial;
using rayslam_test::imu::Steps;
using rayslam_test::imu::random_bias;
using rayslam_test::imu::random_steps;
using rayslam_test::imu::test_noise;

namespace {

template <class S>
using Vec3 = Eigen::Matrix<S, 3, 1>;

template <class S>
NavState<S> random_state(std::mt19937_64& rng) {
  std::normal_distribution<double> g(0, 1);
  NavState<S> x;
  x.pose = lie::SE3<S>(lie::SO3<S>::exp(Vec3<S>(S(g(rng)), S(g(rng)), S(g(rng)))),
                       Vec3<S>(S(3 * g(rng)), S(3 * g(rng)), S(3 * g(rng))));
  x.velocity = Vec3<S>(S(g(rng)), S(g(rng)), S(g(rng)));
  return x;
}

template <class S>
ImuPreintegration<S> random_preintegration(std::mt19937_64& rng, const ImuBias<S>& bias) {
  const Steps<S> st = random_steps<S>(rng, 2, 30);
  ImuPreintegration<S> pre(test_noise(), bias);
  for (std::size_t k = 0; k < st.dt.size(); ++k) pre.integrate(st.gyro[k], st.accel[k], st.dt[k], st.mode);
  return pre;
}

template <class S>
Vec3<S> gravity() {
  return Vec3<S>(S(0), S(0), S(-9.81));
}

}  // namespace

TEST_CASE_TEMPLATE("imu factor: zero at the state the preintegration predicts", S, float, double) {
  check_property(std::string("imu factor zero ") + (sizeof(S) == 8 ? "double" : "float"), 1000,
                 [](std::mt19937_64& rng, int) {
                   const ImuBias<S> b = random_bias<S>(rng);
                   const ImuPreintegration<S> pre = random_preintegration<S>(rng, b);
                   const ImuBias<S> b_i = ImuBias<S>::from_vector(b.vector() + S(0.1) * random_bias<S>(rng).vector());
                   const NavState<S> x_i = random_state<S>(rng);
                   const NavState<S> x_j = pre.predict(x_i, b_i, gravity<S>());
                   const auto r = imu_residual(pre, x_i, x_j, b_i, gravity<S>());
                   const double scale = 1.0 + double(x_j.pose.translation().norm() + x_j.velocity.norm());
                   return Trial{double(r.cwiseAbs().maxCoeff()) / scale, sizeof(S) == 8 ? 1e-13 : 2e-5, ""};
                 });
}

TEST_CASE_TEMPLATE("imu factor: the Jacobians equal central differences", S, float, double) {
  check_property(std::string("imu factor jacobians ") + (sizeof(S) == 8 ? "double" : "float"), 1000,
                 [](std::mt19937_64& rng, int) {
                   const ImuBias<S> b = random_bias<S>(rng);
                   const ImuPreintegration<S> pre = random_preintegration<S>(rng, b);
                   const ImuBias<S> b_i = ImuBias<S>::from_vector(b.vector() + S(0.1) * random_bias<S>(rng).vector());
                   const NavState<S> x_i = random_state<S>(rng);
                   // x_j near the prediction (a small residual, as at a solution) or anywhere (a large one).
                   NavState<S> x_j = pre.predict(x_i, b_i, gravity<S>());
                   if (rng() % 2) {
                     std::normal_distribution<double> g(0, 0.3);
                     Eigen::Matrix<S, 6, 1> xi;
                     for (int c = 0; c < 6; ++c) xi[c] = S(g(rng));
                     x_j.pose = lie::SE3<S>::exp(xi) * x_j.pose;
                     x_j.velocity += Vec3<S>(S(g(rng)), S(g(rng)), S(g(rng)));
                   }
                   Eigen::Matrix<S, 9, 6> A_Ti, A_Tj, A_bi;
                   Eigen::Matrix<S, 9, 3> A_vi, A_vj;
                   ImuFactorJacobians<S> J;
                   J.J_r_Ti = &A_Ti, J.J_r_Tj = &A_Tj, J.J_r_vi = &A_vi, J.J_r_vj = &A_vj, J.J_r_bi = &A_bi;
                   imu_residual(pre, x_i, x_j, b_i, gravity<S>(), J);
                   const S h = sizeof(S) == 8 ? S(1e-6) : S(2e-2);
                   auto r = [&](const NavState<S>& a, const NavState<S>& c, const ImuBias<S>& bb) {
                     return imu_residual(pre, a, c, bb, gravity<S>());
                   };
                   Eigen::Matrix<S, 9, 6> N_Ti, N_Tj, N_bi;
                   Eigen::Matrix<S, 9, 3> N_vi, N_vj;
                   for (int c = 0; c < 6; ++c) {
                     Eigen::Matrix<S, 6, 1> e = Eigen::Matrix<S, 6, 1>::Zero();
                     e[c] = h;
                     NavState<S> ip = x_i, im = x_i, jp = x_j, jm = x_j;
                     ip.pose = lie::SE3<S>::exp(e) * x_i.pose, im.pose = lie::SE3<S>::exp(-e) * x_i.pose;
                     jp.pose = lie::SE3<S>::exp(e) * x_j.pose, jm.pose = lie::SE3<S>::exp(-e) * x_j.pose;
                     N_Ti.col(c) = (r(ip, x_j, b_i) - r(im, x_j, b_i)) / (S(2) * h);
                     N_Tj.col(c) = (r(x_i, jp, b_i) - r(x_i, jm, b_i)) / (S(2) * h);
                     N_bi.col(c) = (r(x_i, x_j, ImuBias<S>::from_vector(b_i.vector() + e)) -
                                    r(x_i, x_j, ImuBias<S>::from_vector(b_i.vector() - e))) /
                                   (S(2) * h);
                   }
                   for (int c = 0; c < 3; ++c) {
                     NavState<S> ip = x_i, im = x_i, jp = x_j, jm = x_j;
                     ip.velocity[c] += h, im.velocity[c] -= h, jp.velocity[c] += h, jm.velocity[c] -= h;
                     N_vi.col(c) = (r(ip, x_j, b_i) - r(im, x_j, b_i)) / (S(2) * h);
                     N_vj.col(c) = (r(x_i, jp, b_i) - r(x_i, jm, b_i)) / (S(2) * h);
                   }
                   const double scale = std::max({1.0, double(A_Ti.cwiseAbs().maxCoeff()),
                                                  double(A_Tj.cwiseAbs().maxCoeff()),
                                                  double(A_bi.cwiseAbs().maxCoeff())});
                   const double err = std::max({double((N_Ti - A_Ti).cwiseAbs().maxCoeff()),
                                                double((N_Tj - A_Tj).cwiseAbs().maxCoeff()),
                                                double((N_bi - A_bi).cwiseAbs().maxCoeff()),
                                                double((N_vi - A_vi).cwiseAbs().maxCoeff()),
                                                double((N_vj - A_vj).cwiseAbs().maxCoeff())}) /
                                      scale;
                   return Trial{err, sizeof(S) == 8 ? 1e-7 : 2e-3, ""};
                 });
}

TEST_CASE("imu factor: the whitened cost of states drawn from the noise model is chi-square with 9 degrees") {
  // Integrate noisy readings of a true motion; the residual at the true states, whitened by the preintegrated
  // covariance, has mean 9 and variance 18 over many draws (first order in the noise).
  std::mt19937_64 rng(11);
  std::normal_distribution<double> g(0, 1);
  const ImuNoise nz = test_noise();
  double sum = 0, sum2 = 0;
  const int draws = 2000;
  for (int d = 0; d < draws; ++d) {
    const Steps<double> st = random_steps<double>(rng, 20, 20);
    ImuPreintegration<double> truth(nz), noisy(nz);
    for (std::size_t k = 0; k < st.dt.size(); ++k) {
      const double dt = st.dt[k];
      const Eigen::Vector3d ng = nz.gyro_noise_density / std::sqrt(dt) * Eigen::Vector3d(g(rng), g(rng), g(rng));
      const Eigen::Vector3d na = nz.accel_noise_density / std::sqrt(dt) * Eigen::Vector3d(g(rng), g(rng), g(rng));
      truth.integrate(st.gyro[k], st.accel[k], dt);
      noisy.integrate(st.gyro[k] + ng, st.accel[k] + na, dt);
    }
    NavState<double> x_i = random_state<double>(rng);
    const NavState<double> x_j = truth.predict(x_i, ImuBias<double>(), gravity<double>());
    const Eigen::Matrix<double, 9, 1> r = imu_residual(noisy, x_i, x_j, ImuBias<double>(), gravity<double>());
    const double c = r.dot(noisy.covariance().ldlt().solve(r));
    sum += c, sum2 += c * c;
  }
  const double mean = sum / draws, var = sum2 / draws - mean * mean;
  MESSAGE("whitened IMU cost over " << draws << " draws: mean " << mean << ", variance " << var);
  CHECK(mean == doctest::Approx(9.0).epsilon(0.05));  // standard error of the mean ≈ 0.095 (1 %)
  CHECK(var == doctest::Approx(18.0).epsilon(0.2));
}
