#pragma once
/// Random IMU readings and biases for the inertial tests.
#include <cstddef>
#include <random>
#include <vector>

#include <Eigen/Core>

#include "rayslam/inertial/preintegration.hpp"

namespace rayslam_test {
namespace imu {

/// Readings for steps of dt[k] each (euler or midpoint): rates of about 1 rad/s, specific force about gravity plus
/// 3 m/s².
template <class S>
struct Steps {
  std::vector<Eigen::Matrix<S, 3, 1>> gyro, accel;
  std::vector<S> dt;
  rayslam::inertial::ImuIntegration mode = rayslam::inertial::ImuIntegration::euler;
};

template <class S>
Steps<S> random_steps(std::mt19937_64& rng, int min_steps, int max_steps) {
  std::normal_distribution<double> g(0, 1);
  std::uniform_real_distribution<double> u(0.002, 0.02);
  const int n = min_steps + int(rng() % std::uint64_t(max_steps - min_steps + 1));
  Steps<S> st;
  st.mode = rng() % 2 ? rayslam::inertial::ImuIntegration::midpoint : rayslam::inertial::ImuIntegration::euler;
  for (int k = 0; k < n; ++k) {
    st.gyro.emplace_back(S(g(rng)), S(g(rng)), S(g(rng)));
    st.accel.emplace_back(S(3 * g(rng)), S(3 * g(rng)), S(9.81 + 3 * g(rng)));
    st.dt.push_back(S(u(rng)));
  }
  return st;
}

template <class S>
rayslam::inertial::ImuBias<S> random_bias(std::mt19937_64& rng) {
  std::normal_distribution<double> g(0, 1);
  rayslam::inertial::ImuBias<S> b;
  b.accel = Eigen::Matrix<S, 3, 1>(S(0.1 * g(rng)), S(0.1 * g(rng)), S(0.1 * g(rng)));
  b.gyro = Eigen::Matrix<S, 3, 1>(S(0.01 * g(rng)), S(0.01 * g(rng)), S(0.01 * g(rng)));
  return b;
}

/// Noise about a consumer MEMS IMU's (larger than the ADIS16448's, so the covariance is well above rounding).
inline rayslam::inertial::ImuNoise test_noise() { return {1.7e-3, 2.0e-2, 2e-5, 3e-3}; }

}  // namespace imu
}  // namespace rayslam_test
