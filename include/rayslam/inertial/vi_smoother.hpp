#pragma once
/// \file vi_smoother.hpp
/// A fixed-lag visual–inertial smoother: a window of the newest keyframes, each with a 15-DoF state (pose T_WB,
/// world velocity, accelerometer and gyroscope biases), solved after every new keyframe by the one driver
/// (solve/nonlinear_solver.hpp) on the block-sparse normal equations, with the oldest keyframe marginalised by Schur
/// complement into a prior when the window is full.
///
/// Factors: the IMU factor and the bias random walk between consecutive keyframes (imu_factor.hpp), visual
/// relative-pose edges between any two keyframes in the window (the front end's keyframe edges, in the body frame;
/// residual::LogError), and the prior. Tangent order per keyframe [τ, ω, v, b_a, b_g] (the pose's left update).
///
/// The prior is ½δᵀHδ + gᵀδ over the keyframes it involves, δ = x ⊟ x₀ at its linearisation point x₀ (the estimates
/// when it was made): first-estimate Jacobians, so that its information never claims what later relinearisation of
/// the marginalised factors would not give. Marginalising keyframe m: the factors that involve m are linearised at
/// the current estimate into H, g over m and the keyframes C they connect it to, and the new prior is
/// H' = H_CC − H_Cm H_mm⁻¹ H_mC, g' = g_C − H_Cm H_mm⁻¹ g_m (it replaces the old prior, whose keyframes are in C).
#include <algorithm>
#include <cmath>
#include <deque>
#include <utility>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "rayslam/core/cholesky.hpp"
#include "rayslam/core/error.hpp"
#include "rayslam/graph/pose_graph.hpp"
#include "rayslam/inertial/imu_factor.hpp"
#include "rayslam/residual/relative_pose.hpp"
#include "rayslam/solve/block_sparse.hpp"
#include "rayslam/solve/linear_solver.hpp"
#include "rayslam/solve/nonlinear_solver.hpp"

namespace rayslam {
namespace inertial {

using Mat15 = Eigen::Matrix<double, 15, 15>;
using Vec15 = Eigen::Matrix<double, 15, 1>;

struct ViKeyframe {
  long id = 0;
  double t = 0;
  NavState<double> x;
  ImuBias<double> b;
};

struct ViSmootherOptions {
  int window = 10;  ///< keyframes kept (≥ 2)
  Eigen::Vector3d gravity = Eigen::Vector3d(0, 0, -9.81);
  /// Gauss–Newton with the Levenberg–Marquardt fallback; from the IMU's prediction the window is nearly linear, so
  /// it stops once an iteration gains less than 1e-4 of the cost.
  solve::SolverOptions solver = [] {
    solve::SolverOptions o;
    o.method = solve::Method::automatic;
    o.max_iterations = 10;
    o.relative_decrease = 1e-4;
    return o;
  }();
};

namespace detail {

/// The prior left by marginalisation: ½δᵀHδ + gᵀδ, δ = x ⊟ x₀ over keyframes `ids`.
struct ViPrior {
  std::vector<long> ids;
  std::vector<ViKeyframe> x0;
  Eigen::MatrixXd H;
  Eigen::VectorXd g;
};

/// δ = x ⊟ x₀ for one keyframe and ∂δ/∂(increment) = diag(J_l⁻¹(δ_pose), I) (the pose's left update).
inline Vec15 keyframe_minus(const ViKeyframe& x, const ViKeyframe& x0, Mat15* J) {
  Vec15 d;
  Eigen::Matrix<double, 6, 6> Jl_inv;
  d.head<6>() = (x.x.pose * x0.x.pose.inverse()).log(&Jl_inv);
  d.segment<3>(6) = x.x.velocity - x0.x.velocity;
  d.segment<3>(9) = x.b.accel - x0.b.accel;
  d.tail<3>() = x.b.gyro - x0.b.gyro;
  if (J) {
    J->setIdentity();
    J->topLeftCorner<6, 6>() = Jl_inv;
  }
  return d;
}

/// The window as a problem for the driver: variables are the window's keyframes (15 DoF each).
class ViWindowProblem {
 public:
  using State = std::vector<ViKeyframe>;
  using System = solve::BlockSparseSystem<15>;

  ViWindowProblem(const std::vector<ImuPreintegration<double>>& imu, const std::vector<graph::PoseEdge>& edges,
                  const ViPrior& prior, const ImuNoise& noise, const Eigen::Vector3d& gravity)
      : imu_(imu), edges_(edges), prior_(prior), noise_(noise), gravity_(gravity) {
    for (const auto& p : imu) whiten_.push_back(imu_whitener(p));
  }

  /// Slots (window positions) of the edges' and the prior's keyframes, from the state's ids.
  void bind(const State& x) {
    auto slot = [&](long id) {
      for (std::size_t k = 0; k < x.size(); ++k)
        if (x[k].id == id) return int(k);
      return -1;
    };
    edge_slots_.clear();
    for (const auto& e : edges_) edge_slots_.emplace_back(slot(e.a), slot(e.b));
    prior_slots_.clear();
    for (long id : prior_.ids) prior_slots_.push_back(slot(id));
    n_ = int(x.size());
  }

  void structure(System& sys) const {
    std::vector<std::pair<int, int>> pairs;
    for (int k = 0; k + 1 < n_; ++k) pairs.emplace_back(k, k + 1);
    for (const auto& p : edge_slots_) pairs.push_back(p);
    for (int a : prior_slots_)
      for (int b : prior_slots_) pairs.emplace_back(a, b);
    sys.set_structure(n_, pairs, std::vector<bool>(std::size_t(n_), false));
  }

  double cost(const State& x) { return evaluate(x, nullptr); }
  double linearize(const State& x, System& sys) {
    sys.clear();
    return evaluate(x, &sys);
  }
  void retract(State& x, const Eigen::VectorXd& d, const System& sys) const {
    for (int k = 0; k < n_; ++k) {
      const int o = sys.offset(k);
      if (o < 0) continue;
      ViKeyframe& s = x[std::size_t(k)];
      s.x.pose = lie::SE3d::exp(d.segment<6>(o)) * s.x.pose;
      s.x.velocity += d.segment<3>(o + 6);
      s.b.accel += d.segment<3>(o + 9);
      s.b.gyro += d.segment<3>(o + 12);
    }
  }

  /// The whitened residual (15 rows: IMU 9, bias walk 6) of the IMU factor k → k+1 and its Jacobians.
  Vec15 imu_rows(const State& x, int k, Mat15* Ji, Mat15* Jj) const {
    const ImuPreintegration<double>& pre = imu_[std::size_t(k)];
    const ViKeyframe &a = x[std::size_t(k)], &b = x[std::size_t(k + 1)];
    Eigen::Matrix<double, 9, 6> A_Ti, A_Tj, A_b;
    Eigen::Matrix<double, 9, 3> A_vi, A_vj;
    ImuFactorJacobians<double> J;
    if (Ji) J.J_r_Ti = &A_Ti, J.J_r_Tj = &A_Tj, J.J_r_bi = &A_b, J.J_r_vi = &A_vi, J.J_r_vj = &A_vj;
    const Eigen::Matrix<double, 9, 1> r9 = imu_residual(pre, a.x, b.x, a.b, gravity_, J);
    const Eigen::Matrix<double, 9, 9>& W = whiten_[std::size_t(k)];
    const double T = pre.dt();
    Eigen::Matrix<double, 6, 1> sw;  // 1/σ of the bias walk, [accel, gyro]
    sw << Eigen::Vector3d::Constant(1.0 / (noise_.accel_random_walk * std::sqrt(T))),
        Eigen::Vector3d::Constant(1.0 / (noise_.gyro_random_walk * std::sqrt(T)));
    Vec15 r;
    r.head<9>() = W * r9;
    r.tail<6>() = sw.asDiagonal() * bias_walk_residual(a.b, b.b);
    if (Ji) {
      Ji->setZero();
      Jj->setZero();
      Ji->block<9, 6>(0, 0) = W * A_Ti;
      Ji->block<9, 3>(0, 6) = W * A_vi;
      Ji->block<9, 6>(0, 9) = W * A_b;
      Jj->block<9, 6>(0, 0) = W * A_Tj;
      Jj->block<9, 3>(0, 6) = W * A_vj;
      Ji->block<6, 6>(9, 9) = -Eigen::Matrix<double, 6, 6>(sw.asDiagonal());
      Jj->block<6, 6>(9, 9) = sw.asDiagonal();
    }
    return r;
  }

  /// The whitened residual of visual edge e and its Jacobians (pose columns only).
  Eigen::Matrix<double, 6, 1> edge_rows(const State& x, std::size_t e, Eigen::Matrix<double, 6, 15>* Ja,
                                        Eigen::Matrix<double, 6, 15>* Jb) const {
    const auto [sa, sb] = edge_slots_[e];
    Eigen::Matrix<double, 6, 1> r;
    Eigen::Matrix<double, 6, 6> A, B;
    residual::LogError{}.evaluate(edges_[e], x[std::size_t(sa)].x.pose, x[std::size_t(sb)].x.pose, &r,
                                  Ja ? &A : nullptr, Jb ? &B : nullptr);
    if (Ja) {
      Ja->setZero();
      Jb->setZero();
      Ja->leftCols<6>() = A;
      Jb->leftCols<6>() = B;
    }
    return r;
  }

  const std::vector<std::pair<int, int>>& edge_slots() const { return edge_slots_; }
  const std::vector<int>& prior_slots() const { return prior_slots_; }

  /// Prior cost and, with J, its gradient and Hessian over its slots: δ, then Jᵀ(Hδ + g) and JᵀHJ.
  double prior_terms(const State& x, Eigen::VectorXd* grad, Eigen::MatrixXd* hess) const {
    const int m = int(prior_slots_.size());
    if (m == 0) return 0;
    Eigen::VectorXd d(15 * m);
    Eigen::MatrixXd J = Eigen::MatrixXd::Zero(15 * m, 15 * m);
    for (int k = 0; k < m; ++k) {
      Mat15 Jk;
      d.segment<15>(15 * k) = keyframe_minus(x[std::size_t(prior_slots_[std::size_t(k)])], prior_.x0[std::size_t(k)], &Jk);
      J.block<15, 15>(15 * k, 15 * k) = Jk;
    }
    const Eigen::VectorXd Hd = prior_.H * d;
    if (grad) *grad = J.transpose() * (Hd + prior_.g);
    if (hess) *hess = J.transpose() * prior_.H * J;
    return 0.5 * d.dot(Hd) + prior_.g.dot(d);
  }

 private:

  double evaluate(const State& x, System* sys) {
    double F = 0;
    Mat15 Ji, Jj;
    for (int k = 0; k + 1 < n_; ++k) {
      const Vec15 r = imu_rows(x, k, sys ? &Ji : nullptr, sys ? &Jj : nullptr);
      F += 0.5 * r.squaredNorm();
      if (!sys) continue;
      sys->add(k, k, Ji.transpose() * Ji);
      sys->add(k, k + 1, Ji.transpose() * Jj);
      sys->add(k + 1, k + 1, Jj.transpose() * Jj);
      sys->add_gradient(k, Ji.transpose() * r);
      sys->add_gradient(k + 1, Jj.transpose() * r);
    }
    Eigen::Matrix<double, 6, 15> Ea, Eb;
    for (std::size_t e = 0; e < edges_.size(); ++e) {
      const Eigen::Matrix<double, 6, 1> r = edge_rows(x, e, sys ? &Ea : nullptr, sys ? &Eb : nullptr);
      F += 0.5 * r.squaredNorm();
      if (!sys) continue;
      const auto [a, b] = edge_slots_[e];
      sys->add(a, a, Ea.transpose() * Ea);
      sys->add(a, b, Ea.transpose() * Eb);
      sys->add(b, b, Eb.transpose() * Eb);
      sys->add_gradient(a, Ea.transpose() * r);
      sys->add_gradient(b, Eb.transpose() * r);
    }
    Eigen::VectorXd grad;
    Eigen::MatrixXd hess;
    F += prior_terms(x, sys ? &grad : nullptr, sys ? &hess : nullptr);
    if (sys)
      for (std::size_t a = 0; a < prior_slots_.size(); ++a) {
        sys->add_gradient(prior_slots_[a], grad.segment<15>(15 * int(a)));
        for (std::size_t b = a; b < prior_slots_.size(); ++b)
          sys->add(prior_slots_[a], prior_slots_[b], hess.block<15, 15>(15 * int(a), 15 * int(b)));
      }
    return F;
  }

  const std::vector<ImuPreintegration<double>>& imu_;
  const std::vector<graph::PoseEdge>& edges_;
  const ViPrior& prior_;
  const ImuNoise& noise_;
  Eigen::Vector3d gravity_;
  std::vector<Eigen::Matrix<double, 9, 9>> whiten_;  ///< L⁻¹ of each preintegration's Σ = LLᵀ
  std::vector<std::pair<int, int>> edge_slots_;
  std::vector<int> prior_slots_;
  int n_ = 0;
};

}  // namespace detail

class ViSmoother {
 public:
  /// Throws rayslam::Error for bad noise densities or a window below 2.
  explicit ViSmoother(const ImuNoise& noise, const ViSmootherOptions& opt = {}) : noise_(noise), opt_(opt) {
    noise_.check("ViSmoother");
    RAYSLAM_CHECK(opt.window >= 2, "ViSmoother: the window must hold at least 2 keyframes, not " << opt.window);
  }

  /// Starts (or restarts) the window with one keyframe and a Gaussian prior of the given 15×15 information on its
  /// state ([τ, ω, v, b_a, b_g]; the prior fixes what the IMU and relative edges leave free: position and yaw).
  void start(const ViKeyframe& kf, const Mat15& prior_information) {
    RAYSLAM_CHECK(kf.x.pose.params().allFinite() && kf.x.velocity.allFinite() && kf.b.vector().allFinite(),
                  "ViSmoother::start: non-finite state");
    RAYSLAM_CHECK(prior_information.allFinite() && prior_information.ldlt().isPositive(),
                  "ViSmoother::start: the prior information must be finite and positive semi-definite");
    window_.assign(1, kf);
    imu_.clear();
    edges_.clear();
    prior_ = detail::ViPrior{{kf.id}, {kf}, prior_information, Eigen::VectorXd::Zero(15)};
  }

  /// Adds keyframe `id` at time t with the readings integrated since the newest keyframe (`pre`, over t − t_newest)
  /// and visual edges (body frame, Z = T_WB_a⁻¹·T_WB_b) whose keyframes are in the window, one of them `id`. The new
  /// state starts from the IMU prediction; the window is solved, then its oldest keyframe marginalised while it holds
  /// more than the window size. Throws rayslam::Error for an id or time that does not follow the newest, a
  /// preintegration of another length, or an edge to a keyframe outside the window.
  solve::SolveSummary add(long id, double t, const ImuPreintegration<double>& pre,
                          const std::vector<graph::PoseEdge>& edges = {}) {
    RAYSLAM_CHECK(!window_.empty(), "ViSmoother::add: start() first");
    const ViKeyframe& last = window_.back();
    RAYSLAM_CHECK(id > last.id && t > last.t, "ViSmoother::add: keyframe " << id << " at t = " << t
                                                                           << " does not follow keyframe " << last.id
                                                                           << " at t = " << last.t);
    RAYSLAM_CHECK(std::abs(pre.dt() - (t - last.t)) <= 1e-6 * std::max(1.0, t - last.t),
                  "ViSmoother::add: the preintegration spans " << pre.dt() << " s, the keyframes " << t - last.t
                                                               << " s");
    auto in_window = [&](long k) {
      return k == id || std::any_of(window_.begin(), window_.end(), [&](const ViKeyframe& w) { return w.id == k; });
    };
    for (const auto& e : edges)
      RAYSLAM_CHECK(e.a != e.b && (e.a == id || e.b == id) && in_window(e.a) && in_window(e.b),
                    "ViSmoother::add: edge (" << e.a << ", " << e.b << ") is not between keyframe " << id
                                              << " and one in the window");
    ViKeyframe kf;
    kf.id = id;
    kf.t = t;
    kf.x = pre.predict(last.x, last.b, opt_.gravity);
    kf.b = last.b;
    window_.push_back(kf);
    imu_.push_back(pre);
    edges_.insert(edges_.end(), edges.begin(), edges.end());
    const solve::SolveSummary s = solve_window();
    while (int(window_.size()) > opt_.window) marginalize_oldest();
    return s;
  }

  const std::deque<ViKeyframe>& keyframes() const { return window_; }
  const ViKeyframe& newest() const { return window_.back(); }
  /// The prior's keyframes (after a marginalisation: those the marginalised keyframe was connected to).
  const std::vector<long>& prior_keyframes() const { return prior_.ids; }

 private:
  solve::SolveSummary solve_window() {
    std::vector<ViKeyframe> x(window_.begin(), window_.end());
    detail::ViWindowProblem problem(imu_, edges_, prior_, noise_, opt_.gravity);
    problem.bind(x);
    solve::BlockSparseSystem<15> sys;
    problem.structure(sys);
    solve::LinearSolver solver(solve::LinearSolverKind::eigen_ldlt);  // the window is block-banded
    const solve::SolveSummary s = solve::minimize(problem, x, sys, solver, opt_.solver);
    std::copy(x.begin(), x.end(), window_.begin());
    return s;
  }

  void marginalize_oldest() {
    std::vector<ViKeyframe> x(window_.begin(), window_.end());
    detail::ViWindowProblem problem(imu_, edges_, prior_, noise_, opt_.gravity);
    problem.bind(x);
    // The keyframes joined to slot 0: the next one (IMU), edge partners, the prior's.
    std::vector<int> C;
    auto keep = [&](int s) {
      if (s > 0 && std::find(C.begin(), C.end(), s) == C.end()) C.push_back(s);
    };
    keep(1);
    for (const auto& p : problem.edge_slots())
      if (p.first == 0 || p.second == 0) keep(p.first + p.second);
    // The prior always holds the oldest keyframe (start() puts it there; each marginalisation hands it on to the
    // next keyframe through the IMU factor), so the new prior replaces it.
    RAYSLAM_CHECK(std::find(problem.prior_slots().begin(), problem.prior_slots().end(), 0) != problem.prior_slots().end(),
                  "ViSmoother: internal: the prior does not hold the oldest keyframe");
    for (int s : problem.prior_slots()) keep(s);
    std::sort(C.begin(), C.end());
    const int m = int(C.size());
    auto pos = [&](int s) {  // block of slot s in [0, C…]
      if (s == 0) return 0;
      return 1 + int(std::find(C.begin(), C.end(), s) - C.begin());
    };
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(15 * (m + 1), 15 * (m + 1));
    Eigen::VectorXd g = Eigen::VectorXd::Zero(15 * (m + 1));
    auto add = [&](int a, int b, const Mat15& M) {  // H's upper triangle; M couples block a's rows with b's columns
      if (a <= b)
        H.block<15, 15>(15 * a, 15 * b) += M;
      else
        H.block<15, 15>(15 * b, 15 * a) += M.transpose();
    };
    {  // the IMU factor 0 → 1
      Mat15 Ji, Jj;
      const Vec15 r = problem.imu_rows(x, 0, &Ji, &Jj);
      const int b = pos(1);
      add(0, 0, Ji.transpose() * Ji);
      add(0, b, Ji.transpose() * Jj);
      add(b, b, Jj.transpose() * Jj);
      g.segment<15>(0) += Ji.transpose() * r;
      g.segment<15>(15 * b) += Jj.transpose() * r;
    }
    std::vector<graph::PoseEdge> kept;
    for (std::size_t e = 0; e < edges_.size(); ++e) {
      const auto [sa, sb] = problem.edge_slots()[e];
      if (sa != 0 && sb != 0) {
        kept.push_back(edges_[e]);
        continue;
      }
      Eigen::Matrix<double, 6, 15> Ea, Eb;
      const Eigen::Matrix<double, 6, 1> r = problem.edge_rows(x, e, &Ea, &Eb);
      const int a = pos(sa), b = pos(sb);
      add(a, a, Ea.transpose() * Ea);
      add(a, b, Ea.transpose() * Eb);
      add(b, b, Eb.transpose() * Eb);
      g.segment<15>(15 * a) += Ea.transpose() * r;
      g.segment<15>(15 * b) += Eb.transpose() * r;
    }
    {
      Eigen::VectorXd pg;
      Eigen::MatrixXd ph;
      problem.prior_terms(x, &pg, &ph);
      const auto& ps = problem.prior_slots();
      for (std::size_t a = 0; a < ps.size(); ++a) {
        g.segment<15>(15 * pos(ps[a])) += pg.segment<15>(15 * int(a));
        for (std::size_t b = a; b < ps.size(); ++b) add(pos(ps[a]), pos(ps[b]), ph.block<15, 15>(15 * int(a), 15 * int(b)));
      }
    }
    H = Eigen::MatrixXd(H.selfadjointView<Eigen::Upper>());
    // Schur complement onto C.
    const Mat15 Hmm = H.topLeftCorner<15, 15>();
    Mat15 Hmm_inv;
    RAYSLAM_CHECK(spd_inverse(Hmm, Hmm_inv),
                  "ViSmoother: the marginalised keyframe's information is not positive definite");
    const Eigen::MatrixXd HCm = H.bottomLeftCorner(15 * m, 15);
    detail::ViPrior next;
    next.H = H.bottomRightCorner(15 * m, 15 * m) - HCm * Hmm_inv * HCm.transpose();
    next.H = 0.5 * (next.H + next.H.transpose()).eval();
    next.g = g.tail(15 * m) - HCm * (Hmm_inv * g.head<15>());
    for (int s : C) {
      next.ids.push_back(window_[std::size_t(s)].id);
      next.x0.push_back(window_[std::size_t(s)]);
    }
    prior_ = std::move(next);
    edges_ = std::move(kept);
    window_.pop_front();
    imu_.erase(imu_.begin());
  }

  ImuNoise noise_;
  ViSmootherOptions opt_;
  std::deque<ViKeyframe> window_;
  std::vector<ImuPreintegration<double>> imu_;  ///< imu_[k]: window_[k] → window_[k + 1]
  std::vector<graph::PoseEdge> edges_;
  detail::ViPrior prior_;
};

}  // namespace inertial
}  // namespace rayslam
