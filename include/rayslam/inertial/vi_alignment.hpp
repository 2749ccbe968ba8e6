#pragma once
/// \file vi_alignment.hpp
/// Visual–inertial initialisation: from keyframe poses of a visual map (positions up to an unknown scale for
/// monocular or MASt3R-style maps, any world frame) and the IMU preintegrated between consecutive keyframes, the
/// gyroscope and accelerometer biases, the gravity direction in the visual world, the keyframes' velocities and the
/// metric scale.
///
/// Body poses follow from the camera's through the extrinsics: T_WB = T_WC·T_CB, metric positions p_WB = s·c + R_WC·t_CB
/// (c the visual camera centre). Three steps (after Mur-Artal & Tardós 2017 and Qin et al. 2018, VINS-Mono §V):
///  1. the gyroscope bias from the rotations alone: one weighted linear least-squares step on the IMU residual's
///     rotation rows (they depend on b_g only);
///  2. velocities, gravity (3 free components) and scale by weighted linear least squares on the position and
///     velocity rows, which are linear in them;
///  3. all of it jointly, gravity on the sphere of radius |g| (2 degrees of freedom), the accelerometer bias added,
///     whitened by the full preintegrated covariance, as a problem for the one driver (solve/nonlinear_solver.hpp),
///     with a weak prior on the biases.
/// The marginal standard deviations of the scale and of the gravity direction at the solution decide whether the
/// motion was exciting enough (Status::degenerate otherwise).
#include <cmath>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Core>

#include "rayslam/core/cholesky.hpp"
#include "rayslam/core/error.hpp"
#include "rayslam/core/scalar.hpp"
#include "rayslam/core/status.hpp"
#include "rayslam/inertial/imu_factor.hpp"
#include "rayslam/lie/se3.hpp"
#include "rayslam/solve/small_dense_system.hpp"

namespace rayslam {
namespace inertial {

struct ViAlignmentInput {
  std::vector<lie::SE3d> T_WC;                 ///< keyframe camera poses of the visual map, in time order
  std::vector<ImuPreintegration<double>> imu;  ///< imu[k]: keyframe k to k + 1 (T_WC.size() − 1 of them)
  lie::SE3d T_CB;                              ///< the IMU body in the camera frame (metric extrinsics)
};

struct ViAlignmentOptions {
  bool estimate_scale = true;        ///< false for metric visual poses (stereo, RGB-D): the scale stays 1
  bool estimate_accel_bias = true;   ///< false keeps the preintegrations' accelerometer bias
  /// Standard deviation of the visual map's keyframe positions (map units; 0: exact). Step 3 then estimates a
  /// correction of each position under that prior: without it, position noise biases the scale low (errors in
  /// variables: 2 mm of noise at keyframes 0.25 s apart shrinks EuRoC's scale by 2–25 %).
  double visual_position_sigma = 0.0;
  /// The same for the keyframe rotations (radians; 0: exact): noisy rotations otherwise overweight the rotation rows
  /// (30× the gyroscope's noise for 0.1° at 0.25 s) and bias the gyroscope bias and the gravity direction.
  double visual_rotation_sigma = 0.0;
  double gravity_magnitude = 9.81;   ///< m/s²
  double accel_bias_prior = 0.2;     ///< m/s², standard deviation of the prior around the preintegrations' bias
  double gyro_bias_prior = 0.05;     ///< rad/s
  double max_scale_std = 0.01;       ///< relative: above it the motion does not determine the scale
  double max_gravity_std_deg = 0.5;  ///< above it the motion does not determine gravity
  solve::SolverOptions solver = [] {
    solve::SolverOptions o;
    o.method = solve::Method::levenberg_marquardt;
    o.max_iterations = 50;
    return o;
  }();
};

struct ViAlignment {
  Status status = Status::invalid_input;
  double scale = 1.0;                                   ///< metric length of one visual unit
  Eigen::Vector3d gravity_W = Eigen::Vector3d::Zero();  ///< gravity in the visual world frame, |g| long
  ImuBias<double> bias;
  std::vector<Eigen::Vector3d> velocities;  ///< per keyframe, metric, visual world axes
  double scale_std = 0, gravity_std_deg = 0;
  solve::SolveSummary summary;

  /// The rotation from the visual world to a gravity-aligned one (gravity along −z; the yaw, unobservable, kept).
  lie::SO3d R_gW() const {
    const Eigen::Vector3d u = -gravity_W.normalized(), z(0, 0, 1);
    const Eigen::Vector3d axis = u.cross(z);
    const double s = axis.norm(), c = u.dot(z);
    if (s < 1e-15) return c > 0 ? lie::SO3d() : lie::SO3d::exp(Eigen::Vector3d(sm::pi<double>(), 0, 0));
    return lie::SO3d::exp(axis / s * std::atan2(s, c));
  }
  /// A visual camera pose as a metric pose in the gravity-aligned world (the Sim(3) → SE(3) switch of the map).
  lie::SE3d to_metric(const lie::SE3d& T_WC) const {
    const lie::SO3d R = R_gW();
    return lie::SE3d(R.compose(T_WC.so3()), R.act(scale * T_WC.translation()));
  }
};

namespace detail {

/// Two unit vectors completing u to an orthonormal basis (the tangent plane of the gravity sphere).
inline Eigen::Matrix<double, 3, 2> tangent_basis(const Eigen::Vector3d& u) {
  const Eigen::Vector3d a = std::abs(u.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  Eigen::Matrix<double, 3, 2> B;
  B.col(0) = u.cross(a).normalized();
  B.col(1) = u.cross(B.col(0));
  return B;
}

/// Step 3 as a problem: variables [v_0 … v_{N−1}, s?, δg(2), b_a?, b_g] in one dense system.
class ViAlignmentProblem {
 public:
  struct State {
    std::vector<Eigen::Vector3d> v;
    std::vector<Eigen::Vector3d> dc;  ///< corrections of the visual positions (map units)
    std::vector<lie::SO3d> dR;        ///< corrections of the visual rotations (left: R_WC ← dR·R_WC)
    double s = 1;
    Eigen::Vector3d u = -Eigen::Vector3d::UnitZ();  ///< gravity direction
    ImuBias<double> b;
  };
  using System = solve::SmallDenseSystem<Eigen::Dynamic>;

  ViAlignmentProblem(const ViAlignmentInput& in, const ViAlignmentOptions& opt, const ImuBias<double>& prior)
      : in_(in), opt_(opt), prior_(prior) {
    const int N = int(in.T_WC.size());
    int o = 3 * N;
    o_c_ = opt.visual_position_sigma > 0 ? o : -1;
    o += o_c_ >= 0 ? 3 * N : 0;
    o_r_ = opt.visual_rotation_sigma > 0 ? o : -1;
    o += o_r_ >= 0 ? 3 * N : 0;
    o_s_ = o;
    o_g_ = o_s_ + (opt.estimate_scale ? 1 : 0);
    o_ba_ = o_g_ + 2;
    o_bg_ = o_ba_ + (opt.estimate_accel_bias ? 3 : 0);
    dim_ = o_bg_ + 3;
    for (const auto& p : in.imu) whiten_.push_back(imu_whitener(p));
  }

  int dim() const { return dim_; }
  int scale_offset() const { return opt_.estimate_scale ? o_s_ : -1; }
  int gravity_offset() const { return o_g_; }
  void structure(System& sys) const { sys.resize(dim_); }

  double cost(const State& x) { return evaluate(x, nullptr); }
  double linearize(const State& x, System& sys) {
    sys.clear();
    return evaluate(x, &sys);
  }
  void retract(State& x, const Eigen::VectorXd& d, const System&) const {
    for (std::size_t k = 0; k < x.v.size(); ++k) x.v[k] += d.segment<3>(3 * int(k));
    if (o_c_ >= 0)
      for (std::size_t k = 0; k < x.dc.size(); ++k) x.dc[k] += d.segment<3>(o_c_ + 3 * int(k));
    if (o_r_ >= 0)
      for (std::size_t k = 0; k < x.dR.size(); ++k)
        x.dR[k] = lie::SO3d::exp(d.segment<3>(o_r_ + 3 * int(k))).compose(x.dR[k]);
    if (opt_.estimate_scale) x.s += d[o_s_];
    x.u = lie::SO3d::exp(tangent_basis(x.u) * d.segment<2>(o_g_)).act(x.u).normalized();
    if (opt_.estimate_accel_bias) x.b.accel += d.segment<3>(o_ba_);
    x.b.gyro += d.segment<3>(o_bg_);
  }

  /// The visual camera centre of keyframe k with its correction.
  Eigen::Vector3d centre(const State& x, std::size_t k) const {
    return x.dc.empty() ? Eigen::Vector3d(in_.T_WC[k].translation()) : Eigen::Vector3d(in_.T_WC[k].translation() + x.dc[k]);
  }
  /// The visual rotation of keyframe k with its correction.
  lie::SO3d rotation(const State& x, std::size_t k) const {
    return x.dR.empty() ? lie::SO3d(in_.T_WC[k].so3()) : x.dR[k].compose(in_.T_WC[k].so3());
  }
  /// Body state of keyframe k at x.
  NavState<double> body(const State& x, std::size_t k) const {
    const lie::SO3d R = rotation(x, k);
    NavState<double> n;
    n.pose = lie::SE3d(R.compose(in_.T_CB.so3()), x.s * centre(x, k) + R.act(in_.T_CB.translation()));
    n.velocity = x.v[k];
    return n;
  }

 private:
  double evaluate(const State& x, System* sys) {
    const Eigen::Vector3d g = opt_.gravity_magnitude * x.u;
    const Eigen::Matrix<double, 3, 2> dg_dd = -opt_.gravity_magnitude * lie::details::hat3(x.u) * tangent_basis(x.u);
    double F = 0;
    Eigen::Matrix<double, 9, 6> A_Ti, A_Tj, A_b;
    Eigen::Matrix<double, 9, 3> A_vi, A_vj;
    ImuFactorJacobians<double> J;
    if (sys) J.J_r_Ti = &A_Ti, J.J_r_Tj = &A_Tj, J.J_r_bi = &A_b, J.J_r_vi = &A_vi, J.J_r_vj = &A_vj;
    Eigen::Matrix<double, 9, Eigen::Dynamic> Jr(9, dim_);
    for (std::size_t k = 0; k + 1 < in_.T_WC.size(); ++k) {
      const NavState<double> xi = body(x, k), xj = body(x, k + 1);
      const Eigen::Matrix<double, 9, 1> r = whiten_[k] * imu_residual(in_.imu[k], xi, xj, x.b, g, J);
      F += 0.5 * r.squaredNorm();
      if (!sys) continue;
      const double T = in_.imu[k].dt();
      const Eigen::Matrix3d RiT = xi.pose.rotation_matrix().transpose();
      Jr.setZero();
      Jr.middleCols<3>(3 * int(k)) = A_vi;
      Jr.middleCols<3>(3 * int(k + 1)) = A_vj;
      // p = s·(c + δc) + R t_CB: the translation columns of the pose Jacobians carry the scale and the corrections.
      if (opt_.estimate_scale) Jr.col(o_s_) = A_Ti.leftCols<3>() * centre(x, k) + A_Tj.leftCols<3>() * centre(x, k + 1);
      if (o_c_ >= 0) {
        Jr.middleCols<3>(o_c_ + 3 * int(k)) = x.s * A_Ti.leftCols<3>();
        Jr.middleCols<3>(o_c_ + 3 * int(k + 1)) = x.s * A_Tj.leftCols<3>();
      }
      if (o_r_ >= 0) {  // R ← Exp(φ)R turns the body pose by ω = φ about the camera centre: τ = φ × (R t_CB − p)
        auto rot_cols = [&](const Eigen::Matrix<double, 9, 6>& A, const NavState<double>& n, std::size_t kk) {
          const Eigen::Vector3d q = rotation(x, kk).act(in_.T_CB.translation()) - n.pose.translation();
          return Eigen::Matrix<double, 9, 3>(A.rightCols<3>() - A.leftCols<3>() * lie::details::hat3(q));
        };
        Jr.middleCols<3>(o_r_ + 3 * int(k)) = rot_cols(A_Ti, xi, k);
        Jr.middleCols<3>(o_r_ + 3 * int(k + 1)) = rot_cols(A_Tj, xj, k + 1);
      }
      Eigen::Matrix<double, 9, 3> dr_dg = Eigen::Matrix<double, 9, 3>::Zero();
      dr_dg.middleRows<3>(3) = -0.5 * T * T * RiT;
      dr_dg.bottomRows<3>() = -T * RiT;
      Jr.middleCols<2>(o_g_) = dr_dg * dg_dd;
      if (opt_.estimate_accel_bias) Jr.middleCols<3>(o_ba_) = A_b.leftCols<3>();
      Jr.middleCols<3>(o_bg_) = A_b.rightCols<3>();
      const Eigen::Matrix<double, 9, Eigen::Dynamic> Jw = whiten_[k] * Jr;
      sys->add<9>(Jw, r, 1.0);
    }
    // The bias prior (a weak one: it only matters where the motion leaves a bias unobservable).
    auto prior = [&](const Eigen::Vector3d& d, double sigma, int offset,
                     const Eigen::Matrix3d& J_d = Eigen::Matrix3d::Identity()) {
      const Eigen::Vector3d r = d / sigma;
      F += 0.5 * r.squaredNorm();
      if (!sys) return;
      Eigen::Matrix<double, 3, Eigen::Dynamic> Jp = Eigen::Matrix<double, 3, Eigen::Dynamic>::Zero(3, dim_);
      Jp.middleCols<3>(offset) = J_d / sigma;
      sys->add<3>(Jp, r, 1.0);
    };
    if (opt_.estimate_accel_bias) prior(x.b.accel - prior_.accel, opt_.accel_bias_prior, o_ba_);
    if (o_c_ >= 0)
      for (std::size_t k = 0; k < x.dc.size(); ++k) prior(x.dc[k], opt_.visual_position_sigma, o_c_ + 3 * int(k));
    if (o_r_ >= 0)
      for (std::size_t k = 0; k < x.dR.size(); ++k) {
        Eigen::Matrix3d J_log;  // ∂Log(Exp(φ)·dR)/∂φ = J_l⁻¹(Log dR)
        const Eigen::Vector3d w = x.dR[k].log(&J_log);
        prior(w, opt_.visual_rotation_sigma, o_r_ + 3 * int(k), J_log);
      }
    prior(x.b.gyro - prior_.gyro, opt_.gyro_bias_prior, o_bg_);
    return F;
  }

  const ViAlignmentInput& in_;
  const ViAlignmentOptions& opt_;
  ImuBias<double> prior_;
  std::vector<Eigen::Matrix<double, 9, 9>> whiten_;
  int o_c_ = -1, o_r_ = -1, o_s_ = 0, o_g_ = 0, o_ba_ = 0, o_bg_ = 0, dim_ = 0;
};

}  // namespace detail

/// Aligns a visual map with the IMU (see the top of this file). Throws rayslam::Error for inconsistent input
/// (sizes, a preintegration without readings, non-finite poses); fewer than 3 keyframes, or motion that does not
/// determine the scale or gravity, is Status::degenerate (the estimates are still filled in where computed).
inline ViAlignment align_visual_inertial(const ViAlignmentInput& in, const ViAlignmentOptions& opt = {}) {
  const std::size_t N = in.T_WC.size();
  RAYSLAM_CHECK(N == 0 || in.imu.size() == N - 1, "align_visual_inertial: " << N << " keyframes need " << N - 1
                                                                             << " preintegrations, got " << in.imu.size());
  for (std::size_t k = 0; k < N; ++k)
    RAYSLAM_CHECK(in.T_WC[k].params().allFinite(), "align_visual_inertial: keyframe " << k << " pose is not finite");
  RAYSLAM_CHECK(opt.gravity_magnitude > 0 && opt.accel_bias_prior > 0 && opt.gyro_bias_prior > 0 &&
                    opt.visual_position_sigma >= 0 && std::isfinite(opt.visual_position_sigma) &&
                    opt.visual_rotation_sigma >= 0 && std::isfinite(opt.visual_rotation_sigma),
                "align_visual_inertial: gravity magnitude and bias priors must be > 0, the position sigma ≥ 0");
  ViAlignment out;
  if (N < 3) {
    out.status = Status::degenerate;
    return out;
  }
  for (std::size_t k = 0; k + 1 < N; ++k)
    RAYSLAM_CHECK(in.imu[k].dt() > 0, "align_visual_inertial: preintegration " << k << " holds no readings");
  // Every preintegration should share one linearisation bias; the first one's is the prior's centre.
  const ImuBias<double> b0 = in.imu[0].bias_hat();
  detail::ViAlignmentProblem problem(in, opt, b0);
  detail::ViAlignmentProblem::State x;
  x.b = b0;
  x.v.assign(N, Eigen::Vector3d::Zero());

  // 1. Gyroscope bias: one weighted least-squares step on the rotation rows.
  {
    Eigen::Matrix3d H = Eigen::Matrix3d::Identity() / (opt.gyro_bias_prior * opt.gyro_bias_prior);
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    Eigen::Matrix<double, 9, 6> A_b;
    ImuFactorJacobians<double> J;
    J.J_r_bi = &A_b;
    for (std::size_t k = 0; k + 1 < N; ++k) {
      const Eigen::Matrix<double, 9, 1> r =
          imu_residual(in.imu[k], problem.body(x, k), problem.body(x, k + 1), x.b, Eigen::Vector3d(0, 0, 0), J);
      const Eigen::Matrix3d W = in.imu[k].covariance().topLeftCorner<3, 3>().inverse();
      const Eigen::Matrix3d Jg = A_b.block<3, 3>(0, 3);
      H += Jg.transpose() * W * Jg;
      g += Jg.transpose() * W * r.head<3>();
    }
    x.b.gyro -= H.ldlt().solve(g);
  }
  // 2. Velocities, gravity (free) and scale from the position and velocity rows, linear in them.
  {
    const int nv = 3 * int(N), ns = opt.estimate_scale ? 1 : 0, n = nv + 3 + ns;
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(n, n);
    Eigen::VectorXd rhs = Eigen::VectorXd::Zero(n);
    for (std::size_t k = 0; k + 1 < N; ++k) {
      const ImuPreintegration<double>& p = in.imu[k];
      const ImuDelta<double> d = p.corrected(x.b);
      const double T = d.dt;
      const lie::SE3d &Ti = in.T_WC[k], &Tj = in.T_WC[k + 1];
      const Eigen::Matrix3d RiT = (Ti.so3().compose(in.T_CB.so3())).matrix().transpose();
      // Rows [p; v] = A·[v_k, v_{k+1}, g, s] − b, whitened by the (p, v) block of the covariance.
      Eigen::MatrixXd A = Eigen::MatrixXd::Zero(6, n);
      Eigen::Matrix<double, 6, 1> b;
      A.block<3, 3>(0, 3 * int(k)) = -T * RiT;
      A.block<3, 3>(0, nv) = -0.5 * T * T * RiT;
      A.block<3, 3>(3, 3 * int(k)) = -RiT;
      A.block<3, 3>(3, 3 * int(k + 1)) = RiT;
      A.block<3, 3>(3, nv) = -T * RiT;
      const Eigen::Vector3d lever = RiT * (Tj.so3().act(in.T_CB.translation()) - Ti.so3().act(in.T_CB.translation()));
      const Eigen::Vector3d dc = RiT * (Tj.translation() - Ti.translation());
      b.head<3>() = d.p - lever;
      if (ns)
        A.block<3, 1>(0, nv + 3) = dc;
      else
        b.head<3>() -= dc;
      b.tail<3>() = d.v;
      Eigen::Matrix<double, 6, 6> W;
      RAYSLAM_CHECK(spd_inverse(p.covariance().bottomRightCorner<6, 6>(), W),
                    "align_visual_inertial: a preintegrated covariance is not positive definite");
      H += A.transpose() * W * A;
      rhs += A.transpose() * W * b;
    }
    Eigen::LDLT<Eigen::MatrixXd> ldlt(H);
    const Eigen::VectorXd sol = ldlt.solve(rhs);
    if (ldlt.info() != Eigen::Success || !sol.allFinite() || sol.segment<3>(nv).norm() < 1e-9) {
      out.status = Status::degenerate;
      return out;
    }
    for (std::size_t k = 0; k < N; ++k) x.v[k] = sol.segment<3>(3 * int(k));
    x.u = sol.segment<3>(nv).normalized();
    if (ns) x.s = sol[nv + 3];
    if (!(x.s > 0)) {  // a negative scale: the data cannot be the motion the IMU measured
      out.status = Status::degenerate;
      return out;
    }
  }
  // 3. Jointly, gravity on its sphere, with the accelerometer bias (and the position corrections).
  if (opt.visual_position_sigma > 0) x.dc.assign(N, Eigen::Vector3d::Zero());
  if (opt.visual_rotation_sigma > 0) x.dR.assign(N, lie::SO3d());
  decltype(problem)::System sys;
  problem.structure(sys);
  solve::SmallDenseCholesky<Eigen::Dynamic> chol;
  out.summary = solve::minimize(problem, x, sys, chol, opt.solver);
  out.scale = x.s;
  out.gravity_W = opt.gravity_magnitude * x.u;
  out.bias = x.b;
  out.velocities = x.v;
  out.status = out.summary.status;
  if (out.status != Status::ok && out.status != Status::max_iterations && out.status != Status::stalled) return out;
  // Excitation: the marginal standard deviations of the scale and of the gravity direction (also where the solver
  // did not settle: an unobservable direction is the usual reason, and the answer then is degenerate).
  problem.linearize(x, sys);
  if (!chol.factorize(sys)) {
    out.status = Status::degenerate;
    return out;
  }
  auto column = [&](int o) {
    Eigen::VectorXd e = Eigen::VectorXd::Zero(sys.dim());
    e[o] = 1.0;
    return Eigen::VectorXd(chol.solve(sys, e));
  };
  if (problem.scale_offset() >= 0) out.scale_std = std::sqrt(column(problem.scale_offset())[problem.scale_offset()]);
  const int og = problem.gravity_offset();
  Eigen::Matrix2d Cg;
  Cg.col(0) = column(og).segment<2>(og);
  Cg.col(1) = column(og + 1).segment<2>(og);
  // δ is the rotation angle of the direction (|d(Exp(Bδ)u)/dδ| = 1 per unit of δ): its largest std in degrees.
  out.gravity_std_deg = std::sqrt(std::max(0.0, Cg.selfadjointView<Eigen::Lower>().eigenvalues().maxCoeff())) * 180.0 /
                        sm::pi<double>();
  if (!(out.scale_std <= opt.max_scale_std * out.scale) || !(out.gravity_std_deg <= opt.max_gravity_std_deg))
    out.status = Status::degenerate;
  return out;
}

}  // namespace inertial
}  // namespace rayslam
