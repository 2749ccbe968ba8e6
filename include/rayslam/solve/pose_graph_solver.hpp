#pragma once
/// \file pose_graph_solver.hpp
/// Gauss–Newton and Levenberg–Marquardt over an SE(3) or Sim(3) pose graph, for any residual model of
/// relative_pose.hpp and any robust loss of robust/loss.hpp: pose_graph_problem.hpp's problem on the one driver
/// (nonlinear_solver.hpp, which documents the methods and stop rules), with the sparse linear solver of
/// linear_solver.hpp. Pinned poses fix the gauge (default: the first).
///
/// Where the solve starts (solve(InitialEstimate), SE(3) graphs): the graph's initial values, the chordal
/// initialisation (graph/chordal_init.hpp), or `automatic`, the default of rayslam-pgo: the chordal initialisation,
/// which lies in the global optimum's basin on the benchmark graphs (Carlone et al., ICRA 2015), solved by
/// Gauss–Newton while its steps succeed and by dog-leg from the first that fails (parking-garage rejects Gauss–
/// Newton's first step from chordal; dog-leg reaches the optimum in 5 steps where LM creeps along the valley in 15).
/// With Method::gauss_newton, levenberg_marquardt or dogleg, `automatic` is that method from the chordal start.
/// A graph whose edges do not connect every pose to the gauge has no chordal initialisation: `automatic` starts it
/// from the initial values (and reports Status::singular); `chordal` throws rayslam::Error. Runs after the first
/// reuse its symbolic analysis (one sparsity pattern).
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "rayslam/core/status.hpp"
#include "rayslam/graph/chordal_init.hpp"
#include "rayslam/graph/pose_graph.hpp"
#include "rayslam/solve/linear_solver.hpp"
#include "rayslam/solve/nonlinear_solver.hpp"
#include "rayslam/solve/pose_graph_problem.hpp"

namespace rayslam {
namespace solve {

/// Where solve(InitialEstimate) starts; see the file comment for `automatic`.
enum class InitialEstimate {
  given,      ///< the graph's initial values (a g2o file's vertices); named "file"
  chordal,    ///< the chordal initialisation; named "chordal"
  automatic,  ///< chordal, Gauss–Newton, dog-leg where Gauss–Newton fails; named "auto"
};

inline const char* to_string(InitialEstimate s) {
  switch (s) {
    case InitialEstimate::given: return "file";
    case InitialEstimate::chordal: return "chordal";
    case InitialEstimate::automatic: return "auto";
  }
  return "?";
}

/// "file", "chordal" or "auto" (rayslam-pgo's --init and rayslam.pgo's init=); another name throws rayslam::Error.
inline InitialEstimate initial_estimate_from_string(const std::string& name) {
  if (name == "file") return InitialEstimate::given;
  if (name == "chordal") return InitialEstimate::chordal;
  RAYSLAM_CHECK(name == "auto", "pose graph: init must be auto, file or chordal, not '" << name << "'");
  return InitialEstimate::automatic;
}

struct PoseGraphOptions {
  /// Gauss–Newton while it succeeds, LM from the first failed step: real graphs started from their files' odometry
  /// (torus3D, cubicle, sphere_bignoise) reject Gauss–Newton's first step.
  Method method = Method::automatic;
  LinearSolverKind linear_solver = default_linear_solver();
  int max_iterations = 100;
  double relative_decrease = 1e-6;  ///< stop when (F_old − F)/F_old falls below (Ceres's function_tolerance)
  double step_norm = 1e-10;         ///< stop when ‖δ‖ falls below
  double lambda_init = 1e-5;        ///< LM initial damping (relative to diag H)
  std::vector<int> pinned = {0};

  SolverOptions solver_options() const {
    SolverOptions o;
    o.method = method;
    o.max_iterations = max_iterations;
    o.relative_decrease = relative_decrease;
    o.step_norm = step_norm;
    o.lambda_init = lambda_init;
    return o;
  }
};

template <class Group = lie::SE3d>
struct PoseGraphResult {
  Status status = Status::ok;
  std::vector<Group> poses;
  int iterations = 0;  ///< accepted steps, over every run solve(InitialEstimate) made
  double initial_cost = 0, final_cost = 0;  ///< initial_cost: at the start the returned poses came from
  std::vector<IterationStats> log;          ///< every run's iterations, numbered on
  InitialEstimate start = InitialEstimate::given;  ///< the start the returned poses came from
  std::vector<Group> start_poses;                  ///< its poses (filled by solve(InitialEstimate))
  int runs = 1;                                    ///< minimisations made (automatic: 1 or 2)
};

/// The pose graph with Model's residual and Loss on each edge block (robust::Huber<double>{k} for Huber).
template <class Model, class Loss = robust::NoLoss<double>>
class PoseGraphSolver {
 public:
  using Group = typename Model::Group;
  using Graph = typename Model::Graph;
  static constexpr int DoF = Group::DoF;
  using Result = PoseGraphResult<Group>;
  using Problem = PoseGraphProblem<Model, Loss>;

  PoseGraphSolver(const Graph& g, PoseGraphOptions opt, Model model = {}, Loss loss = {})
      : opt_(std::move(opt)), problem_(g, opt_.pinned, model, loss), linear_(opt_.linear_solver) {
    problem_.structure(sys_);
  }

  /// Cost ½Σρ at T (no linearisation).
  double cost(const std::vector<Group>& T) const { return problem_.cost(T); }

  Result solve(std::vector<Group> T) { return run(std::move(T), opt_.method); }

  /// Solves from the start `init` chooses (SE(3) graphs; the file comment describes `automatic`).
  Result solve(InitialEstimate init) {
    static_assert(std::is_same<Graph, graph::PoseGraph>::value,
                  "PoseGraphSolver::solve(InitialEstimate): the chordal initialisation is for SE(3) pose graphs; "
                  "pass the initial poses instead");
    const Graph& g = problem_.graph();
    // A graph in pieces has no chordal initialisation (and a singular H, which the given start reports as a status).
    if (init == InitialEstimate::automatic && graph::connectivity(g, anchor()).first_unreached >= 0)
      init = InitialEstimate::given;
    if (init == InitialEstimate::given) return started(run(g.initial, opt_.method), init, g.initial);
    const std::vector<Group> chordal = chordal_start(g);
    if (init == InitialEstimate::chordal || opt_.method != Method::automatic)
      return started(run(chordal, opt_.method), InitialEstimate::chordal, chordal);
    Result a = started(run(chordal, Method::gauss_newton), InitialEstimate::chordal, chordal);
    if (a.status != Status::stalled && a.status != Status::diverged) return a;  // converged, or no method can help
    Result b = run(a.poses, Method::dogleg);  // on from Gauss–Newton's state
    return continued(std::move(a), std::move(b));
  }

  /// The DoF×DoF marginal covariance of pose i (a block of H⁻¹ at the last linearisation point); pinned poses: zero.
  Eigen::Matrix<double, DoF, DoF> marginal_covariance(int i) {
    RAYSLAM_CHECK(i >= 0 && i < problem_.num_variables(), "marginal_covariance: pose " << i << " out of range");
    return marginal_covariances<DoF>(sys_, linear_, {i}, "marginal_covariance").front();
  }

  const BlockSparseSystem<DoF>& system() const { return sys_; }
  const Problem& problem() const { return problem_; }

 private:
  /// The linear solver with the symbolic analysis of the first run kept for the next (one sparsity pattern).
  struct AnalyzedOnce {
    LinearSolver& solver;
    bool& analyzed;
    void analyze(const BlockSparseSystem<DoF>& s) {
      if (!analyzed) solver.analyze(s);
      analyzed = true;
    }
    bool factorize(const BlockSparseSystem<DoF>& s) { return solver.factorize(s); }
    Eigen::VectorXd solve(const BlockSparseSystem<DoF>& s, const Eigen::VectorXd& b) const { return solver.solve(s, b); }
  };

  Result run(std::vector<Group> T, Method method) {
    RAYSLAM_CHECK(int(T.size()) == problem_.num_variables(),
                  "pose graph: " << T.size() << " initial poses for " << problem_.num_variables() << " vertices");
    SolverOptions so = opt_.solver_options();
    so.method = method;
    AnalyzedOnce linear{linear_, analyzed_};
    const SolveSummary s = minimize(problem_, T, sys_, linear, so);
    Result res;
    res.status = s.status;
    res.iterations = s.iterations;
    res.initial_cost = s.initial_cost;
    res.final_cost = s.final_cost;
    res.log = s.log;
    res.poses = std::move(T);
    return res;
  }

  /// The gauge pose the chordal initialisation keeps: the first pinned pose.
  int anchor() const { return opt_.pinned.empty() ? 0 : opt_.pinned.front(); }

  /// The chordal initialisation anchored at anchor(), every other pinned pose at its given value.
  std::vector<Group> chordal_start(const Graph& g) const {
    std::vector<Group> T = graph::chordal_initialization(g, anchor());
    for (int p : opt_.pinned) T[std::size_t(p)] = g.initial[std::size_t(p)];
    return T;
  }

  static Result started(Result r, InitialEstimate s, const std::vector<Group>& poses) {
    r.start = s;
    r.start_poses = poses;
    return r;
  }

  /// `first` continued by `next` (run from first's poses) as one result: next's outcome, first's start and initial
  /// cost, both logs (next's numbered on), iterations and runs summed.
  static Result continued(Result first, Result next) {
    for (auto& st : next.log) st.iteration += int(first.log.size());
    first.log.insert(first.log.end(), next.log.begin(), next.log.end());
    next.log = std::move(first.log);
    next.iterations += first.iterations;
    next.runs += first.runs;
    next.start = first.start;
    next.start_poses = std::move(first.start_poses);
    next.initial_cost = first.initial_cost;
    return next;
  }

  PoseGraphOptions opt_;
  Problem problem_;
  BlockSparseSystem<DoF> sys_;
  LinearSolver linear_;
  bool analyzed_ = false;
};

}  // namespace solve
}  // namespace rayslam
