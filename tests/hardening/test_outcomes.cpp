// Outcomes, not only "no crash": each case below is a way a careless or hostile caller got a wrong answer that looked
// right — a failure reported as success, a non-finite value accepted, output that is not what it claims, a write
// error ignored, input misread, an overflowing size, a message that misleads. Each asserts the outcome: the status,
// the exact error, the values, the files.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "rayslam/eval/trajectory_error.hpp"
#include "rayslam/graph/chordal_init.hpp"
#include "rayslam/io/atomic_file.hpp"
#include "rayslam/io/command_line.hpp"
#include "rayslam/io/g2o.hpp"
#include "rayslam/io/json.hpp"
#include "rayslam/io/trajectory.hpp"
#include "rayslam/match/match.hpp"
#include "rayslam/solve/pose_graph_solver.hpp"
#include "rayslam/synth/predictor.hpp"
#include "rayslam/track/fusion.hpp"
#include "rayslam/track/tracker.hpp"

using namespace rayslam;

namespace {

std::string temp_path(const std::string& name) { return "rayslam_outcomes_" + name; }

std::string slurp(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

/// A ring of n poses with loop closures, its start rotated far from the truth (up to `spread` rad per pose).
graph::PoseGraph far_ring(int n, double spread, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<lie::SE3d> truth;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * M_PI * i / n;
    truth.emplace_back(lie::SO3d::exp(Eigen::Vector3d(0, a, 0)), Eigen::Vector3d(5 * std::cos(a), 0, 5 * std::sin(a)));
  }
  graph::PoseGraph g;
  auto add = [&](int a, int b) {
    graph::PoseEdge e;
    e.a = a;
    e.b = b;
    e.Z = truth[std::size_t(a)].inverse() * truth[std::size_t(b)];
    e.information = 100 * graph::Mat6::Identity();
    bool rep = false;
    e.sqrt_information = graph::sqrt_information(e.information, &e.information, &rep);
    graph::set_isotropic_weights(e);
    g.edges.push_back(e);
  };
  for (int i = 0; i < n; ++i) add(i, (i + 1) % n);
  for (int i = 0; i + 4 < n; i += 3) add(i, i + 4);
  g.initial = truth;
  for (int i = 1; i < n; ++i)
    g.initial[std::size_t(i)] =
        lie::SE3d(lie::SO3d::exp(spread * Eigen::Vector3d(u(rng), u(rng), u(rng))), Eigen::Vector3d::Zero()) *
        truth[std::size_t(i)];
  return g;
}

solve::PoseGraphResult<> solve_with(const graph::PoseGraph& g, solve::Method m) {
  solve::PoseGraphOptions o;
  o.method = m;
  o.max_iterations = 200;
  return solve::PoseGraphSolver<residual::G2oError>(g, o).solve(g.initial);
}

}  // namespace

// ---------------------------------------------------------------- 1. failure reported as success -----------------

TEST_CASE("outcome 1a: Gauss-Newton that stops far from the optimum says stalled, automatic and LM reach it") {
  int stalled = 0;
  for (std::uint64_t seed = 1; seed <= 12; ++seed) {
    CAPTURE(seed);
    const auto g = far_ring(24, 2.5, seed);
    const auto gn = solve_with(g, solve::Method::gauss_newton);
    const auto lm = solve_with(g, solve::Method::levenberg_marquardt);
    const auto au = solve_with(g, solve::Method::automatic);
    REQUIRE(lm.status == Status::ok);
    // ok means converged: a Gauss-Newton "ok" must be at LM's cost, anything short of it must say stalled.
    if (gn.status == Status::ok) CHECK(gn.final_cost <= lm.final_cost * (1 + 1e-4) + 1e-12);
    else CHECK(gn.status == Status::stalled);
    stalled += gn.status == Status::stalled;
    CHECK(au.status == Status::ok);
    CHECK(au.final_cost <= lm.final_cost * (1 + 1e-3) + 1e-9);
  }
  MESSAGE(stalled << " of 12 far starts stalled Gauss-Newton");
  CHECK(stalled > 0);  // the far starts do make Gauss-Newton fail
}

TEST_CASE("outcome 1b: a NaN start is invalid_input, no iterations, for every method") {
  auto g = far_ring(8, 0.1, 3);
  g.initial[3] = lie::SE3d(lie::SO3d(), Eigen::Vector3d(std::nan(""), 0, 0));
  for (auto m : {solve::Method::gauss_newton, solve::Method::levenberg_marquardt, solve::Method::automatic}) {
    const auto r = solve_with(g, m);
    CHECK(r.status == Status::invalid_input);
    CHECK(r.iterations == 0);
  }
}

TEST_CASE("outcome 1c: no iteration allowed is max_iterations, not ok") {
  const auto g = far_ring(8, 0.3, 4);
  solve::PoseGraphOptions o;
  o.max_iterations = 0;
  const auto r = solve::PoseGraphSolver<residual::G2oError>(g, o).solve(g.initial);
  CHECK(r.status == Status::max_iterations);
  CHECK(r.iterations == 0);
}

TEST_CASE("outcome 1d: a stationary ground truth has no Sim(3) scale, an RPE without pairs is an error") {
  std::vector<StampedPose> gt, est;
  for (int i = 0; i < 10; ++i) {
    gt.push_back({double(i), lie::SE3d()});
    est.push_back({double(i), lie::SE3d(lie::SO3d(), Eigen::Vector3d(0.1 * i, 0, 0))});
  }
  CHECK_THROWS_WITH_AS(eval::trajectory_ate(gt, est, eval::Alignment::sim3), doctest::Contains("stationary"), Error);
  CHECK(eval::trajectory_ate(gt, est, eval::Alignment::se3).error.rmse > 0.1);  // SE(3): defined, and not zero
  CHECK_THROWS_WITH_AS(eval::trajectory_rpe(est, est, 50, eval::Alignment::se3), doctest::Contains("no pose pair"),
                       Error);
}

// ---------------------------------------------------------------- 2. non-finite values ------------------------------

TEST_CASE("outcome 2a: quaternions of any finite magnitude normalise without overflow, huge positions are refused") {
  std::istringstream big("1 0 0 0 1e200 0 0 1e200\n2 0 0 0 1e-200 0 0 1e-200\n");
  const auto t = io::parse_tum(big, "big.tum");
  REQUIRE(t.size() == 2);
  for (const auto& p : t) {
    CHECK(p.T_WC.quaternion().coeffs().allFinite());
    CHECK(p.T_WC.quaternion().norm() == doctest::Approx(1.0));
    CHECK(std::abs(p.T_WC.quaternion().x()) == doctest::Approx(std::sqrt(0.5)));
  }
  std::istringstream far("1 1e200 0 0 0 0 0 1\n");
  CHECK_THROWS_WITH_AS(io::parse_tum(far, "far.tum"), doctest::Contains("far.tum:1"), Error);
  std::istringstream g("VERTEX_SE3:QUAT 0 0 0 0 1e300 0 0 1e300\n");
  CHECK(io::parse_g2o(g, "q.g2o").poses[0].quaternion().coeffs().allFinite());
}

TEST_CASE("outcome 2b: fusion never writes inf or NaN into the map (infinite or overflowing confidences)") {
  const float big = 3e38f, inf = std::numeric_limits<float>::infinity();
  for (auto op : {track::FusionOp::weighted_pointmap, track::FusionOp::weighted_spherical, track::FusionOp::replace,
                  track::FusionOp::indep_conf, track::FusionOp::copy}) {
    CAPTURE(int(op));
    float X[3] = {1, 2, 3}, C = big;
    const float Xn[3] = {2, 2, 4};
    track::fuse_pixel(op, X, &C, Xn, big);  // 3e38 + 3e38 overflows
    CHECK(std::isfinite(C));
    CHECK((std::isfinite(X[0]) && std::isfinite(X[1]) && std::isfinite(X[2])));
    track::fuse_pixel(op, X, &C, Xn, inf);  // an infinite confidence is unusable
    CHECK(std::isfinite(C));
    CHECK(std::isfinite(X[0]));
  }
  float X[3] = {1, 0, 0}, C = big;
  const float Xn[3] = {3, 0, 0};
  track::fuse_pixel(track::FusionOp::weighted_pointmap, X, &C, Xn, big);
  CHECK(X[0] == doctest::Approx(2.0f));  // equal weights: the midpoint, as without overflow
  float Y[3] = {std::nanf(""), 0, 0}, D = 0;
  track::fuse_pixel(track::FusionOp::weighted_pointmap, Y, &D, Xn, 2.f);  // an empty NaN pixel takes the new point
  CHECK(Y[0] == 3.f);
}

// ---------------------------------------------------------------- 3. output that is not what it claims ------------

TEST_CASE("outcome 3a: JSON has null for non-finite numbers and escapes strings") {
  io::JsonObject j;
  j.add("nan", std::nan("")).add("inf", std::numeric_limits<double>::infinity()).add("x", 0.5).add("s", "a\"b\\c\n\x01");
  CHECK(j.str() == "{\"nan\": null, \"inf\": null, \"x\": 0.5, \"s\": \"a\\\"b\\\\c\\n\\u0001\"}");
  CHECK(io::json_fixed(-std::numeric_limits<double>::infinity(), 3) == "null");
}

TEST_CASE("outcome 3b: chi2 and the SE-Sync cost use the repaired information (never negative, never NaN)") {
  // One indefinite and one all-zero information matrix.
  std::string text = "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\nVERTEX_SE3:QUAT 1 1 0 0 0 0 0 1\nVERTEX_SE3:QUAT 2 2 0 0 0 0 0 1\n";
  text += "EDGE_SE3:QUAT 0 1 0.5 0 0 0 0 0 1 -1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1\n";
  text += "EDGE_SE3:QUAT 1 2 0.5 0 0 0 0 0 1 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0\n";
  std::istringstream in(text);
  const auto g = io::to_pose_graph(io::parse_g2o(in, "rep.g2o"));
  CHECK(g.num_repaired == 2);
  const double chi2 = graph::g2o_chi2(g, g.initial), se = graph::sesync_objective(g, g.initial);
  CHECK((std::isfinite(chi2) && chi2 > 0));
  CHECK((std::isfinite(se) && se > 0));
}

// ---------------------------------------------------------------- 4. write errors ---------------------------------

TEST_CASE("outcome 4a: an output written atomically is complete or untouched") {
  const std::string p = temp_path("atomic.txt");
  io::write_file_atomically(p, [](std::ostream& o) { o << "old\n"; });
  CHECK(slurp(p) == "old\n");
  CHECK_THROWS(io::write_file_atomically(p, [](std::ostream& o) {
    o << "half of the new";
    throw Error("interrupted");
  }));
  CHECK(slurp(p) == "old\n");  // the old contents survive, no temporary is left
  std::FILE* ls = popen(("ls -a . | grep -c '^.rayslam_outcomes_atomic.txt.tmp' || true"), "r");
  char buf[16] = {0};
  REQUIRE(ls != nullptr);
  CHECK(std::fgets(buf, sizeof buf, ls) != nullptr);
  pclose(ls);
  CHECK(std::string(buf) == "0\n");
  std::remove(p.c_str());
}

TEST_CASE("outcome 4b: a full device is a write error naming the file, not a silent success") {
  if (!std::ifstream("/dev/full").good()) return;
  CHECK_THROWS_WITH_AS(io::write_tum("/dev/full", {{1.0, lie::SE3d()}}), doctest::Contains("/dev/full"), Error);
  CHECK_THROWS_WITH_AS(io::AtomicFile("/tmp"), doctest::Contains("folder"), Error);
}

// ---------------------------------------------------------------- 5. input misread -----------------------------------

TEST_CASE("outcome 5a: formats are detected from one pass over a stream, and an ambiguous guess is refused") {
  io::TrajectoryReadOptions opt;
  io::TrajectoryReadInfo info;
  std::istringstream tum_ns("1403636580863555584 0 0 0 0 0 0 1\n1403636580913555456 0 0 0 0 0 0 1\n");
  CHECK_THROWS_WITH_AS(io::parse_trajectory(tum_ns, "ns.txt", opt), doctest::Contains("--format"), Error);
  std::istringstream euroc_hdr("#timestamp [ns] px py pz qw qx qy qz\n1403636580863555584 0 0 0 1 0 0 0\n"
                               "1403636580913555456 0 0 0 1 0 0 0\n");
  const auto e = io::parse_trajectory(euroc_hdr, "mh.txt", opt, &info);
  CHECK(info.format == io::TrajectoryFormat::euroc);
  CHECK(e[1].timestamp - e[0].timestamp == doctest::Approx(0.05));
  std::istringstream tum_hdr("# timestamp tx ty tz qx qy qz qw\n1403636580863555584 0 0 0 0 0 0 1\n");
  io::parse_trajectory(tum_hdr, "tum.txt", opt, &info);
  CHECK(info.format == io::TrajectoryFormat::tum);
  std::istringstream kitti("1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 1 0 1 0 0 0 0 1 0\n");
  CHECK(io::parse_trajectory(kitti, "k.txt", opt, &info).size() == 2);
  CHECK(info.format == io::TrajectoryFormat::kitti);
}

// ---------------------------------------------------------------- 6. integer overflow ----------------------------

TEST_CASE("outcome 6: image sizes are multiplied in 64 bits and limited") {
  CHECK_THROWS_WITH_AS(check_image_size(65536, 65536, "w x h"), doctest::Contains("above the limit"), Error);
  CHECK_THROWS_AS(check_image_size(-1, 10, "w x h"), Error);
  CHECK(check_image_size(16384, 16384, "w x h") == std::size_t(1) << 28);
  CHECK_THROWS_AS(synth::Predictor(synth::Scene::around({Eigen::Vector3d::Zero()}, 1, 1.0),
                                   synth::ImagingModel::pinhole(65536, 65536, 100.0), synth::NoiseModel::none()),
                  Error);
}

// ---------------------------------------------------------------- 9. option parsing ------------------------------

TEST_CASE("outcome 9: numbers are whole strings in range, losses have a positive scale, options are declared") {
  CHECK(io::parse_integer("42", "--n") == 42);
  for (const char* bad : {"1e12", "1.9", "3abc", " 4", "", "0x10"})
    CHECK_THROWS_WITH_AS(io::parse_integer(bad, "--n", 0, 100), doctest::Contains("--n"), Error);
  CHECK_THROWS_WITH_AS(io::parse_integer("99999999999999999999", "--n"), doctest::Contains("out of range"), Error);
  CHECK(io::parse_real("2.5", "--x") == 2.5);
  for (const char* bad : {"nan", "inf", "1,5", "2.5x"}) CHECK_THROWS_AS(io::parse_real(bad, "--x"), Error);
  CHECK(io::parse_loss("huber:1.5", "--robust").scale == 1.5);
  for (const char* bad : {"huber:-1", "huber:0", "huber:nan", "huber:1abc", "huber", "tukey:1", "none:1"})
    CHECK_THROWS_WITH_AS(io::parse_loss(bad, "--robust"), doctest::Contains("--robust"), Error);
  int n = 0;
  bool f = false;
  std::string pos;
  io::CommandLine cl("prog", "usage\n");
  cl.integer("--n", &n, 1, 10).flag("--f", &f).positional("FILE", &pos);
  const char* ok[] = {"prog", "--n=3", "--f", "file"};
  CHECK(cl.parse(4, const_cast<char**>(ok)));
  CHECK((n == 3 && f && pos == "file"));
  const char* twice[] = {"prog", "--n", "3", "--n", "4", "file"};
  io::CommandLine c2("prog", "usage\n");
  c2.integer("--n", &n, 1, 10).positional("FILE", &pos);
  CHECK_THROWS_WITH_AS(c2.parse(6, const_cast<char**>(twice)), doctest::Contains("twice"), Error);
  const char* typo[] = {"prog", "--m", "3"};
  io::CommandLine c3("prog", "usage\n");
  c3.integer("--n", &n, 1, 10);
  CHECK_THROWS_WITH_AS(c3.parse(3, const_cast<char**>(typo)), doctest::Contains("unknown option '--m'"), Error);
}

TEST_CASE("outcome 9b: NaN tracking and matching parameters are errors, not silently accepted") {
  const auto n = std::numeric_limits<double>::quiet_NaN();
  const float nf = std::numeric_limits<float>::quiet_NaN();
  std::vector<float> X(3 * 16 * 16, 1.f), C(16 * 16, 1.f);
  std::vector<std::int32_t> idx(16 * 16, 0);
  std::vector<std::uint8_t> valid(16 * 16, 1);
  track::TrackInput in;
  in.X_frame = in.X_kf = PointmapView<const float>(X.data(), 16, 16);
  in.C_frame = in.C_kf = ImageView<const float, 1>(C.data(), 16, 16);
  in.idx = idx.data();
  in.valid = valid.data();
  in.q = C.data();
  for (int k = 0; k < 4; ++k) {
    track::TrackParams prm;
    if (k == 0) prm.rel_error = n;
    if (k == 1) prm.delta_norm = n;
    if (k == 2) prm.Q_conf = nf;
    if (k == 3) prm.min_match_frac = n;
    CAPTURE(k);
    CHECK_THROWS_AS(track::track(exec::seq, prm, residual::RayDistance<double>{}, robust::Huber<double>{}, in,
                                 lie::Sim3d()),
                    Error);
  }
  lie::Sim3d zero_q;
  zero_q.data()[3] = zero_q.data()[4] = zero_q.data()[5] = zero_q.data()[6] = 0.0;  // the quaternion [x y z w]
  CHECK_THROWS_WITH_AS(track::track(exec::seq, track::TrackParams{}, residual::RayDistance<double>{},
                                    robust::Huber<double>{}, in, zero_q),
                       doctest::Contains("unit quaternion"), Error);
  for (int k = 0; k < 3; ++k) {
    match::MatchParams prm;
    if (k == 0) prm.lambda_init = nf;
    if (k == 1) prm.convergence_thresh = nf;
    if (k == 2) prm.dist_thresh = nf;
    CAPTURE(k);
    CHECK_THROWS_AS(match::match(exec::seq, prm, PointmapView<const float>(X.data(), 16, 16),
                                 PointmapView<const float>(X.data(), 16, 16), ImageView<const float, 1>{},
                                 ImageView<const float, 1>{}),
                    Error);
  }
}

// ---------------------------------------------------------------- 10. messages -------------------------------------

TEST_CASE("outcome 10: a BOM is not a tag, echoes are cut, stamps keep their digits, disconnection is named") {
  std::istringstream bom("\xEF\xBB\xBFVERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n");
  CHECK(io::parse_g2o(bom, "bom.g2o").poses.size() == 1);
  std::istringstream huge("VERTEX_SE3:QUAT 0 " + std::string(100000, '7') + "x 0 0 0 0 0 1\n");
  try {
    io::parse_g2o(huge, "huge.g2o");
    FAIL("accepted");
  } catch (const Error& e) {
    CHECK(std::string(e.what()).size() < 400);
    CHECK(std::string(e.what()).find("huge.g2o:1") != std::string::npos);
  }
  std::vector<StampedPose> t = {{1403636580.863555584, lie::SE3d()}, {1403636580.813555584, lie::SE3d()}};
  CHECK_THROWS_WITH_AS(io::check_timestamps(t, "s.txt", io::TimestampOrder::strict),
                       doctest::Contains("1403636580.813555"), Error);
  graph::PoseGraph g = far_ring(6, 0.0, 1);
  g.initial.push_back(lie::SE3d());  // pose 6 has no edge
  CHECK_THROWS_WITH_AS(graph::chordal_initialization(g), doctest::Contains("pose 6 is not connected"), Error);
}

// ---------------------------------------------------------------- 11. memory ---------------------------------------

TEST_CASE("outcome 11: a trajectory above the pose limit or a runaway line fails early with the limit named") {
  std::string text;
  for (int i = 0; i < 20; ++i) text += std::to_string(i) + " 0 0 0 0 0 0 1\n";
  io::TrajectoryReadOptions opt;
  opt.max_poses = 10;
  std::istringstream in(text);
  CHECK_THROWS_WITH_AS(io::parse_trajectory(in, "long.txt", opt), doctest::Contains("more than 10 poses"), Error);
  std::istringstream line(std::string(std::size_t(3) << 20, '1'));
  CHECK_THROWS_WITH_AS(io::parse_tum(line, "runaway.txt"), doctest::Contains("line longer than"), Error);
}
