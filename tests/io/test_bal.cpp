// BAL files (io/bal.hpp): reading, the projection's convention, an exact round trip through the atomic writer, and
// every malformed input reported with a rayslam::Error; the gtsam wheel's dubrovnik-3-7-pre.txt where
// the gtsam wheel is in the test venv or RAYSLAM_GTSAM_DATA points at its Data folder (skipped otherwise).
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>

#include "rayslam/core/error.hpp"
#include "rayslam/io/bal.hpp"
#include "support/gtsam_data.hpp"

using namespace rayslam;

namespace {

const char* kSmall =
    "2 2 3\n"
    "0 0 -10.5 3.25\n"
    "1 0 4 5\n"
    "1 1 -1e-3 2.5e2\n"
    "0.01 0.02 0.03 0.1 0.2 0.3 500 -1e-7 2e-13\n"
    "0\n0\n0\n0\n0\n-5\n400\n0\n0\n"
    "1 2 -8\n"
    "0.5 -0.5 -7\n";

io::BalProblem parse(const std::string& text) {
  std::istringstream in(text);
  return io::read_bal(in, "test.bal");
}

}  // namespace

TEST_CASE("BAL: reads counts, observations, cameras and points in any layout") {
  const io::BalProblem bp = parse(kSmall);
  REQUIRE(bp.cameras.size() == 2);
  REQUIRE(bp.points.size() == 2);
  REQUIRE(bp.observations.size() == 3);
  CHECK(bp.observations[2].camera == 1);
  CHECK(bp.observations[2].point == 1);
  CHECK(bp.observations[2].uv == Eigen::Vector2d(-1e-3, 2.5e2));
  CHECK(bp.cameras[0].rotation == Eigen::Vector3d(0.01, 0.02, 0.03));
  CHECK(bp.cameras[0].f == 500);
  CHECK(bp.cameras[0].k2 == 2e-13);
  CHECK(bp.cameras[1].translation == Eigen::Vector3d(0, 0, -5));
  CHECK(bp.points[1] == Eigen::Vector3d(0.5, -0.5, -7));
  // The camera looks down −z: a point on its −z axis projects to the centre, one to its +x to u > 0.
  io::BalCamera c;
  c.f = 100;
  CHECK(io::bal_project(c, Eigen::Vector3d(0, 0, -2)).norm() == 0);
  CHECK(io::bal_project(c, Eigen::Vector3d(1, 0, -2)).x() == doctest::Approx(50));
}

TEST_CASE("BAL: a write and a read give back the same numbers bit for bit") {
  const io::BalProblem bp = parse(kSmall);
  const std::string path = std::string(std::getenv("TMPDIR") ? std::getenv("TMPDIR") : "/tmp") + "/rayslam_test_bal.txt";
  io::write_bal(path, bp);
  const io::BalProblem back = io::read_bal(path);
  std::remove(path.c_str());
  REQUIRE(back.observations.size() == bp.observations.size());
  for (std::size_t i = 0; i < bp.observations.size(); ++i) CHECK(back.observations[i].uv == bp.observations[i].uv);
  for (std::size_t i = 0; i < bp.cameras.size(); ++i) {
    CHECK(back.cameras[i].rotation == bp.cameras[i].rotation);
    CHECK(back.cameras[i].k1 == bp.cameras[i].k1);
  }
  for (std::size_t i = 0; i < bp.points.size(); ++i) CHECK(back.points[i] == bp.points[i]);
  io::BalProblem bad = bp;
  bad.observations[0].point = 9;
  CHECK_THROWS_AS(io::write_bal(path, bad), Error);
}

TEST_CASE("BAL: malformed files are errors naming the line") {
  const std::string s = kSmall;
  CHECK_THROWS_AS(parse(s.substr(0, s.size() - 4)), Error);                    // truncated
  CHECK_THROWS_AS(parse(s + "1\n"), Error);                                      // more data than the counts say
  CHECK_THROWS_AS(parse("2 2 4" + s.substr(5)), Error);                          // an observation count too large
  CHECK_THROWS_AS(parse("2 2 3\n0 0 nan 3\n" + s.substr(s.find("1 0 4"))), Error);  // NaN
  CHECK_THROWS_AS(parse("2 2 3\n2 0 1 3\n" + s.substr(s.find("1 0 4"))), Error);    // a missing camera
  CHECK_THROWS_AS(parse("2 2 3\n0 2 1 3\n" + s.substr(s.find("1 0 4"))), Error);    // a missing point
  CHECK_THROWS_AS(parse("2.5 2 3\n"), Error);                                    // a count that is no integer
  CHECK_THROWS_AS(parse("-1 2 3\n"), Error);
  CHECK_THROWS_AS(parse(""), Error);
  std::string neg = s;
  neg.replace(neg.find(" 500 "), 5, " -500 ");
  try {
    parse(neg);
    FAIL("a negative focal length was accepted");
  } catch (const Error& e) {
    CHECK(std::string(e.what()).find("test.bal:5") != std::string::npos);
    CHECK(std::string(e.what()).find("focal length") != std::string::npos);
  }
  CHECK_THROWS_AS(io::read_bal("/nonexistent/problem.txt"), Error);
}

TEST_CASE("BAL: gtsam's dubrovnik-3-7-pre.txt") {
  const std::string path = rayslam_test::gtsam_data_file("dubrovnik-3-7-pre.txt");
  if (path.empty()) {
    MESSAGE("the gtsam wheel's data is absent (scripts/test_venv.sh, or RAYSLAM_GTSAM_DATA): skipped");
    return;
  }
  const io::BalProblem bp = io::read_bal(path);
  CHECK(bp.cameras.size() == 3);
  CHECK(bp.points.size() == 7);
  // The cost ½Σ‖π(X) − u‖² at the file's estimate equals GTSAM's (readBal, PinholeCamera<Cal3Bundler>::project):
  // 2764.2199844221705, measured with the gtsam 4.3 wheel — the same convention.
  double cost = 0;
  for (const auto& o : bp.observations)
    cost += 0.5 * (io::bal_project(bp.cameras[std::size_t(o.camera)], bp.points[std::size_t(o.point)]) - o.uv).squaredNorm();
  MESSAGE("dubrovnik-3-7: " << bp.observations.size() << " observations, cost " << cost);
  CHECK(bp.observations.size() == 19);
  CHECK(std::abs(cost - 2764.2199844221705) < 1e-9 * 2764.22);
}
