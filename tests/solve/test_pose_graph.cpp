// Pose graphs: residual Jacobians against central differences, g2o I/O errors, information repair, the solvers on
// the small real graphs, chordal initialisation, gauge pinning, statuses.
#include <doctest/doctest.h>

#include <fstream>
#include <random>
#include <sstream>

#include "rayslam/graph/chordal_init.hpp"
#include "rayslam/io/g2o.hpp"
#include "rayslam/solve/pose_graph_solver.hpp"
#include "support/property.hpp"

using namespace rayslam;
using rayslam_test::check_property;
using rayslam_test::Trial;

namespace {

std::string data(const std::string& f) { return std::string(RAYSLAM_SOURCE_DIR) + "/../shared/data/posegraph/" + f; }
bool exists(const std::string& p) { return std::ifstream(p).good(); }

graph::PoseEdge random_edge(std::mt19937_64& rng) {
  graph::PoseEdge e;
  e.Z = lie::SE3d::sample_uniform(rng, 1.0);
  Eigen::Matrix<double, 6, 6> A = Eigen::Matrix<double, 6, 6>::Random();
  e.information = A * A.transpose() + Eigen::Matrix<double, 6, 6>::Identity();
  bool rep;
  e.sqrt_information = graph::sqrt_information(e.information, nullptr, &rep);
  e.kappa = 2.0;
  e.tau = 5.0;
  return e;
}

graph::Sim3PoseEdge random_sim3_edge(std::mt19937_64& rng) {
  graph::Sim3PoseEdge e;
  e.Z = lie::Sim3d::sample_uniform(rng, 1.0, 0.3);
  Eigen::Matrix<double, 7, 7> A = Eigen::Matrix<double, 7, 7>::Random();
  e.sqrt_information = (A * A.transpose() + Eigen::Matrix<double, 7, 7>::Identity()).llt().matrixU();
  return e;
}

/// Worst relative error of the model's J_a, J_b against central differences over 1000 random edges.
template <class Model, class MakeEdge>
double jacobian_error(std::mt19937_64& rng, MakeEdge make_edge) {
  using G = typename Model::Group;
  constexpr int D = G::DoF;
  const Model m;
  double worst = 0;
  for (int t = 0; t < 1000; ++t) {
    const auto e = make_edge(rng);
    const G A = G::exp(G::Tangent::Random());
    // B near A·Z so that D is moderate (θ < π), as at any sensible linearisation point.
    const G B = A * e.Z * G::exp(0.3 * G::Tangent::Random());
    Eigen::Matrix<double, Model::Dim, 1> r, rp, rm;
    Eigen::Matrix<double, Model::Dim, D> Ja, Jb, Na, Nb;
    m.evaluate(e, A, B, &r, &Ja, &Jb);
    for (int i = 0; i < D; ++i) {
      typename G::Tangent d = G::Tangent::Zero();
      d[i] = 1e-6;
      m.evaluate(e, G::exp(d) * A, B, &rp, nullptr, nullptr);
      m.evaluate(e, G::exp(-d) * A, B, &rm, nullptr, nullptr);
      Na.col(i) = (rp - rm) / 2e-6;
      m.evaluate(e, A, G::exp(d) * B, &rp, nullptr, nullptr);
      m.evaluate(e, A, G::exp(-d) * B, &rm, nullptr, nullptr);
      Nb.col(i) = (rp - rm) / 2e-6;
    }
    worst = std::max(worst, (Ja - Na).norm() / std::max(1.0, Ja.norm()));
    worst = std::max(worst, (Jb - Nb).norm() / std::max(1.0, Jb.norm()));
  }
  return worst;
}

}  // namespace

TEST_CASE("pose-graph residual Jacobians equal central differences") {
  std::mt19937_64 rng(rayslam_test::seed_for("pgo jacobians"));
  INFO("seed " << rayslam_test::seed_for("pgo jacobians"));
  CHECK(jacobian_error<residual::G2oError>(rng, random_edge) < 1e-6);
  CHECK(jacobian_error<residual::LogError>(rng, random_edge) < 1e-6);
  CHECK(jacobian_error<residual::Chordal>(rng, random_edge) < 1e-6);
  CHECK(jacobian_error<residual::Sim3LogError>(rng, random_sim3_edge) < 1e-6);
}

TEST_CASE("g2o reader: malformed input gives rayslam::Error with file:line") {
  auto parse = [](const std::string& s) {
    std::istringstream in(s);
    return io::parse_g2o(in, "test.g2o");
  };
  const std::string v0 = "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n", v1 = "VERTEX_SE3:QUAT 1 1 0 0 0 0 0 1\n";
  std::string info;
  for (int i = 0; i < 6; ++i)
    for (int j = i; j < 6; ++j) info += i == j ? " 1" : " 0";
  const std::string e01 = "EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1" + info + "\n";
  CHECK(parse(v0 + v1 + e01).edges.size() == 1);
  try {
    parse(v0 + "VERTEX_SE3:QUAT 1 1 0 0\n");
    FAIL("expected an error");
  } catch (const Error& e) {
    CHECK(std::string(e.what()).find("test.g2o:2") != std::string::npos);
  }
  CHECK_THROWS_AS(parse(v0 + v1 + "EDGE_SE2 0 1 1 0 0 1 0 1 0 1\n"), Error);               // unknown tag
  CHECK_THROWS_AS(parse(v0 + "EDGE_SE3:QUAT 0 7 1 0 0 0 0 0 1" + info + "\n"), Error);      // missing vertex
  CHECK_THROWS_AS(parse(v0 + v0), Error);                                                   // duplicate vertex
  CHECK_THROWS_AS(parse("VERTEX_SE3:QUAT 0 nan 0 0 0 0 0 1\n"), Error);                     // NaN
  CHECK_THROWS_AS(parse("VERTEX_SE3:QUAT 0 1e999 0 0 0 0 0 1\n"), Error);                   // overflow
  CHECK_THROWS_AS(parse("VERTEX_SE3:QUAT 0.5 0 0 0 0 0 0 1\n"), Error);                     // non-integer id
  CHECK_THROWS_AS(parse(v0 + v1 + "EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1 1 0\n"), Error);         // truncated
  CHECK_THROWS_AS(parse(v0 + "EDGE_SE3:QUAT 0 0 1 0 0 0 0 0 1" + info + "\n"), Error);      // self edge
  CHECK_THROWS_AS(parse(""), Error);                                                        // empty
  CHECK_THROWS_AS(io::read_g2o("/nonexistent.g2o"), Error);
  // Round trip through write_g2o.
  const auto g = parse(v0 + v1 + e01);
  std::ostringstream out;
  io::write_g2o(out, g, g.poses);
  std::istringstream back(out.str());
  const auto h = io::parse_g2o(back, "rt");
  CHECK(h.poses.size() == 2);
  CHECK((h.edges[0].information - g.edges[0].information).norm() == 0.0);
}

TEST_CASE("indefinite information matrices are repaired as documented") {
  Eigen::Matrix<double, 6, 6> O = Eigen::Matrix<double, 6, 6>::Identity();
  O(0, 0) = -1e-3;  // indefinite
  Eigen::Matrix<double, 6, 6> R;
  bool repaired = false;
  const auto S = graph::sqrt_information(O, &R, &repaired);
  CHECK(repaired);
  CHECK((S.transpose() * S - R).norm() < 1e-12);
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> es(R);
  CHECK(es.eigenvalues().minCoeff() >= 1e-9 * 0.999);
  bool rep2 = true;
  graph::sqrt_information(Eigen::Matrix<double, 6, 6>::Identity(), nullptr, &rep2);
  CHECK_FALSE(rep2);
  Eigen::Matrix<double, 6, 6> bad = Eigen::Matrix<double, 6, 6>::Identity();
  bad(2, 3) = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(graph::sqrt_information(bad, nullptr, &rep2), Error);
}

TEST_CASE("a noise-free synthetic graph is solved exactly by every model, method and linear solver") {
  std::mt19937_64 rng(3);
  graph::PoseGraph g;
  std::vector<lie::SE3d> truth;
  for (int i = 0; i < 30; ++i) truth.push_back(lie::SE3d::sample_uniform(rng, 5.0));
  auto add = [&](int a, int b) {
    graph::PoseEdge e;
    e.a = a;
    e.b = b;
    e.Z = truth[a].inverse() * truth[b];
    e.information = Eigen::Matrix<double, 6, 6>::Identity() * 10;
    bool r;
    e.sqrt_information = graph::sqrt_information(e.information, nullptr, &r);
    g.edges.push_back(e);
  };
  for (int i = 0; i + 1 < 30; ++i) add(i, i + 1);
  for (int i = 0; i + 5 < 30; i += 3) add(i, i + 5);
  g.initial = truth;
  for (size_t i = 1; i < g.initial.size(); ++i)
    g.initial[i] = lie::SE3d::exp(0.05 * lie::SE3d::Tangent::Random()) * truth[i];
  std::vector<solve::LinearSolverKind> kinds = {solve::LinearSolverKind::eigen_ldlt, solve::LinearSolverKind::dense};
#ifdef RAYSLAM_HAS_CHOLMOD
  kinds.push_back(solve::LinearSolverKind::cholmod_supernodal);
  kinds.push_back(solve::LinearSolverKind::cholmod_simplicial);
#endif
  for (auto kind : kinds) {
    for (auto method : {solve::Method::gauss_newton, solve::Method::levenberg_marquardt}) {
      solve::PoseGraphOptions opt;
      opt.linear_solver = kind;
      opt.method = method;
      opt.max_iterations = 50;
      auto check = [&](const solve::PoseGraphResult<>& r) {
        CAPTURE(solve::to_string(kind));
        CHECK(r.status == Status::ok);
        double err = 0;
        for (size_t i = 0; i < truth.size(); ++i) err = std::max(err, (r.poses[i].matrix() - truth[i].matrix()).norm());
        CHECK(err < 1e-8);
        CHECK(r.poses[0].matrix() == g.initial[0].matrix());  // the pinned gauge pose did not move
      };
      check(solve::PoseGraphSolver<residual::G2oError>(g, opt).solve(g.initial));
      check(solve::PoseGraphSolver<residual::LogError>(g, opt).solve(g.initial));
      check(solve::PoseGraphSolver<residual::Chordal>(g, opt).solve(g.initial));
    }
  }
  // Chordal initialisation alone is exact on noise-free data.
  const auto c = graph::chordal_initialization(g);
  double err = 0;
  for (size_t i = 0; i < truth.size(); ++i) err = std::max(err, (c[i].matrix() - truth[i].matrix()).norm());
  CHECK(err < 1e-8);
  // Marginal covariance: symmetric positive definite, zero for the pinned pose.
  solve::PoseGraphSolver<residual::G2oError> s(g, solve::PoseGraphOptions{});
  s.solve(truth);
  const auto cov = s.marginal_covariance(7);
  CHECK((cov - cov.transpose()).norm() < 1e-12);
  CHECK(Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>>(cov).eigenvalues().minCoeff() > 0);
  CHECK(s.marginal_covariance(0).norm() == 0.0);
}

TEST_CASE("disconnected graphs and a single pose") {
  graph::PoseGraph g;
  g.initial = {lie::SE3d(), lie::SE3d(), lie::SE3d()};
  graph::PoseEdge e;
  e.a = 0;
  e.b = 1;
  g.edges.push_back(e);  // pose 2 is disconnected: its block is singular
  CHECK(solve::PoseGraphSolver<residual::G2oError>(g, solve::PoseGraphOptions{}).solve(g.initial).status ==
        Status::singular);
  CHECK_THROWS_AS(graph::chordal_initialization(g), Error);
  graph::PoseGraph one;
  one.initial = {lie::SE3d::exp(lie::SE3d::Tangent::Constant(0.1))};
  const auto r = solve::PoseGraphSolver<residual::G2oError>(one, solve::PoseGraphOptions{}).solve(one.initial);
  CHECK(r.status == Status::ok);
  CHECK(r.poses[0].matrix() == one.initial[0].matrix());
  solve::PoseGraphOptions bad;
  bad.pinned = {5};
  CHECK_THROWS_AS(solve::PoseGraphSolver<residual::G2oError>(one, bad), Error);
}

TEST_CASE("real graphs: smallGrid3D and tinyGrid3D converge, chordal reaches the same optimum from both starts") {
  if (!exists(data("smallGrid3D.g2o"))) {
    MESSAGE("../shared/data not present: skipped");
    return;
  }
  for (const char* f : {"tinyGrid3D.g2o", "smallGrid3D.g2o"}) {
    const graph::PoseGraph g = io::to_pose_graph(io::read_g2o(data(f)));
    solve::PoseGraphOptions opt;
    const auto a = solve::PoseGraphSolver<residual::Chordal>(g, opt).solve(g.initial);
    const auto b = solve::PoseGraphSolver<residual::Chordal>(g, opt).solve(graph::chordal_initialization(g));
    CAPTURE(f);
    CHECK(a.status == Status::ok);
    CHECK(graph::sesync_objective(g, a.poses) == doctest::Approx(graph::sesync_objective(g, b.poses)).epsilon(1e-6));
    const auto c = solve::PoseGraphSolver<residual::G2oError>(g, opt).solve(g.initial);
    CHECK(graph::g2o_chi2(g, c.poses) <= graph::g2o_chi2(g, g.initial));
    opt.method = solve::Method::levenberg_marquardt;
    const auto d = solve::PoseGraphSolver<residual::G2oError>(g, opt).solve(g.initial);
    CHECK(graph::g2o_chi2(g, d.poses) == doctest::Approx(graph::g2o_chi2(g, c.poses)).epsilon(1e-6));
  }
}

TEST_CASE("Sim(3) pose graphs: exact recovery of a noise-free graph with scale drift") {
  std::mt19937_64 rng(rayslam_test::seed_for("sim3 pgo"));
  graph::Sim3PoseGraph g;
  std::vector<lie::Sim3d> truth;
  for (int i = 0; i < 20; ++i) truth.push_back(lie::Sim3d::sample_uniform(rng, 4.0, 0.4));
  const Eigen::Matrix<double, 7, 7> S = Eigen::Matrix<double, 7, 7>::Identity() * 3.0;
  for (int i = 0; i + 1 < 20; ++i) g.edges.push_back({i, i + 1, truth[i].inverse() * truth[i + 1], S});
  for (int i = 0; i + 7 < 20; i += 4) g.edges.push_back({i, i + 7, truth[i].inverse() * truth[i + 7], S});
  g.initial = truth;
  for (size_t i = 1; i < truth.size(); ++i) g.initial[i] = lie::Sim3d::exp(0.05 * lie::Sim3d::Tangent::Random()) * truth[i];
  for (auto method : {solve::Method::gauss_newton, solve::Method::levenberg_marquardt}) {
    solve::PoseGraphOptions opt;
    opt.method = method;
    opt.relative_decrease = 1e-14;
    opt.linear_solver = solve::LinearSolverKind::eigen_ldlt;
    solve::PoseGraphSolver<residual::Sim3LogError> s(g, opt);
    const auto r = s.solve(g.initial);
    REQUIRE(r.status == Status::ok);
    double err = 0;
    for (size_t i = 0; i < truth.size(); ++i) err = std::max(err, (r.poses[i].matrix() - truth[i].matrix()).norm());
    CHECK(err < 1e-8);
    const auto cov = s.marginal_covariance(5);
    CHECK(Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 7, 7>>(cov).eigenvalues().minCoeff() > 0);
  }
}
