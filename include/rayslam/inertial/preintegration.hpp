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
/// The recursions run in left error coordinates, where the step's transition is a pure time shift. With the deltas as
/// X = (ΔR, Δp, Δv), a step is X' = Γ(X)·U (Γ(R, p, v) = (R, p + δt v, v), an automorphism of SE₂(3), and U the
/// step's own increment), so the left error ξ of X = Exp(ξ)·X̂ moves as ξ' = G ξ + (input), G = [[I,0,0],[0,I,δt I],
/// [0,0,I]]. The error above relates to it by x = T ξ, T = [[ΔRᵀ,0,0],[−Δp^,I,0],[−Δv^,0,I]], and T'⁻¹ A T = G exactly,
/// so the step keeps W = cov(ξ):
///   W ← G W Gᵀ + (σ_a²/δt) B Bᵀ + σ_g² δt ℓ ℓᵀ,   ℓ = T'⁻¹ C/δt = [K; Δp'^ K; Δv'^ K] (+ C's midpoint rows),
/// K = ΔR' J_r(ω δt) (T'⁻¹ leaves B unchanged: its θ rows are zero, and B Bᵀ's blocks are multiples of I since
/// ΔR ΔRᵀ = I). For euler steps ℓ ℓᵀ is a scalar part and a rank-one part: K Kᵀ = s I + t u uᵀ (u = ΔR' ω δt,
/// step_math.hpp), so ℓ ℓᵀ = s M Mᵀ + t m mᵀ with M = [I; Δp'^; Δv'^] and m = M u. The bias Jacobian keeps its
/// gyroscope θ rows as Λ_θ = ∂ξ_θ/∂b_g (Λ_θ ← Λ_θ − δt K) and its p and v rows in x's coordinates, where the cross
/// terms of T collapse to (ΔR a)^ Λ_θ (see step()). covariance() = T W Tᵀ is formed when asked for. A step is then
/// about 500 flops instead of the ≈ 900 of A Σ Aᵀ and A J, with the same values to rounding.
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
#include "rayslam/inertial/step_math.hpp"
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
    Rm_.setIdentity();
    p_.setZero();
    v_.setZero();
    Wtt_.setZero(), Wtp_.setZero(), Wtv_.setZero(), Wpp_.setZero(), Wpv_.setZero(), Wvv_.setZero();
    Jpa_.setZero(), Jva_.setZero(), Ltg_.setZero(), Jpg_.setZero(), Jvg_.setZero();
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
    if (mode == ImuIntegration::midpoint)
      step_as<true>(gyro, accel, dt);
    else
      step_as<false>(gyro, accel, dt);
  }

 private:
  template <bool mid>
  RAYSLAM_HD void step_as(const Vec3& gyro, const Vec3& accel, S dt) {
    using detail::cross_columns;
    using detail::mul3;
    using detail::mul3t;
    const Vec3 a = accel - bias_hat_.accel;
    const Vec3 w = gyro - bias_hat_.gyro;
    Mat3 Jr;
    detail::RightJacobianCoeffs<S> jc;
    const Vec3 phi = w * dt;
    const lie::SO3<S> dR = detail::exp_and_right_jacobian<S>(phi, &Jr, &jc);
    const Mat3& R = Rm_;  // ΔR before the step
    Vec3 am = a;          // the reading in the frame it acts in
    Mat3 RE = R, G = Mat3::Zero();  // B's rotation; the midpoint's C rows ΔR E_m a^ J_r(½ω δt)
    if constexpr (mid) {
      Mat3 Jrm;
      const Mat3 Em = detail::exp_and_right_jacobian<S>(S(0.5) * dt * w, &Jrm).matrix();
      am = Em * a;
      RE = mul3(R, Em);
      G = mul3(mul3(mul3(R, lie::details::hat3(am)), Em), Jrm);
    }
    const Vec3 Ra = R * am;
    const S h = S(0.5) * dt * dt;
    // The bias Jacobian's p and v rows (kept in the error x's coordinates, below) take (ΔR a)^ Λ_θ at the old Λ_θ.
    const Mat3 RaL = cross_columns<S>(Ra, Ltg_);
    // The means (eq. 35).
    p_ += dt * v_ + h * Ra;
    v_ += dt * Ra;
    R_ = R_.compose(dR);
    if ((++steps_ & 63) == 0) R_.normalize();
    Rm_ = R_.matrix();
    dt_ += dt;
    // ℓ = T'⁻¹ C/δt at the new deltas: [K; Δp'^ K; Δv'^ K] (+ the midpoint's rows).
    const Mat3 K = mul3(Rm_, Jr);
    // The step's noise in ξ, (σ_a²/δt) B Bᵀ + σ_g² δt ℓ ℓᵀ, by blocks (written with σ²·δt so a tiny δt cannot
    // overflow).
    const S qa = S(noise_.accel_noise_density * noise_.accel_noise_density) * dt;
    const S qg = S(noise_.gyro_noise_density * noise_.gyro_noise_density) * dt;
    Mat3 Qtt, Qtp, Qtv, Qpp, Qpv, Qvv;
    if constexpr (mid) {
      const Mat3 lp = cross_columns<S>(p_, K) - (S(0.5) * h) * G, lv = cross_columns<S>(v_, K) - (S(0.5) * dt) * G;
      Qtt = qg * mul3t(K, K), Qtp = qg * mul3t(K, lp), Qtv = qg * mul3t(K, lv);
      Qpp = qg * mul3t(lp, lp), Qpv = qg * mul3t(lp, lv), Qvv = qg * mul3t(lv, lv);
    } else {
      // Euler steps: ℓ = M K with M = [I; Δp'^; Δv'^], and K Kᵀ = ΔR' J_r J_rᵀ ΔR'ᵀ = s I + t u uᵀ with u = ΔR' φ
      // (step_math.hpp), so ℓℓᵀ = s M Mᵀ + t m mᵀ with m = M u, and M Mᵀ's blocks are I, −p^, −v^, |p|² I − ppᵀ,
      // (p·v) I − v pᵀ, |v|² I − v vᵀ (a^ b^ = b aᵀ − (a·b) I): rank-one terms instead of six 3×3 products.
      using detail::outer_scaled;
      const S qs = qg * jc.gram_identity(), qt = qg * jc.gram_outer();
      const Vec3 u = Rm_ * phi, mp = p_.cross(u), mv = v_.cross(u);
      Qtt = outer_scaled(qt, u, u), Qtp = outer_scaled(qt, u, mp) - qs * lie::details::hat3(p_);
      Qtv = outer_scaled(qt, u, mv) - qs * lie::details::hat3(v_);
      Qpp = outer_scaled(qt, mp, mp) - outer_scaled(qs, p_, p_);
      Qpv = outer_scaled(qt, mp, mv) - outer_scaled(qs, v_, p_);
      Qvv = outer_scaled(qt, mv, mv) - outer_scaled(qs, v_, v_);
      Qtt.diagonal().array() += qs;
      Qpp.diagonal().array() += qs * p_.squaredNorm();
      Qpv.diagonal().array() += qs * p_.dot(v_);
      Qvv.diagonal().array() += qs * v_.squaredNorm();
    }
    Qpp.diagonal().array() += qa * S(0.25) * dt * dt;
    Qpv.diagonal().array() += qa * S(0.5) * dt;
    Qvv.diagonal().array() += qa;
    // W ← G W Gᵀ + Q: the p rows gain δt × the v rows (p uses the old pv and vv). Each block is written once per step
    // (a block read right after a partial write stalls on store forwarding).
    Wpp_ += dt * (Wpv_ + Wpv_.transpose()) + (dt * dt) * Wvv_ + Qpp;
    Wpv_ += dt * Wvv_ + Qpv;
    Wtp_ += dt * Wtv_ + Qtp;
    Wtt_ += Qtt, Wtv_ += Qtv, Wvv_ += Qvv;
    // L ← G L − [B, δt ℓ] for the θ rows (Λ_θ); the p and v rows of the gyroscope columns in x = T ξ coordinates,
    // J_pg = L_pg − Δp^ Λ_θ and J_vg = L_vg − Δv^ Λ_θ, where the step's cross terms collapse to (ΔR a)^ Λ_θ:
    //   J_pg ← J_pg + δt J_vg − ½δt² (ΔR a)^ Λ_θ,   J_vg ← J_vg − δt (ΔR a)^ Λ_θ   (+ the midpoint's C rows);
    // the accelerometer columns have no θ rows, so both coordinates agree there.
    Jpa_ += dt * Jva_ - h * RE;
    Jva_ -= dt * RE;
    Jpg_ += dt * Jvg_ - h * RaL;
    Jvg_ -= dt * RaL;
    if constexpr (mid) Jpg_ += (S(0.5) * h * dt) * G, Jvg_ += (S(0.5) * dt * dt) * G;
    Ltg_ -= dt * K;
  }

 public:
  /// The deltas corrected to first order for the bias b (eq. 44). J_delta_b (optional) is their Jacobian with
  /// respect to b, rows [θ, p, v] with the rotation row a left perturbation of ΔR(b) (the library's convention),
  /// columns [accel, gyro].
  RAYSLAM_HD ImuDelta<S> corrected(const ImuBias<S>& b, Mat96* J_delta_b = nullptr) const {
    const Vec3 dba = b.accel - bias_hat_.accel, dbg = b.gyro - bias_hat_.gyro;
    ImuDelta<S> d;
    Mat3 Jr;
    // J δb: the θ row ΔRᵀ Λ_θ δb_g, the p and v rows as kept.
    d.R = R_.compose(detail::exp_and_right_jacobian<S>(Vec3(Rm_.transpose() * (Ltg_ * dbg)), &Jr));
    d.p = p_ + Jpa_ * dba + Jpg_ * dbg;
    d.v = v_ + Jva_ * dba + Jvg_ * dbg;
    d.dt = dt_;
    if (J_delta_b) {
      *J_delta_b = bias_jacobian();
      // ΔR(b + ε) = ΔR(b)·Exp(J_r J_θ,bg ε) = Exp(ΔR(b) J_r J_θ,bg ε)·ΔR(b).
      J_delta_b->template block<3, 3>(0, 3) = d.R.matrix() * Jr * J_delta_b->template block<3, 3>(0, 3);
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
  /// Covariance of the deltas' error [δθ, δp, δv] (9×9): T W Tᵀ, formed on each call (≈ 500 flops).
  RAYSLAM_HD Mat9 covariance() const {
    Mat9 W;
    W.template block<3, 3>(0, 0) = Wtt_, W.template block<3, 3>(0, 3) = Wtp_, W.template block<3, 3>(0, 6) = Wtv_;
    W.template block<3, 3>(3, 3) = Wpp_, W.template block<3, 3>(3, 6) = Wpv_, W.template block<3, 3>(6, 6) = Wvv_;
    W.template block<3, 3>(3, 0) = Wtp_.transpose(), W.template block<3, 3>(6, 0) = Wtv_.transpose();
    W.template block<3, 3>(6, 3) = Wpv_.transpose();
    const Mat9 TW = from_left<9>(W);
    const Mat9 C = from_left<9>(Mat9(TW.transpose()));
    return S(0.5) * (C + C.transpose());
  }
  /// ∂[θ, p, v]/∂[b_a, b_g] at the integration bias (the θ row a right perturbation of ΔR, as in eq. 44).
  RAYSLAM_HD Mat96 bias_jacobian() const {
    Mat96 J;  // the accelerometer columns have no θ rows
    J.template block<3, 3>(0, 0).setZero(), J.template block<3, 3>(3, 0) = Jpa_, J.template block<3, 3>(6, 0) = Jva_;
    J.template block<3, 3>(0, 3) = Rm_.transpose() * Ltg_;
    J.template block<3, 3>(3, 3) = Jpg_, J.template block<3, 3>(6, 3) = Jvg_;
    return J;
  }
  RAYSLAM_HD const ImuBias<S>& bias_hat() const { return bias_hat_; }
  const ImuNoise& noise() const { return noise_; }

 private:
  /// T X for the left-coordinate columns X: θ → ΔRᵀ θ, p → p − Δp × θ, v → v − Δv × θ.
  template <int N>
  RAYSLAM_HD Eigen::Matrix<S, 9, N> from_left(const Eigen::Matrix<S, 9, N>& X) const {
    Eigen::Matrix<S, 9, N> Y;
    for (int j = 0; j < N; ++j) {
      const Vec3 t = X.template block<3, 1>(0, j);
      Y.template block<3, 1>(0, j) = Rm_.transpose() * t;
      Y.template block<3, 1>(3, j) = X.template block<3, 1>(3, j) - p_.cross(t);
      Y.template block<3, 1>(6, j) = X.template block<3, 1>(6, j) - v_.cross(t);
    }
    return Y;
  }

  ImuNoise noise_;
  ImuBias<S> bias_hat_;
  S dt_ = S(0);
  lie::SO3<S> R_;
  Mat3 Rm_ = Mat3::Identity();  // R_'s matrix
  Vec3 p_ = Vec3::Zero();
  Vec3 v_ = Vec3::Zero();
  // W = cov(ξ) by its upper 3×3 blocks; Λ_θ = ∂ξ_θ/∂b_g, and ∂x/∂b's p and v rows (the accelerometer columns' θ rows
  // are zero).
  Mat3 Wtt_ = Mat3::Zero(), Wtp_ = Mat3::Zero(), Wtv_ = Mat3::Zero(), Wpp_ = Mat3::Zero(), Wpv_ = Mat3::Zero(),
       Wvv_ = Mat3::Zero();
  Mat3 Jpa_ = Mat3::Zero(), Jva_ = Mat3::Zero(), Ltg_ = Mat3::Zero(), Jpg_ = Mat3::Zero(), Jvg_ = Mat3::Zero();
  int steps_ = 0;
};

}  // namespace inertial
}  // namespace rayslam
