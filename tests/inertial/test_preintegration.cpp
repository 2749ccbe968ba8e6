// IMU preintegration (inertial/preintegration.hpp): the bias Jacobians and the covariance against central
// differences of re-integration, the first-order bias correction, closed forms for constant rates, the interval
// integration's knots and interpolation, and bad input (1000 seeded trials per property, float and double).
#include <doctest/doctest.h>

#include <random>
#include <string>
#include <vector>

#include "inertial/imu_case.hpp"
#include "rayslam/inertial/preintegration.hpp"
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
using Vec9 = Eigen::Matrix<S, 9, 1>;

template <class S>
ImuPreintegration<S> integrate_steps(const Steps<S>& st, const ImuBias<S>& bias) {
  ImuPreintegration<S> pre(test_noise(), bias);
  for (std::size_t k = 0; k < st.dt.size(); ++k) pre.integrate(st.gyro[k], st.accel[k], st.dt[k], st.mode);
  return pre;
}

/// [Log(ΔR_aᵀ ΔR_b), p_b − p_a, v_b − v_a]: the deltas' difference in the covariance's coordinates.
/// [a, b, c] (block assignment: gcc 12 misreads Eigen's comma initialiser of float 3-vectors as out of bounds).
template <class S>
Vec9<S> stack9(const Vec3<S>& a, const Vec3<S>& b, const Vec3<S>& c) {
  Vec9<S> v;
  v.template head<3>() = a;
  v.template segment<3>(3) = b;
  v.template tail<3>() = c;
  return v;
}

template <class S>
Vec9<S> delta_difference(const ImuPreintegration<S>& a, const ImuPreintegration<S>& b) {
  return stack9<S>(a.delta_R().inverse().compose(b.delta_R()).log(), b.delta_p() - a.delta_p(),
                   b.delta_v() - a.delta_v());
}

template <class D>
double relative(const Eigen::MatrixBase<D>& err, double scale) {
  return double(err.cwiseAbs().maxCoeff()) / scale;
}

template <class S>
double tol(double d, double f) {
  return sizeof(S) == 8 ? d : f;
}

}  // namespace

TEST_CASE_TEMPLATE("preintegration: the bias Jacobians equal central differences of re-integration", S, float,
                   double) {
  check_property(std::string("bias jacobian ") + (sizeof(S) == 8 ? "double" : "float"), 1000,
                 [](std::mt19937_64& rng, int) {
                   const Steps<S> st = random_steps<S>(rng, 2, 30);
                   const ImuBias<S> b = random_bias<S>(rng);
                   const ImuPreintegration<S> pre = integrate_steps(st, b);
                   const S h = sizeof(S) == 8 ? S(1e-5) : S(3e-2);
                   Eigen::Matrix<S, 9, 6> num;
                   for (int c = 0; c < 6; ++c) {
                     Eigen::Matrix<S, 6, 1> e = Eigen::Matrix<S, 6, 1>::Zero();
                     e[c] = h;
                     const auto plus = integrate_steps(st, ImuBias<S>::from_vector(b.vector() + e));
                     const auto minus = integrate_steps(st, ImuBias<S>::from_vector(b.vector() - e));
                     num.col(c) = (delta_difference(pre, plus) - delta_difference(pre, minus)) / (S(2) * h);
                   }
                   const double scale = std::max(1.0, double(pre.bias_jacobian().cwiseAbs().maxCoeff()));
                   return Trial{double(relative((num - pre.bias_jacobian()).eval(), scale)),
                                tol<S>(1e-7, 1e-3), "steps " + std::to_string(st.dt.size()) + (st.mode == ImuIntegration::midpoint ? " midpoint" : " euler")};
                 });
}

TEST_CASE_TEMPLATE("preintegration: the covariance is the sum of the readings' noise through the exact step Jacobians",
                   S, float, double) {
  // Σ = Σ_k (σ_a²/δt_k) G_a,k G_a,kᵀ + (σ_g²/δt_k) G_g,k G_g,kᵀ, G the central-difference derivative of the final
  // deltas with respect to the k-th step's readings.
  check_property(std::string("covariance ") + (sizeof(S) == 8 ? "double" : "float"), 1000,
                 [](std::mt19937_64& rng, int) {
                   const Steps<S> st = random_steps<S>(rng, 1, 12);
                   const ImuBias<S> b = random_bias<S>(rng);
                   const ImuPreintegration<S> pre = integrate_steps(st, b);
                   const ImuNoise nz = test_noise();
                   const S h = sizeof(S) == 8 ? S(1e-5) : S(3e-2);
                   Eigen::Matrix<S, 9, 9> cov = Eigen::Matrix<S, 9, 9>::Zero();
                   for (std::size_t k = 0; k < st.dt.size(); ++k) {
                     Eigen::Matrix<S, 9, 3> Ga, Gg;
                     for (int c = 0; c < 3; ++c) {
                       for (int which = 0; which < 2; ++which) {
                         Steps<S> plus = st, minus = st;
                         (which == 0 ? plus.accel[k] : plus.gyro[k])[c] += h;
                         (which == 0 ? minus.accel[k] : minus.gyro[k])[c] -= h;
                         const Vec9<S> col = (delta_difference(pre, integrate_steps(plus, b)) -
                                              delta_difference(pre, integrate_steps(minus, b))) /
                                             (S(2) * h);
                         (which == 0 ? Ga : Gg).col(c) = col;
                       }
                     }
                     cov += S(nz.accel_noise_density * nz.accel_noise_density) / st.dt[k] * Ga * Ga.transpose() +
                            S(nz.gyro_noise_density * nz.gyro_noise_density) / st.dt[k] * Gg * Gg.transpose();
                   }
                   const double scale = double(pre.covariance().cwiseAbs().maxCoeff());
                   return Trial{double(relative((cov - pre.covariance()).eval(), scale)), tol<S>(1e-7, 3e-3),
                                "steps " + std::to_string(st.dt.size()) + (st.mode == ImuIntegration::midpoint ? " midpoint" : " euler")};
                 });
}

TEST_CASE_TEMPLATE("preintegration: the bias correction is re-integration to first order, with its exact Jacobian",
                   S, float, double) {
  check_property(std::string("bias correction ") + (sizeof(S) == 8 ? "double" : "float"), 1000,
                 [](std::mt19937_64& rng, int) {
                   const Steps<S> st = random_steps<S>(rng, 2, 30);
                   const ImuBias<S> b = random_bias<S>(rng);
                   const ImuPreintegration<S> pre = integrate_steps(st, b);
                   std::normal_distribution<double> g(0, 1);
                   Eigen::Matrix<S, 6, 1> db;
                   for (int c = 0; c < 6; ++c) db[c] = S(1e-3 * g(rng));
                   const ImuBias<S> b2 = ImuBias<S>::from_vector(b.vector() + db);
                   // First order: the corrected deltas are within O(|δb|²) of the re-integrated ones.
                   const ImuPreintegration<S> again = integrate_steps(st, b2);
                   Eigen::Matrix<S, 9, 6> J;
                   const ImuDelta<S> d = pre.corrected(b2, &J);
                   const Vec9<S> e = stack9<S>(d.R.inverse().compose(again.delta_R()).log(), again.delta_p() - d.p,
                                               again.delta_v() - d.v);
                   const double second_order = double(e.cwiseAbs().maxCoeff());
                   // J (left perturbation of ΔR(b)) against central differences of corrected().
                   const S h = sizeof(S) == 8 ? S(1e-6) : S(1e-2);
                   Eigen::Matrix<S, 9, 6> num;
                   for (int c = 0; c < 6; ++c) {
                     Eigen::Matrix<S, 6, 1> u = Eigen::Matrix<S, 6, 1>::Zero();
                     u[c] = h;
                     const ImuDelta<S> dp = pre.corrected(ImuBias<S>::from_vector(b2.vector() + u));
                     const ImuDelta<S> dm = pre.corrected(ImuBias<S>::from_vector(b2.vector() - u));
                     num.col(c) = stack9<S>(dp.R.compose(d.R.inverse()).log() - dm.R.compose(d.R.inverse()).log(),
                                            dp.p - dm.p, dp.v - dm.v) /
                                  (S(2) * h);
                   }
                   const double jac = double(relative((num - J).eval(), std::max(1.0, double(J.cwiseAbs().maxCoeff()))));
                   const double scale = std::max(1.0, double(J.cwiseAbs().maxCoeff()));
                   return Trial{std::max(second_order / (scale * 1e-4), jac / tol<S>(1e-7, 2e-2)), 1.0,
                                "|δb| 1e-3: second-order term " + std::to_string(second_order) +
                                    ", Jacobian error " + std::to_string(jac)};
                 });
}

TEST_CASE_TEMPLATE("preintegration: the step's Exp and J_r equal SO(3)'s on every branch (series, longer series, sin/cos)",
                   S, float, double) {
  check_property(std::string("exp and J_r ") + (sizeof(S) == 8 ? "double" : "float"), 1000,
                 [](std::mt19937_64& rng, int) {
                   std::normal_distribution<double> g(0, 1);
                   std::uniform_real_distribution<double> lg(-9, std::log10(3.0));  // θ from 1e-9 to 3 rad
                   const Vec3<S> phi = (Vec3<double>(g(rng), g(rng), g(rng)).normalized() *
                                        std::pow(10.0, lg(rng))).template cast<S>();
                   Eigen::Matrix<S, 3, 3> Jr;
                   const lie::SO3<S> R = inertial::detail::exp_and_right_jacobian<S>(phi, &Jr);
                   const double eR = double((R.matrix() - lie::SO3<S>::exp(phi).matrix()).cwiseAbs().maxCoeff());
                   const double eJ =
                       double((Jr - lie::SO3<S>::right_jacobian(phi)).cwiseAbs().maxCoeff());
                   return Trial{std::max(eR, eJ), tol<S>(2e-15, 2e-6),
                                "theta " + std::to_string(double(phi.norm()))};
                 });
}

namespace {
/// Forster's recursion as written in preintegration.hpp's header, with dense 9×9 matrices: Σ ← A Σ Aᵀ + (σ_a²/δt)
/// B Bᵀ + (σ_g²/δt) C Cᵀ and J ← A J − [B, C], in the error state [δθ, δp, δv].
struct DenseForster {
  lie::SO3d R;
  Eigen::Vector3d p = Eigen::Vector3d::Zero(), v = Eigen::Vector3d::Zero();
  Eigen::Matrix<double, 9, 9> cov = Eigen::Matrix<double, 9, 9>::Zero();
  Eigen::Matrix<double, 9, 6> J = Eigen::Matrix<double, 9, 6>::Zero();

  void step(const Eigen::Vector3d& w, const Eigen::Vector3d& a, double dt, bool mid, const ImuNoise& nz) {
    using M3 = Eigen::Matrix3d;
    const M3 I = M3::Identity(), Rm = R.matrix();
    const M3 E = lie::SO3d::exp(w * dt).matrix(), Jr = lie::SO3d::right_jacobian(w * dt);
    const M3 Em = mid ? lie::SO3d::exp(0.5 * w * dt).matrix() : I;
    const M3 Jrm = lie::SO3d::right_jacobian(0.5 * w * dt);
    const Eigen::Vector3d am = Em * a;
    const M3 ahat = lie::SO3d::hat(am);
    Eigen::Matrix<double, 9, 9> A = Eigen::Matrix<double, 9, 9>::Identity();
    A.block<3, 3>(0, 0) = E.transpose();
    A.block<3, 3>(3, 0) = -0.5 * dt * dt * Rm * ahat;
    A.block<3, 3>(3, 6) = dt * I;
    A.block<3, 3>(6, 0) = -dt * Rm * ahat;
    Eigen::Matrix<double, 9, 3> B = Eigen::Matrix<double, 9, 3>::Zero(), C = Eigen::Matrix<double, 9, 3>::Zero();
    B.block<3, 3>(3, 0) = 0.5 * dt * dt * Rm * Em;
    B.block<3, 3>(6, 0) = dt * Rm * Em;
    C.block<3, 3>(0, 0) = dt * Jr;
    if (mid) {
      const M3 G = Rm * ahat * Em * Jrm;
      C.block<3, 3>(3, 0) = -0.25 * dt * dt * dt * G;
      C.block<3, 3>(6, 0) = -0.5 * dt * dt * G;
    }
    const double sa = nz.accel_noise_density * nz.accel_noise_density, sg = nz.gyro_noise_density * nz.gyro_noise_density;
    cov = (A * cov * A.transpose() + sa / dt * B * B.transpose() + sg / dt * C * C.transpose()).eval();
    Eigen::Matrix<double, 9, 6> BC;
    BC << B, C;
    J = (A * J - BC).eval();
    p += dt * v + 0.5 * dt * dt * Rm * am;
    v += dt * Rm * am;
    R = R.compose(lie::SO3d::exp(w * dt));
  }
};
}  // namespace

TEST_CASE("preintegration: over long intervals (to 40 s, kilometres of Δp) the recursion equals Forster's dense one") {
  // The step keeps the covariance and bias Jacobians in left error coordinates and reads them out through T; here
  // the read-out's cancellation (Δp × θ terms) is checked where it is largest, against the dense 9×9 recursion.
  check_property("long intervals against the dense recursion", 1000, [](std::mt19937_64& rng, int) {
    const Steps<double> st = random_steps<double>(rng, 20, 2000);
    const ImuBias<double> b = random_bias<double>(rng);
    const ImuPreintegration<double> pre = integrate_steps(st, b);
    DenseForster ref;
    for (std::size_t k = 0; k < st.dt.size(); ++k)
      ref.step(st.gyro[k] - b.gyro, st.accel[k] - b.accel, st.dt[k], st.mode == ImuIntegration::midpoint,
               test_noise());
    const double e_cov = relative((pre.covariance() - ref.cov).eval(), double(ref.cov.cwiseAbs().maxCoeff()));
    const double e_J =
        relative((pre.bias_jacobian() - ref.J).eval(), std::max(1.0, double(ref.J.cwiseAbs().maxCoeff())));
    const double e_p = (pre.delta_p() - ref.p).norm() / std::max(1.0, ref.p.norm());
    return Trial{std::max({e_cov, e_J, e_p}), 1e-10,
                 "steps " + std::to_string(st.dt.size()) + ", |Δp| " + std::to_string(ref.p.norm()) + " m" +
                     (st.mode == ImuIntegration::midpoint ? " midpoint" : " euler")};
  });
}

TEST_CASE_TEMPLATE("preintegration: constant rates integrate to their closed forms", S, float, double) {
  // ΔR = Exp(ωT) for constant ω with any step lengths; with ω = 0, Δv = aT and Δp = ½aT² exactly.
  check_property(std::string("constant rates ") + (sizeof(S) == 8 ? "double" : "float"), 1000,
                 [](std::mt19937_64& rng, int) {
                   std::normal_distribution<double> g(0, 1);
                   std::uniform_real_distribution<double> u(0.001, 0.01);
                   const Vec3<S> w(S(g(rng)), S(g(rng)), S(g(rng)));
                   const Vec3<S> a(S(3 * g(rng)), S(3 * g(rng)), S(3 * g(rng)));
                   ImuPreintegration<S> rot(test_noise()), lin(test_noise());
                   S T(0);
                   const int n = 1 + int(rng() % 200);
                   for (int k = 0; k < n; ++k) {
                     const S dt = S(u(rng));
                     rot.integrate(w, a, dt);
                     lin.integrate(Vec3<S>::Zero(), a, dt);
                     T += dt;
                   }
                   const double er = double(lie::SO3<S>::exp(w * T).inverse().compose(rot.delta_R()).log().norm());
                   const double ev = double((lin.delta_v() - a * T).norm() / (a.norm() * T));
                   const double ep = double((lin.delta_p() - S(0.5) * a * T * T).norm() / (a.norm() * T * T));
                   return Trial{std::max({er, ev, ep}), tol<S>(1e-12, 2e-4), "steps " + std::to_string(n)};
                 });
}

TEST_CASE("preintegration: interval ends are interpolated knots, and midpoint is exact for linear velocity") {
  // Samples every 5 ms with a ramp in the specific force and no rotation: the reading at t is linear.
  std::vector<ImuSample<double>> s;
  const Eigen::Vector3d a0(0.3, -9.6, 1.2), slope(2.0, 0.5, -1.0);
  for (int k = 0; k <= 40; ++k) {
    ImuSample<double> x;
    x.t = 100.0 + 0.005 * k;
    x.accel = a0 + slope * (0.005 * k);
    s.push_back(x);
  }
  const double t0 = 100.0123, t1 = 100.1777;  // not on samples
  auto exact_dv = [&](double ta, double tb) {
    return Eigen::Vector3d(a0 * (tb - ta) + 0.5 * slope * ((tb - 100) * (tb - 100) - (ta - 100) * (ta - 100)));
  };
  ImuIntervalOptions mid;
  mid.integration = ImuIntegration::midpoint;
  ImuPreintegration<double> m(test_noise());
  REQUIRE(m.integrate(s, t0, t1, mid) == Status::ok);
  CHECK((m.delta_v() - exact_dv(t0, t1)).norm() < 1e-13);
  CHECK(m.dt() == doctest::Approx(t1 - t0).epsilon(1e-14));
  CHECK(m.steps() == 34);  // 33 samples strictly inside, plus the two ends
  // Euler holds each reading: the same as stepping by hand with the interpolated first reading.
  ImuPreintegration<double> e(test_noise()), by_hand(test_noise());
  REQUIRE(e.integrate(s, t0, t1) == Status::ok);
  double t = t0;
  Eigen::Vector3d a = a0 + slope * (t0 - 100);
  for (int k = 0; k <= 40 && t < t1; ++k) {
    if (s[std::size_t(k)].t <= t0) continue;
    const double tn = std::min(s[std::size_t(k)].t, t1);
    by_hand.integrate(Eigen::Vector3d::Zero(), a, tn - t);
    a = s[std::size_t(k)].accel;
    t = tn;
  }
  if (t < t1) by_hand.integrate(Eigen::Vector3d::Zero(), a, t1 - t);
  CHECK((e.delta_v() - by_hand.delta_v()).norm() < 1e-13);
  CHECK((e.delta_p() - by_hand.delta_p()).norm() < 1e-13);
  CHECK((e.covariance() - by_hand.covariance()).norm() < 1e-15 * e.covariance().norm());
  CHECK((e.delta_v() - exact_dv(t0, t1)).norm() > 1e-6);  // first order: visibly off on a ramp
}

TEST_CASE("preintegration: two intervals split at a sample compose to the whole") {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> g(0, 1);
  std::vector<ImuSample<double>> s;
  for (int k = 0; k <= 60; ++k) {
    ImuSample<double> x;
    x.t = 0.005 * k;
    x.gyro = Eigen::Vector3d(g(rng), g(rng), g(rng));
    x.accel = Eigen::Vector3d(g(rng), g(rng), 9.81 + g(rng));
    s.push_back(x);
  }
  for (auto mode : {ImuIntegration::euler, ImuIntegration::midpoint}) {
    ImuIntervalOptions o;
    o.integration = mode;
    ImuPreintegration<double> a(test_noise()), b(test_noise()), whole(test_noise());
    REQUIRE(a.integrate(s, 0.0012, 0.1) == Status::ok);  // 0.1 is sample 20
    REQUIRE(b.integrate(s, 0.1, 0.2871) == Status::ok);
    REQUIRE(whole.integrate(s, 0.0012, 0.2871) == Status::ok);
    const lie::SO3d R = a.delta_R().compose(b.delta_R());
    const Eigen::Vector3d v = a.delta_v() + a.delta_R().matrix() * b.delta_v();
    const Eigen::Vector3d p = a.delta_p() + a.delta_v() * b.dt() + a.delta_R().matrix() * b.delta_p();
    CHECK(R.inverse().compose(whole.delta_R()).log().norm() < 1e-13);
    CHECK((v - whole.delta_v()).norm() < 1e-12);
    CHECK((p - whole.delta_p()).norm() < 1e-12);
  }
}

TEST_CASE("preintegration: bad input is an error or a status, and a failed interval leaves the deltas as they were") {
  ImuNoise bad = test_noise();
  bad.gyro_noise_density = 0;
  CHECK_THROWS_WITH_AS(ImuPreintegration<double>{bad}, doctest::Contains("must be finite and > 0"), Error);
  bad = test_noise();
  bad.accel_random_walk = -1;
  CHECK_THROWS_AS(ImuPreintegration<double>{bad}, Error);
  bad.accel_random_walk = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(ImuPreintegration<double>{bad}, Error);

  ImuPreintegration<double> pre(test_noise());
  const Eigen::Vector3d w(0.1, 0.2, 0.3), a(0, 0, 9.81), nan(std::numeric_limits<double>::quiet_NaN(), 0, 0);
  CHECK_THROWS_AS(pre.integrate(w, a, 0.0), Error);
  CHECK_THROWS_AS(pre.integrate(w, a, -0.01), Error);
  CHECK_THROWS_AS(pre.integrate(nan, a, 0.01), Error);
  CHECK_THROWS_AS(pre.integrate(w, nan, 0.01), Error);
  CHECK(pre.steps() == 0);

  std::vector<ImuSample<double>> s(11);
  for (int k = 0; k <= 10; ++k) s[std::size_t(k)].t = 0.01 * k, s[std::size_t(k)].accel = a, s[std::size_t(k)].gyro = w;
  REQUIRE(pre.integrate(s, 0.0, 0.05) == Status::ok);
  const ImuPreintegration<double> before = pre;
  auto unchanged = [&] {
    return pre.steps() == before.steps() && pre.dt() == before.dt() && pre.delta_p() == before.delta_p() &&
           pre.covariance() == before.covariance();
  };
  auto dup = s;
  dup[4].t = dup[3].t;
  CHECK_THROWS_WITH_AS(pre.integrate(dup, 0.05, 0.1), doctest::Contains("non-monotonic or duplicated"), Error);
  auto back = s;
  back[6].t = 0.01;
  CHECK_THROWS_WITH_AS(pre.integrate(back, 0.05, 0.1), doctest::Contains("IMU sample 6"), Error);
  auto nan_s = s;
  nan_s[5].gyro = nan;
  CHECK_THROWS_WITH_AS(pre.integrate(nan_s, 0.05, 0.1), doctest::Contains("IMU sample 5"), Error);
  CHECK_THROWS_AS(pre.integrate(s, 0.1, 0.1), Error);
  CHECK_THROWS_AS(pre.integrate(s, 0.1, 0.05), Error);
  CHECK(unchanged());

  CHECK(pre.integrate(nullptr, 0, 0.05, 0.1) == Status::data_gap);  // no samples
  auto gap = s;
  gap.erase(gap.begin() + 6, gap.begin() + 9);  // 0.05 → 0.09: 40 ms without a sample
  ImuIntervalOptions o;
  o.max_gap = 0.02;
  CHECK(pre.integrate(gap, 0.05, 0.1, o) == Status::data_gap);
  CHECK(pre.integrate(s, 0.05, 0.13, o) == Status::data_gap);   // the last sample is 30 ms before the end
  CHECK(pre.integrate(s, -0.03, 0.05, o) == Status::data_gap);  // the first is 30 ms after the start
  CHECK(pre.integrate(s, 0.05, 0.115, o) == Status::ok);        // 15 ms past the last sample: held
  const ImuPreintegration<double> held = pre;
  pre = before;
  o.gyro_range = 0.3;  // the z rate sits at the range
  CHECK(pre.integrate(s, 0.05, 0.1, o) == Status::saturated);
  o.gyro_range = 1.0;
  o.accel_range = 9.0;
  CHECK(pre.integrate(s, 0.05, 0.1, o) == Status::saturated);
  CHECK(unchanged());
  CHECK(held.steps() == before.steps() + 6);
}
