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
#include "rayslam/inertial/vi_window_problem.hpp"
#include "rayslam/solve/linear_solver.hpp"
#include "rayslam/solve/nonlinear_solver.hpp"

namespace rayslam {
namespace inertial {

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
