// Bundler bundle files (io/bundler.hpp): reading, an exact round trip through the atomic writer, the BAL view of the
// same cameras, every malformed input reported with a rayslam::Error; the gtsam wheel's Balbianello.out (5 real
// photos) where its data is there (skipped otherwise).
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>

#include "rayslam/ba/bal_bundle.hpp"
#include "rayslam/core/error.hpp"
#include "rayslam/io/bundler.hpp"
#include "support/gtsam_data.hpp"

using namespace rayslam;

namespace {

// Two cameras (the second not registered), two points.
const char* kSmall =
    "# Bundle file v0.3\n"
    "3 2\n"
    "500 -0.1 0.01\n"
    "1 0 0\n0 0.8 -0.6\n0 0.6 0.8\n"
    "0.1 -0.2 0.3\n"
    "0 0 0\n0 0 0\n0 0 0\n0 0 0\n0 0 0\n"
    "450 0 0\n"
    "0 -1 0\n1 0 0\n0 0 1\n"
    "1 2 3\n"
    "0.5 0.25 -4\n"
    "255 128 0\n"
    "2 0 7 10.5 -3.25 2 1 -20 40\n"
    "-1 1 -5\n"
    "1 2 3\n"
    "1 2 0 1.5 2.5\n";

io::BundlerFile parse(const std::string& text) {
  std::istringstream in(text);
  return io::read_bundler(in, "test.out");
}

}  // namespace

TEST_CASE("Bundler: reads cameras, points, colours and views") {
  const io::BundlerFile b = parse(kSmall);
  REQUIRE(b.cameras.size() == 3);
  REQUIRE(b.points.size() == 2);
  CHECK(b.cameras[0].registered());
  CHECK(!b.cameras[1].registered());
  CHECK(b.cameras[0].R(1, 2) == -0.6);
  CHECK(b.cameras[2].t == Eigen::Vector3d(1, 2, 3));
  CHECK(b.points[0].color == Eigen::Vector3i(255, 128, 0));
  REQUIRE(b.points[0].views.size() == 2);
  CHECK(b.points[0].views[1].camera == 2);
  CHECK(b.points[0].views[0].key == 7);
  CHECK(b.points[0].views[1].uv == Eigen::Vector2d(-20, 40));
  // The BAL view: the same projection (BAL's camera is Bundler's), the unregistered camera an unobserved identity.
  const io::BalProblem bp = io::bal_from_bundler(b);
  REQUIRE(bp.observations.size() == 3);
  for (const auto& o : bp.observations) {
    const io::BundlerCamera& c = b.cameras[std::size_t(o.camera)];
    const Eigen::Vector3d P = c.R * bp.points[std::size_t(o.point)] + c.t;
    const Eigen::Vector2d p = -P.head<2>() / P.z();
    const double r2 = p.squaredNorm();
    const Eigen::Vector2d u = c.f * (1 + c.k1 * r2 + c.k2 * r2 * r2) * p;
    CHECK((io::bal_project(bp.cameras[std::size_t(o.camera)], bp.points[std::size_t(o.point)]) - u).norm() < 1e-10);
  }
  CHECK(bp.cameras[1].f == 1);
  CHECK(bp.cameras[1].rotation.norm() == 0);
}

TEST_CASE("Bundler: a write and a read give back the same numbers bit for bit, and solved cameras go back in") {
  io::BundlerFile b = parse(kSmall);
  const std::string path =
      std::string(std::getenv("TMPDIR") ? std::getenv("TMPDIR") : "/tmp") + "/rayslam_test_bundler.out";
  io::write_bundler(path, b);
  const io::BundlerFile back = io::read_bundler(path);
  std::remove(path.c_str());
  REQUIRE(back.points.size() == b.points.size());
  for (std::size_t i = 0; i < b.cameras.size(); ++i) {
    CHECK(back.cameras[i].R == b.cameras[i].R);
    CHECK(back.cameras[i].t == b.cameras[i].t);
    CHECK(back.cameras[i].k1 == b.cameras[i].k1);
  }
  for (std::size_t i = 0; i < b.points.size(); ++i) {
    CHECK(back.points[i].X == b.points[i].X);
    CHECK(back.points[i].views.back().uv == b.points[i].views.back().uv);
  }
  // update_bundler: the BAL form moved and written back; the unregistered camera stays as it was.
  io::BalProblem bp = io::bal_from_bundler(b);
  bp.cameras[0].f = 510;
  bp.cameras[0].rotation = Eigen::Vector3d(0.1, 0, 0);
  bp.points[1] = Eigen::Vector3d(1, 1, -6);
  io::update_bundler(b, bp);
  CHECK(b.cameras[0].f == 510);
  CHECK((b.cameras[0].R - Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitX()).toRotationMatrix()).norm() < 1e-15);
  CHECK(!b.cameras[1].registered());
  CHECK(b.cameras[1].R.norm() == 0);
  CHECK(b.points[1].X == Eigen::Vector3d(1, 1, -6));
}

TEST_CASE("Bundler: malformed files are errors naming the line") {
  const std::string s = kSmall;
  CHECK_THROWS_AS(parse(s.substr(0, s.size() - 6)), Error);             // truncated
  CHECK_THROWS_AS(parse(s + "1\n"), Error);                               // more data than the counts say
  CHECK_THROWS_AS(parse(s.substr(s.find('\n') + 1)), Error);              // no header
  CHECK_THROWS_AS(parse("# Bundle file v0.2\n" + s.substr(s.find('\n') + 1)), Error);
  CHECK_THROWS_AS(parse(""), Error);
  auto replaced = [&](const std::string& from, const std::string& to) {
    std::string t = s;
    const auto at = t.find(from);
    REQUIRE(at != std::string::npos);
    return t.replace(at, from.size(), to);
  };
  CHECK_THROWS_AS(parse(replaced("500 -0.1", "-500 -0.1")), Error);                      // a negative focal length
  CHECK_THROWS_AS(parse(replaced("0.1 -0.2 0.3", "nan -0.2 0.3")), Error);               // NaN
  CHECK_THROWS_AS(parse(replaced("0 0.8 -0.6", "0 0.9 -0.6")), Error);                   // R not a rotation
  CHECK_THROWS_AS(parse(replaced("2 0 7 10.5", "2 5 7 10.5")), Error);                   // a missing camera
  CHECK_THROWS_AS(parse(replaced("2 0 7 10.5 -3.25 2 1", "2 0 7 10.5 -3.25 1 1")), Error);  // an unregistered one
  CHECK_THROWS_AS(parse(replaced("255 128 0", "256 128 0")), Error);                     // a colour past 255
  CHECK_THROWS_AS(parse(replaced("3 2\n", "3 3\n")), Error);                             // a count too large
  try {
    parse(replaced("0 0.8 -0.6", "0 0.9 -0.6"));
    FAIL("a non-rotation was accepted");
  } catch (const Error& e) {
    CHECK(std::string(e.what()).find("test.out:7") != std::string::npos);
  }
  CHECK_THROWS_AS(io::read_bundler("/nonexistent/bundle.out"), Error);
}

TEST_CASE("Bundler: gtsam's Balbianello.out") {
  const std::string path = rayslam_test::gtsam_data_file("Balbianello.out");
  if (path.empty()) {
    MESSAGE("the gtsam wheel's data is absent (scripts/test_venv.sh, or RAYSLAM_GTSAM_DATA): skipped");
    return;
  }
  const io::BundlerFile b = io::read_bundler(path);
  CHECK(b.cameras.size() == 5);
  CHECK(b.points.size() == 544);
  // The cost ½Σ‖π(X) − u‖² at the file's estimate equals GTSAM's (SfmData.FromBundlerFile, each camera's project):
  // 126.92832321247148 over 1417 views, measured with the gtsam 4.3 wheel — the same convention.
  const io::BalProblem bp = io::bal_from_bundler(b);
  CHECK(bp.observations.size() == 1417);
  CHECK(std::abs(ba::bal_cost(bp) - 126.92832321247148) < 1e-9 * 126.93);
}
