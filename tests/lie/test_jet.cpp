// The groups are templates over the scalar: ceres::Jet compiles, and forward-mode derivatives through them agree
// with the closed-form tangent Jacobians — also at θ = 0 exactly, where sqrt(θ²) would give NaN derivatives.
#include <doctest/doctest.h>

#include <ceres/jet.h>

#include <random>

#include "rayslam/lie.hpp"

using namespace rayslam::lie;

namespace {

template <class G, int N>
void check_act_jacobian(const typename G::Tangent& x0, const Eigen::Vector3d& p) {
  using J = ceres::Jet<double, N>;
  using GJ = decltype(G().template cast<J>());
  const G X = G::exp(x0);
  typename GJ::Tangent d;
  for (int i = 0; i < N; ++i) d[i] = J(0.0, i);  // δ = 0 with unit seeds
  const auto out = (GJ::exp(d) * X.template cast<J>()).act(p.cast<J>());
  typename G::ActJacobian Ja;
  X.act(p, &Ja);
  Eigen::Matrix<double, 3, N> Jad;
  for (int r = 0; r < 3; ++r) Jad.row(r) = out[r].v.transpose();
  CHECK((Jad - Ja).norm() < 1e-12 * std::max(1.0, Ja.norm()));
}

template <class G, int N>
void check_log_exp_is_identity(const typename G::Tangent& x0) {
  using J = ceres::Jet<double, N>;
  using GJ = decltype(G().template cast<J>());
  typename GJ::Tangent x;
  for (int i = 0; i < N; ++i) x[i] = J(x0[i], i);
  const auto back = GJ::exp(x).log();
  Eigen::Matrix<double, N, N> D;
  for (int r = 0; r < N; ++r) D.row(r) = back[r].v.transpose();
  CHECK((D - Eigen::Matrix<double, N, N>::Identity()).norm() < 1e-9);
  for (int r = 0; r < N; ++r) CHECK(std::abs(back[r].a - x0[r]) < 1e-12);
}

}  // namespace

TEST_CASE("ceres::Jet through SO3, SE3, Sim3") {
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 50; ++trial) {
    const double scale = trial == 0 ? 0.0 : (trial < 10 ? 1e-9 : 1.0);  // θ = 0 exactly, tiny, generic
    Sim3d::Tangent x;
    for (int i = 0; i < 7; ++i) x[i] = u(rng) * scale;
    const Eigen::Vector3d p(u(rng), u(rng), 2.0 + u(rng));
    check_act_jacobian<Sim3d, 7>(x, p);
    check_act_jacobian<SE3d, 6>(x.head<6>(), p);
    check_act_jacobian<SO3d, 3>(x.segment<3>(3), p);
    check_log_exp_is_identity<Sim3d, 7>(x);
    check_log_exp_is_identity<SE3d, 6>(x.head<6>());
    check_log_exp_is_identity<SO3d, 3>(x.segment<3>(3));
  }
}
