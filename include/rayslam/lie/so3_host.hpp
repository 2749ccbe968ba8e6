#pragma once
/// \file so3_host.hpp
/// Host-only parts of SO(3): projection from a matrix (SVD) and random sampling.
#include <random>

#include <Eigen/SVD>

#include "rayslam/core/error.hpp"
#include "rayslam/lie/so3.hpp"

namespace rayslam {
namespace lie {

/// Nearest rotation in the Frobenius norm: M = U Σ Vᵀ ⇒ R = U·diag(1, 1, det(U Vᵀ))·Vᵀ.
template <class S>
SO3<S> SO3<S>::from_matrix(const Matrix3& m) {
  RAYSLAM_CHECK(m.allFinite(), "SO3::from_matrix: matrix has non-finite entries");
  Eigen::JacobiSVD<Matrix3> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const auto& sv = svd.singularValues();
  RAYSLAM_CHECK(sv(1) > sv(0) * S(1e3) * sm::epsilon<S>(),
                "SO3::from_matrix: matrix has rank < 2 (singular values " << sv.transpose() << "), no unique rotation");
  Matrix3 d = Matrix3::Identity();
  d(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < S(0) ? S(-1) : S(1);
  const Matrix3 r = svd.matrixU() * d * svd.matrixV().transpose();
  return SO3<S>(Quaternion(r));
}

template <class S>
template <class Rng>
SO3<S> SO3<S>::sample_uniform(Rng& rng) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double u1 = u(rng), u2 = u(rng), u3 = u(rng);
  const double two_pi = 6.283185307179586476925286766559;
  const double a = std::sqrt(1.0 - u1), b = std::sqrt(u1);
  Quaternion q(S(a * std::cos(two_pi * u2)), S(a * std::sin(two_pi * u2)), S(b * std::sin(two_pi * u3)),
               S(b * std::cos(two_pi * u3)));  // Eigen's constructor order is (w, x, y, z)
  return SO3<S>(q);
}

}  // namespace lie
}  // namespace rayslam
