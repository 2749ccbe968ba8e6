#pragma once
/// \file preintegration.hpp
/// On-manifold IMU preintegration between two keyframes (Forster, Carlone, Dellaert, Scaramuzza, "On-Manifold
/// Preintegration for Real-Time Visual-Inertial Odometry", T-RO 2017).
///
/// With ω = ω̃ − b̂_g and a = ã − b̂_a over a step of length δt (the bias estimate b̂ fixed while integrating):
///   ΔR ← ΔR·Exp(ω δt),   Δv ← Δv + ΔR·a δt,   Δp ← Δp + Δv δt + ½ ΔR·a δt²                       (eq. 35)
/// The error state [δθ, δp, δv] (imu_types.hpp) moves through the step as x ← A x + B η_a + C η_g, with
///   A = [[Eᵀ, 0, 0], [−½δt² ΔR a^, I, δt I], [−δt ΔR a^, 0, I]],  E = Exp(ω δt),
///   B = [0; ½δt² ΔR; δt ΔR],  C = [J_r(ω δt) δt; 0; 0],
/// so the covariance is Σ ← A Σ Aᵀ + (σ_a²/δt) B Bᵀ + (σ_g²/δt) C Cᵀ (continuous densities made discrete), and the
/// bias Jacobians ∂Δ/∂b follow the same recursion, J ← A J − [B, C] (eqs. 62-63 and Appendix B). A bias change δb
/// then corrects the deltas to first order without re-integration (eq. 44):
///   ΔR(b) = ΔR·Exp(J_θ,bg δb_g),   Δp(b) = Δp + J_p,b δb,   Δv(b) = Δv + J_v,b δb.
///
/// Midpoint steps (ImuIntegration::midpoint) take the reading at the step's middle and rotate it by the rotation
/// there, ΔR·E_m with E_m = Exp(½ω δt) (second order in δt for a turning body): a becomes E_m a in A and in the means,
/// B gains the factor E_m, and C gains position and velocity rows −(¼δt³, ½δt²)·ΔR E_m a^ J_r(½ω δt).
///
/// GTSAM's ManifoldPreintegration integrates the same means (euler steps); it keeps the covariance of the position and velocity
/// rows in the frame of ΔR instead of the first keyframe's, Σ_gtsam = D Σ Dᵀ with D = diag(I, ΔRᵀ, ΔRᵀ).
#include <algorithm>
#include <cstddef>
#include <limits>
#include <vector>

#include <Eigen/Core>

#include "rayslam/core/error.hpp"
#include "rayslam/core/hd.hpp"
#include "rayslam/core/scalar.hpp"
#include "rayslam/core/status.hpp"
#include "rayslam/inertial/imu_types.hpp"
#include "rayslam/lie/so3.hpp"

namespace rayslam {
namespace inertial {

/// How an interval's samples become per-step measurements.
enum class ImuIntegration {
  euler,     ///< zero-order hold: a sample's reading holds until the next sample (GTSAM's integrateMeasurement)
  midpoint,  ///< each step uses the reading at its middle (the mean of its two ends) at the rotation there
};

struct ImuIntervalOptions {
  ImuIntegration integration = ImuIntegration::euler;
  double max_gap = 0.1;  ///< s: longest allowed time between two samples, or between an interval end and a sample
  double gyro_range = std::numeric_limits<double>::infinity();   ///< rad/s: |reading| at or above this is clipped
  double accel_range = std::numeric_limits<double>::infinity();  ///< m/s²
};

/// The bias-corrected deltas: ΔR(b), Δp(b), Δv(b) over dt seconds.
template <class S>
struct ImuDelta {
  lie::SO3<S> R;
  Eigen::Matrix<S, 3, 1> p = Eigen::Matrix<S, 3, 1>::Zero();
  Eigen::Matrix<S, 3, 1> v = Eigen::Matrix<S, 3, 1>::Zero();
  S dt = S(0);
};

namespace detail {
/// Exp(φ) and J_r(φ) from one sin/cos pair: J_r = I − b φ^ + c φ^², b = (1−cos θ)/θ² = 2(sin(θ/2)/θ)²,
/// c = (θ − sin θ)/θ³ (its Taylor series below θ = 0.5, where the closed form would cancel).
template <class S>
RAYSLAM_HD inline lie::SO3<S> exp_and_right_jacobian(const Eigen::Matrix<S, 3, 1>& phi, Eigen::Matrix<S, 3, 3>* Jr) {
  const S t2 = phi.squaredNorm();
  S hs, ch;  // sin(θ/2)/θ, cos(θ/2)
  if (t2 < sm::sqrt(sm::epsilon<S>())) {
    hs = S(0.5) - t2 / S(48) + t2 * t2 / S(3840);
    ch = S(1) - t2 / S(8) + t2 * t2 / S(384);
  } else {
    const S t = sm::sqrt(t2);
    hs = sm::sin(t / S(2)) / t;
    ch = sm::cos(t / S(2));
  }
  const S b = S(2) * hs * hs;
  S c;
  if (t2 < S(0.25)) {  // Σ (−1)^k θ^{2k}/(2k+3)!, 8 terms: < 1e-19 relative at θ = 0.5
    const S k[8] = {S(1.0 / 6.0),           S(-1.0 / 120.0),          S(1.0 / 5040.0),
                    S(-1.0 / 362880.0),     S(1.0 / 39916800.0),      S(-1.0 / 6227020800.0),
                    S(1.0 / 1307674368000.0), S(-1.0 / 355687428096000.0)};
    c = k[7];
    for (int i = 6; i >= 0; --i) c = k[i] + t2 * c;
  } else {
    c = (S(1) - S(2) * hs * ch) / t2;  // sin θ/θ = 2 hs ch
  }
  const Eigen::Matrix<S, 3, 3> P = lie::details::hat3(phi);
  *Jr = Eigen::Matrix<S, 3, 3>::Identity() - b * P + c * (P * P);
  return lie::SO3<S>::from_params_unchecked(hs * phi.x(), hs * phi.y(), hs * phi.z(), ch);
}
/// A·B for 3×3 matrices, written out so that it inlines (Eigen's product kernel is an out-of-line call at -O3 here,
/// and the step is a dozen of them).
template <class S>
RAYSLAM_HD inline Eigen::Matrix<S, 3, 3> mul3(const Eigen::Matrix<S, 3, 3>& A, const Eigen::Matrix<S, 3, 3>& B) {
  Eigen::Matrix<S, 3, 3> C;
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 3; ++i) C(i, j) = A(i, 0) * B(0, j) + A(i, 1) * B(1, j) + A(i, 2) * B(2, j);
  return C;
}
}  // namespace detail

/// Preintegrated IMU measurements between two keyframes, with their covariance and bias Jacobians.
template <class S>
class ImuPreintegration {
 public:
  using Scalar = S;
  using Vec3 = Eigen::Matrix<S, 3, 1>;
  using Mat3 = Eigen::Matrix<S, 3, 3>;
  using Mat9 = Eigen::Matrix<S, 9, 9>;
  using Mat96 = Eigen::Matrix<S, 9, 6>;

  ImuPreintegration() = default;
  /// Throws rayslam::Error for non-positive or non-finite noise densities or a non-finite bias.
  explicit ImuPreintegration(const ImuNoise& noise, const ImuBias<S>& bias_hat = {}) : noise_(noise) {
    noise_.check("ImuPreintegration");
    reset(bias_hat);
  }

  /// Empties the deltas and sets the bias they are integrated with (re-integration at a new linearisation point).
  void reset(const ImuBias<S>& bias_hat) {
    RAYSLAM_CHECK(sm::all_finite(bias_hat.vector()), "ImuPreintegration::reset: non-finite bias");
    bias_hat_ = bias_hat;
    dt_ = S(0);
    R_ = lie::SO3<S>();
    p_.setZero();
    v_.setZero();
    cov_.setZero();
    J_.setZero();
    steps_ = 0;
  }

  /// One step of dt seconds: euler holds the readings over it, midpoint takes them as the readings at its middle.
  /// Throws rayslam::Error for non-finite readings or dt ≤ 0.
  void integrate(const Vec3& gyro, const Vec3& accel, S dt, ImuIntegration mode = ImuIntegration::euler) {
    RAYSLAM_CHECK(sm::isfinite(dt) && dt > S(0), "ImuPreintegration::integrate: dt must be finite and > 0, got " << dt);
    RAYSLAM_CHECK(sm::all_finite(gyro) && sm::all_finite(accel),
                  "ImuPreintegration::integrate: non-finite reading (gyro " << gyro.transpose() << ", accel "
                                                                           << accel.transpose() << ")");
    step(gyro, accel, dt, mode);
  }

  /// Integrates the samples over [t_begin, t_end]: readings are linear between samples and held beyond the first and
  /// last, the ends are knots beside the samples strictly inside (ImuIntegration says how a step's reading is
  /// formed). The samples may be a whole recording (they are found by bisection); those around the interval must be
  /// finite and strictly increasing in time, and t_end > t_begin (else rayslam::Error, naming the sample). Returns data_gap (no samples, or two knots further apart than max_gap with no sample between, or
  /// an end further than max_gap from every sample) or saturated (a used sample at its sensor's range); on any
  /// status but ok the deltas are left as they were.
  Status integrate(const ImuSample<S>* samples, std::size_t n, double t_begin, double t_end,
                   const ImuIntervalOptions& opt = {}) {
    RAYSLAM_CHECK(std::isfinite(t_begin) && std::isfinite(t_end) && t_end > t_begin,
                  "ImuPreintegration::integrate: need finite t_begin < t_end, got [" << t_begin << ", " << t_end
                                                                                      << "]");
    RAYSLAM_CHECK(opt.max_gap > 0.0 && opt.gyro_range > 0.0 && opt.accel_range > 0.0,
                  "ImuPreintegration::integrate: max_gap and the sensor ranges must be > 0");
    RAYSLAM_CHECK(n == 0 || samples, "ImuPreintegration::integrate: null samples");
    if (n == 0) return Status::data_gap;
    // The samples that shape the readings on [t_begin, t_end]: from the last at or before t_begin to the first at
    // or after t_end, found by bisection (a long buffer costs log n per interval); those and one either side are
    // checked for finite values and increasing times.
    const ImuSample<S>* first_after = std::upper_bound(samples, samples + n, t_begin,
                                                       [](double t, const ImuSample<S>& x) { return t < x.t; });
    const ImuSample<S>* first_at_end = std::lower_bound(samples, samples + n, t_end,
                                                        [](const ImuSample<S>& x, double t) { return x.t < t; });
    std::size_t lo = first_after == samples ? 0 : std::size_t(first_after - samples) - 1;
    std::size_t hi = first_at_end == samples + n ? n - 1 : std::size_t(first_at_end - samples);
    lo = std::min(lo, hi);
    for (std::size_t k = lo == 0 ? 0 : lo - 1; k < std::min(n, hi + 2); ++k) {
      const ImuSample<S>& s = samples[k];
      RAYSLAM_CHECK(std::isfinite(s.t) && sm::all_finite(s.gyro) && sm::all_finite(s.accel),
                    "ImuPreintegration::integrate: IMU sample " << k << " (t = " << s.t << ") is not finite");
      RAYSLAM_CHECK(k == 0 || s.t > samples[k - 1].t,
                    "ImuPreintegration::integrate: IMU sample " << k << " at t = " << s.t
                                                                << " is not after sample " << k - 1 << " at t = "
                                                                << samples[k - 1].t << " (non-monotonic or duplicated)");
    }
    if (samples[lo].t > t_begin && samples[lo].t - t_begin > opt.max_gap) return Status::data_gap;
    if (samples[hi].t < t_end && t_end - samples[hi].t > opt.max_gap) return Status::data_gap;
    for (std::size_t k = lo; k < hi; ++k)
      if (samples[k + 1].t - samples[k].t > opt.max_gap) return Status::data_gap;
    for (std::size_t k = lo; k <= hi; ++k)
      if (samples[k].gyro.cwiseAbs().maxCoeff() >= S(opt.gyro_range) ||
          samples[k].accel.cwiseAbs().maxCoeff() >= S(opt.accel_range))
        return Status::saturated;

    auto reading = [&](double t, Vec3& g, Vec3& a) {  // linear between samples, held outside them
      if (t <= samples[lo].t) {
        g = samples[lo].gyro, a = samples[lo].accel;
        return;
      }
      std::size_t k = lo;
      while (k < hi && samples[k + 1].t < t) ++k;
      if (k == hi) {
        g = samples[hi].gyro, a = samples[hi].accel;
        return;
      }
      const S u = S((t - samples[k].t) / (samples[k + 1].t - samples[k].t));
      g = samples[k].gyro + u * (samples[k + 1].gyro - samples[k].gyro);
      a = samples[k].accel + u * (samples[k + 1].accel - samples[k].accel);
    };
    ImuPreintegration next = *this;
    double t0 = t_begin;
    Vec3 g0, a0;
    reading(t0, g0, a0);
    std::size_t k = lo;
    while (k <= hi && samples[k].t <= t_begin) ++k;
    while (t0 < t_end) {
      const bool inner = k <= hi && samples[k].t < t_end;
      const double t1 = inner ? samples[k].t : t_end;
      Vec3 g1, a1;
      if (inner) {
        g1 = samples[k].gyro, a1 = samples[k].accel;
        ++k;
      } else {
        reading(t1, g1, a1);
      }
      if (opt.integration == ImuIntegration::euler)
        next.step(g0, a0, S(t1 - t0), ImuIntegration::euler);
      else
        next.step(S(0.5) * (g0 + g1), S(0.5) * (a0 + a1), S(t1 - t0), ImuIntegration::midpoint);
      t0 = t1, g0 = g1, a0 = a1;
    }
    *this = next;
    return Status::ok;
  }
  Status integrate(const std::vector<ImuSample<S>>& samples, double t_begin, double t_end,
                   const ImuIntervalOptions& opt = {}) {
    return integrate(samples.data(), samples.size(), t_begin, t_end, opt);
  }

  /// One step without the argument checks (device-callable; the readings must be finite and dt > 0).
  RAYSLAM_HD void step(const Vec3& gyro, const Vec3& accel, S dt, ImuIntegration mode) {
    const auto mul = [](const Mat3& A, const Mat3& B) { return detail::mul3<S>(A, B); };
    const Vec3 a = accel - bias_hat_.accel;
    const Vec3 w = gyro - bias_hat_.gyro;
    Mat3 Jr;
    const lie::SO3<S> dR = detail::exp_and_right_jacobian<S>(w * dt, &Jr);
    const Mat3 E = dR.matrix(), Et = E.transpose();
    const Mat3 R = R_.matrix();
    const bool mid = mode == ImuIntegration::midpoint;
    Mat3 Jrm = Mat3::Identity(), Em = Mat3::Identity();
    if (mid) Em = detail::exp_and_right_jacobian<S>(S(0.5) * dt * w, &Jrm).matrix();
    const Vec3 am = mid ? Vec3(Em * a) : a;        // the reading in the frame it acts in
    const Vec3 Ra = R * am;
    const Mat3 M = mul(R, lie::details::hat3(am));  // ΔR (E_m a)^ = ΔR E_m a^ E_mᵀ
    const Mat3 RE = mid ? mul(R, Em) : R;           // B's rotation
    const Mat3 G = mid ? mul(mul(M, Em), Jrm) : Mat3::Zero();  // ΔR E_m a^ J_r(½ω δt): the midpoint's C rows
    const S h = S(0.5) * dt * dt;
    // J ← A J − [B, C]; the accelerometer columns have no θ rows. The p and v rows use the old θ rows.
    {
      const Mat3 Jtg = J_.template block<3, 3>(0, 3);
      const Mat3 MJ = mul(M, Jtg);
      J_.template block<3, 3>(3, 0) += dt * J_.template block<3, 3>(6, 0) - h * RE;
      J_.template block<3, 3>(6, 0) -= dt * RE;
      J_.template block<3, 3>(3, 3) += dt * J_.template block<3, 3>(6, 3) - h * MJ;
      J_.template block<3, 3>(6, 3) -= dt * MJ;
      if (mid) {
        J_.template block<3, 3>(3, 3) += S(0.5) * h * dt * G;
        J_.template block<3, 3>(6, 3) += h * G;
      }
      J_.template block<3, 3>(0, 3) = mul(Et, Jtg) - dt * Jr;
    }
    // Σ ← A Σ Aᵀ on the 3×3 blocks of the upper triangle: Y = A Σ, then Σ' = Y Aᵀ.
    {
      const Mat3 Ptt = cov_.template block<3, 3>(0, 0), Ptp = cov_.template block<3, 3>(0, 3),
                 Ptv = cov_.template block<3, 3>(0, 6), Ppp = cov_.template block<3, 3>(3, 3),
                 Ppv = cov_.template block<3, 3>(3, 6), Pvv = cov_.template block<3, 3>(6, 6);
      const Mat3 MPtt = mul(M, Ptt), MPtp = mul(M, Ptp), MPtv = mul(M, Ptv);
      const Mat3 Ytt = mul(Et, Ptt), Ytp = mul(Et, Ptp), Ytv = mul(Et, Ptv);
      const Mat3 Ypt = Ptp.transpose() + dt * Ptv.transpose() - h * MPtt;
      const Mat3 Ypp = Ppp + dt * Ppv.transpose() - h * MPtp;
      const Mat3 Ypv = Ppv + dt * Pvv - h * MPtv;
      const Mat3 Yvt = Ptv.transpose() - dt * MPtt;
      const Mat3 Yvv = Pvv - dt * MPtv;
      const Mat3 Mt = M.transpose();
      const Mat3 YttMt = mul(Ytt, Mt);
      Mat3 Ntt = mul(Ytt, E), Ntp = Ytp + dt * Ytv - h * YttMt, Ntv = Ytv - dt * YttMt;
      const Mat3 YptMt = mul(Ypt, Mt);
      Mat3 Npp = Ypp + dt * Ypv - h * YptMt, Npv = Ypv - dt * YptMt;
      Mat3 Nvv = Yvv - dt * mul(Yvt, Mt);
      // (σ²/δt)·B Bᵀ with ΔR ΔRᵀ = I, and (σ²/δt)·C Cᵀ, written as σ²·δt·(…) so a tiny δt cannot overflow.
      const S qa = S(noise_.accel_noise_density * noise_.accel_noise_density) * dt;
      const S qg = S(noise_.gyro_noise_density * noise_.gyro_noise_density) * dt;
      Ntt += qg * mul(Jr, Mat3(Jr.transpose()));
      if (mid) {  // (σ²/δt) C Cᵀ = σ² δt c cᵀ with c = C/δt = [J_r; −¼δt² G; −½δt G]
        const Mat3 cp = -S(0.5) * h * G, cv = -S(0.5) * dt * G;
        const Mat3 cpT = cp.transpose(), cvT = cv.transpose();
        Ntp += qg * mul(Jr, cpT);
        Ntv += qg * mul(Jr, cvT);
        Npp += qg * mul(cp, cpT);
        Npv += qg * mul(cp, cvT);
        Nvv += qg * mul(cv, cvT);
      }
      Npp.diagonal().array() += qa * S(0.25) * dt * dt;
      Npv.diagonal().array() += qa * S(0.5) * dt;
      Nvv.diagonal().array() += qa;
      const Mat3 Stt = S(0.5) * (Ntt + Ntt.transpose()), Spp = S(0.5) * (Npp + Npp.transpose()),
                 Svv = S(0.5) * (Nvv + Nvv.transpose());
      cov_.template block<3, 3>(0, 0) = Stt;
      cov_.template block<3, 3>(0, 3) = Ntp;
      cov_.template block<3, 3>(0, 6) = Ntv;
      cov_.template block<3, 3>(3, 3) = Spp;
      cov_.template block<3, 3>(3, 6) = Npv;
      cov_.template block<3, 3>(6, 6) = Svv;
      cov_.template block<3, 3>(3, 0) = Ntp.transpose();
      cov_.template block<3, 3>(6, 0) = Ntv.transpose();
      cov_.template block<3, 3>(6, 3) = Npv.transpose();
    }
    // The means (eq. 35).
    p_ += dt * v_ + h * Ra;
    v_ += dt * Ra;
    R_ = R_.compose(dR);
    if ((++steps_ & 63) == 0) R_.normalize();
    dt_ += dt;
  }

  /// The deltas corrected to first order for the bias b (eq. 44). J_delta_b (optional) is their Jacobian with
  /// respect to b, rows [θ, p, v] with the rotation row a left perturbation of ΔR(b) (the library's convention),
  /// columns [accel, gyro].
  RAYSLAM_HD ImuDelta<S> corrected(const ImuBias<S>& b, Mat96* J_delta_b = nullptr) const {
    const Vec3 dba = b.accel - bias_hat_.accel, dbg = b.gyro - bias_hat_.gyro;
    ImuDelta<S> d;
    Mat3 Jr;
    const Mat3 Jtg = J_.template block<3, 3>(0, 3);
    d.R = R_.compose(detail::exp_and_right_jacobian<S>(Jtg * dbg, &Jr));
    d.p = p_ + J_.template block<3, 3>(3, 0) * dba + J_.template block<3, 3>(3, 3) * dbg;
    d.v = v_ + J_.template block<3, 3>(6, 0) * dba + J_.template block<3, 3>(6, 3) * dbg;
    d.dt = dt_;
    if (J_delta_b) {
      *J_delta_b = J_;
      // ΔR(b + ε) = ΔR(b)·Exp(J_r J_θ,bg ε) = Exp(ΔR(b) J_r J_θ,bg ε)·ΔR(b).
      J_delta_b->template block<3, 3>(0, 3) = d.R.matrix() * Jr * Jtg;
    }
    return d;
  }

  /// The state at the second keyframe that the deltas predict from x_i for bias b and world gravity g (eq. 38).
  RAYSLAM_HD NavState<S> predict(const NavState<S>& x_i, const ImuBias<S>& b, const Vec3& gravity) const {
    const ImuDelta<S> d = corrected(b);
    const Mat3 Ri = x_i.pose.rotation_matrix();
    const Vec3 pi = x_i.pose.translation();
    NavState<S> x_j;
    x_j.pose = lie::SE3<S>(x_i.pose.so3().compose(d.R), pi + d.dt * x_i.velocity + S(0.5) * d.dt * d.dt * gravity +
                                                            Ri * d.p);
    x_j.velocity = x_i.velocity + d.dt * gravity + Ri * d.v;
    return x_j;
  }

  RAYSLAM_HD S dt() const { return dt_; }
  RAYSLAM_HD int steps() const { return steps_; }
  RAYSLAM_HD const lie::SO3<S>& delta_R() const { return R_; }
  RAYSLAM_HD const Vec3& delta_p() const { return p_; }
  RAYSLAM_HD const Vec3& delta_v() const { return v_; }
  /// Covariance of the deltas' error [δθ, δp, δv] (9×9).
  RAYSLAM_HD const Mat9& covariance() const { return cov_; }
  /// ∂[θ, p, v]/∂[b_a, b_g] at the integration bias (the θ row a right perturbation of ΔR, as in eq. 44).
  RAYSLAM_HD const Mat96& bias_jacobian() const { return J_; }
  RAYSLAM_HD const ImuBias<S>& bias_hat() const { return bias_hat_; }
  const ImuNoise& noise() const { return noise_; }

 private:
  ImuNoise noise_;
  ImuBias<S> bias_hat_;
  S dt_ = S(0);
  lie::SO3<S> R_;
  Vec3 p_ = Vec3::Zero();
  Vec3 v_ = Vec3::Zero();
  Mat9 cov_ = Mat9::Zero();
  Mat96 J_ = Mat96::Zero();
  int steps_ = 0;
};

}  // namespace inertial
}  // namespace rayslam
