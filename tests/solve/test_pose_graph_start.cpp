// Where a pose-graph solve starts (PoseGraphSolver::solve(InitialEstimate)): `automatic` on hard starts (the
// odometry of a noisy sphere and torus, where the file's poses cost many iterations), on a graph where Gauss–Newton
// from the chordal start stalls (parking-garage: dog-leg takes over), against the optimum reached from the truth over
// seeded random graphs, on graphs in pieces, and with several pinned poses; the dog-leg method itself; and the
// synthetic benchmark graphs.
#include <doctest/doctest.h>

#include <cmath>
#include <fstream>
#include <random>
#include <string>

#include "rayslam/io/g2o.hpp"
#include "rayslam/solve/pose_graph_solver.hpp"
#include "rayslam/synth/pose_graph_scene.hpp"
#include "support/property.hpp"

using namespace rayslam;
using rayslam_test::check_property;
using rayslam_test::Trial;
using solve::InitialEstimate;

namespace {

solve::PoseGraphResult<> solve_from(const graph::PoseGraph& g, InitialEstimate init, solve::Method m,
                                    int max_iterations = 100) {
  solve::PoseGraphOptions o;
  o.method = m;
  o.max_iterations = max_iterations;
  return solve::PoseGraphSolver<residual::G2oError>(g, o).solve(init);
}

double worst_pose_error(const std::vector<lie::SE3d>& a, const std::vector<lie::SE3d>& b) {
  double w = 0;
  for (std::size_t i = 0; i < a.size(); ++i) w = std::max(w, (a[i].matrix() - b[i].matrix()).cwiseAbs().maxCoeff());
  return w;
}

}  // namespace

TEST_CASE("synthetic sphere and torus graphs: whitened noise of unit variance, odometry composes to the truth") {
  for (const auto& s : {synth::sphere_graph(4, 6, 10, {1e-12, 1e-12}, 1),
                        synth::torus_graph(5, 6, 8, 3, {1e-12, 1e-12}, 2)}) {
    CHECK(s.graph.num_poses() == int(s.truth.size()));
    CHECK(worst_pose_error(s.graph.initial, s.truth) < 1e-9);
    for (const auto& e : s.graph.edges) {
      CHECK(e.a != e.b);
      CHECK(!e.repaired);
    }
  }
  // At the truth each edge's whitened g2o error is its N(0, I₆) draw (to first order): χ² ≈ 6 per edge.
  const auto sphere = synth::sphere_graph(50, 50, 100, {0.05, 0.01}, 1);
  CHECK(sphere.graph.edges.size() == 4949);  // sphere2500's size
  CHECK(graph::g2o_chi2(sphere.graph, sphere.truth) / (6.0 * 4949) == doctest::Approx(1.0).epsilon(0.05));
  const auto torus = synth::torus_graph(100, 50, 30, 10, {0.05, 0.01}, 2);
  CHECK(torus.graph.num_poses() == 5000);
  CHECK(graph::g2o_chi2(torus.graph, torus.truth) / (6.0 * double(torus.graph.edges.size())) ==
        doctest::Approx(1.0).epsilon(0.05));
  CHECK_THROWS_AS(synth::sphere_graph(1, 6, 10, {0.1, 0.1}, 1), Error);
  CHECK_THROWS_AS(synth::torus_graph(5, 6, 3, 8, {0.1, 0.1}, 1), Error);
  CHECK_THROWS_AS(synth::sphere_graph(4, 6, 10, {0.0, 0.1}, 1), Error);
}

TEST_CASE("automatic start on hard starts: the chordal basin where the file's odometry is far") {
  // Large odometry noise: the dead-reckoned start is far from the optimum (sphere_bignoise / torus3D style).
  for (const auto& s : {synth::sphere_graph(12, 12, 20, {0.5, 0.2}, 3), synth::torus_graph(20, 12, 12, 4, {0.3, 0.15}, 4)}) {
    const auto& g = s.graph;
    const auto file = solve_from(g, InitialEstimate::given, solve::Method::automatic, 500);
    const auto chordal = solve_from(g, InitialEstimate::chordal, solve::Method::automatic);
    const auto autom = solve_from(g, InitialEstimate::automatic, solve::Method::automatic);
    MESSAGE("file start " << file.iterations << " iterations, chi2 " << graph::g2o_chi2(g, file.poses)
                          << "; chordal " << chordal.iterations << ", " << graph::g2o_chi2(g, chordal.poses)
                          << "; automatic " << autom.iterations << " in " << autom.runs << " runs from "
                          << std::string(solve::to_string(autom.start)) << ", " << graph::g2o_chi2(g, autom.poses));
    CHECK(autom.status == Status::ok);
    CHECK(autom.start == InitialEstimate::chordal);
    CHECK(autom.final_cost <= chordal.final_cost * (1 + 1e-6));
    CHECK(autom.final_cost <= file.final_cost * (1 + 1e-6));
    CHECK(autom.iterations < file.iterations);
    CHECK(autom.start_poses.size() == g.initial.size());
    CHECK(autom.poses[0].matrix() == g.initial[0].matrix());  // the gauge pose kept its value
    CHECK(int(autom.log.size()) >= autom.iterations);
    for (std::size_t k = 0; k < autom.log.size(); ++k) CHECK(autom.log[k].iteration == int(k) + 1);
  }
}

TEST_CASE("automatic start on parking-garage: Gauss-Newton from chordal stalls, dog-leg reaches the optimum") {
  std::ifstream probe(std::string(RAYSLAM_SOURCE_DIR) + "/../shared/data/posegraph/parking-garage.g2o");
  if (!probe) {
    MESSAGE("../shared/data/posegraph/parking-garage.g2o absent: skipped");
    return;
  }
  const auto g = io::to_pose_graph(io::read_g2o(std::string(RAYSLAM_SOURCE_DIR) + "/../shared/data/posegraph/parking-garage.g2o"));
  const auto r = solve_from(g, InitialEstimate::automatic, solve::Method::automatic);
  const auto file = solve_from(g, InitialEstimate::given, solve::Method::gauss_newton);
  CHECK(r.status == Status::ok);
  CHECK(r.start == InitialEstimate::chordal);
  CHECK(r.runs == 2);
  CHECK(r.iterations <= 8);
  CHECK(r.final_cost == doctest::Approx(file.final_cost).epsilon(1e-6));  // the optimum GN reaches from the file
  CHECK(graph::g2o_chi2(g, r.poses) == doctest::Approx(1.23869).epsilon(1e-5));
  CHECK(graph::sesync_objective(g, r.start_poses) ==
        doctest::Approx(graph::sesync_objective(g, graph::chordal_initialization(g))));
  // Gauss–Newton alone from the chordal start: stalled at its first step.
  const auto gn = solve_from(g, InitialEstimate::automatic, solve::Method::gauss_newton);
  CHECK(gn.status == Status::stalled);
  CHECK(gn.iterations == 0);
  // Dog-leg from the file's poses: the same optimum.
  const auto dl = solve_from(g, InitialEstimate::given, solve::Method::dogleg);
  CHECK(dl.status == Status::ok);
  CHECK(dl.final_cost == doctest::Approx(file.final_cost).epsilon(1e-6));
}

TEST_CASE("automatic start reaches the optimum of the truth's basin (property)") {
  check_property("automatic start vs the truth's optimum", 1000, [&](auto& rng, int t) {
    std::uniform_real_distribution<double> sr(0.005, 0.3), st(0.01, 0.5);
    const std::uint64_t seed = rng();
    auto s = t % 2 ? synth::sphere_graph(3, 5, 4, {st(rng), sr(rng)}, seed)
                   : synth::torus_graph(4, 4, 5, 2, {st(rng), sr(rng)}, seed);
    const auto a = solve_from(s.graph, InitialEstimate::automatic, solve::Method::automatic);
    s.graph.initial = s.truth;  // the reference: the minimum whose basin holds the truth
    const auto ref = solve_from(s.graph, InitialEstimate::given, solve::Method::automatic);
    // Both stop at a relative decrease of 1e-6 per step, so the same minimum agrees to about 1e-5 of the cost.
    const double excess = (a.final_cost - ref.final_cost) / std::max(ref.final_cost, 1e-300);
    double bad = excess > 1e-5 ? excess : 0.0;
    if (a.status != Status::ok) bad += 1.0;
    return Trial{bad, 0.0, "automatic's cost above the truth-started optimum (relative), or not converged"};
  });
}

TEST_CASE("dog-leg: reaches Gauss-Newton's optimum, reuses its steps after a rejection, reports a singular system") {
  const auto s = synth::torus_graph(8, 6, 6, 2, {0.2, 0.1}, 5);
  solve::PoseGraphOptions o;
  o.method = solve::Method::dogleg;
  o.max_iterations = 200;
  solve::PoseGraphSolver<residual::G2oError> dl(s.graph, o);
  const auto r = dl.solve(s.graph.initial);
  o.method = solve::Method::automatic;
  const auto ref = solve::PoseGraphSolver<residual::G2oError>(s.graph, o).solve(s.truth);
  CHECK(r.status == Status::ok);
  CHECK(r.final_cost == doctest::Approx(ref.final_cost).epsilon(1e-6));
  double prev = r.initial_cost;
  for (const auto& st : r.log) {  // the cost never rises; a rejected step shrinks the radius
    if (st.accepted) {
      CHECK(st.cost <= prev);
      prev = st.cost;
    }
    CHECK(st.lambda > 0);
  }
  graph::PoseGraph g;
  g.initial = {lie::SE3d(), lie::SE3d(), lie::SE3d()};
  graph::PoseEdge e;
  e.a = 0;
  e.b = 1;
  g.edges.push_back(e);
  CHECK(solve::PoseGraphSolver<residual::G2oError>(g, o).solve(g.initial).status == Status::singular);
  o.method = solve::Method::dogleg;
  CHECK(solve::PoseGraphSolver<residual::G2oError>(g, o).solve(g.initial).status == Status::singular);
}

TEST_CASE("starts on a graph in pieces and with several pinned poses") {
  graph::PoseGraph g;
  g.initial = {lie::SE3d(), lie::SE3d(), lie::SE3d()};
  graph::PoseEdge e;
  e.a = 0;
  e.b = 1;
  g.edges.push_back(e);  // pose 2 has no edge
  CHECK(graph::connectivity(g).components == 2);
  CHECK(graph::connectivity(g).first_unreached == 2);
  const auto r = solve_from(g, InitialEstimate::automatic, solve::Method::automatic);
  CHECK(r.status == Status::singular);  // a status, as from the file's poses
  CHECK(r.start == InitialEstimate::given);
  CHECK_THROWS_WITH_AS(solve_from(g, InitialEstimate::chordal, solve::Method::automatic),
                       doctest::Contains("not connected"), Error);
  CHECK_THROWS_WITH_AS(solve::initial_estimate_from_string("odometry"), doctest::Contains("auto, file or chordal"),
                       Error);
  CHECK(solve::initial_estimate_from_string("file") == InitialEstimate::given);

  // Pinned poses 0 and 5 keep their given values from the chordal start (the chordal anchor is pose 0).
  auto s = synth::sphere_graph(4, 6, 10, {0.2, 0.1}, 9);
  s.graph.initial[5] = s.truth[5];
  solve::PoseGraphOptions o;
  o.pinned = {0, 5};
  for (auto init : {InitialEstimate::chordal, InitialEstimate::automatic}) {
    const auto p = solve::PoseGraphSolver<residual::G2oError>(s.graph, o).solve(init);
    CHECK(p.status == Status::ok);
    CHECK(p.start_poses[5].matrix() == s.graph.initial[5].matrix());
    CHECK(p.poses[5].matrix() == s.graph.initial[5].matrix());
    CHECK(p.poses[0].matrix() == s.graph.initial[0].matrix());
  }
}
