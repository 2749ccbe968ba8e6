// Trajectory readers: the real files in ../shared/data (skipped when absent) and malformed input.
#include <doctest/doctest.h>

#include <cstdio>
#include <fstream>
#include <string>

#include "rayslam/io/trajectory.hpp"

using namespace rayslam;

namespace {
std::string data(const std::string& rel) { return std::string(RAYSLAM_SOURCE_DIR) + "/../shared/data/" + rel; }
bool exists(const std::string& p) { return std::ifstream(p).good(); }
std::string temp_file(const std::string& name, const std::string& text) {
  const std::string p = "/tmp/rayslam_test_" + name;
  std::ofstream(p) << text;
  return p;
}
double path_length(const std::vector<io::StampedPose>& v) {
  double s = 0;
  for (size_t k = 1; k < v.size(); ++k) s += (v[k].T_WC.translation() - v[k - 1].T_WC.translation()).norm();
  return s;
}
}  // namespace

TEST_CASE("real trajectories: TUM fr1_xyz, EuRoC MH_01, KITTI 00") {
  const std::string tum = data("trajectories/tum_rgbd/fr1_xyz_groundtruth.txt");
  const std::string euroc = data("trajectories/euroc/droid_slam_20hz/MH_01_easy.txt");
  const std::string kitti = data("trajectories/kitti/KITTI_00_gt.txt");
  if (!exists(tum) || !exists(euroc) || !exists(kitti)) {
    MESSAGE("../shared/data not present: skipped");
    return;
  }
  const auto a = io::read_trajectory(tum);
  CHECK(a.size() == 3000);
  CHECK(path_length(a) == doctest::Approx(9.2).epsilon(0.05));  // SOURCES.md: 9.2 m
  CHECK(io::detect_format(euroc) == io::TrajectoryFormat::euroc);
  const auto b = io::read_trajectory(euroc);
  CHECK(path_length(b) == doctest::Approx(80.6).epsilon(0.05));
  CHECK(b[1].timestamp - b[0].timestamp == doctest::Approx(0.05).epsilon(0.01));
  const auto c = io::read_kitti(kitti, data("trajectories/kitti/KITTI_00_gt_times.txt"));
  CHECK(c.size() == 4541);
  CHECK(path_length(c) == doctest::Approx(3720).epsilon(0.01));
  CHECK(c[1].timestamp == doctest::Approx(0.1037359));
  const auto v = io::read_euroc(data("trajectories/euroc/full_csv/V1_02_medium_state_groundtruth_estimate0.csv"));
  CHECK(v.size() == 16702);
}

TEST_CASE("malformed trajectory files give rayslam::Error with file:line") {
  const auto bad_field = temp_file("bad.tum", "# header\n1.0 0 0 0 0 0 0 1\n2.0 0 0 x 0 0 0 1\n");
  try {
    io::read_tum(bad_field);
    FAIL("expected an error");
  } catch (const Error& e) {
    CHECK(std::string(e.what()).find(bad_field + ":3") != std::string::npos);
  }
  CHECK_THROWS_AS(io::read_tum(temp_file("short.tum", "1.0 0 0 0 0 0 1\n")), Error);       // truncated
  CHECK_THROWS_AS(io::read_tum(temp_file("long.tum", "1 0 0 0 0 0 0 1 5\n")), Error);      // extra field
  CHECK_THROWS_AS(io::read_tum(temp_file("nan.tum", "1 nan 0 0 0 0 0 1\n")), Error);       // non-finite
  CHECK_THROWS_AS(io::read_tum(temp_file("zeroq.tum", "1 0 0 0 0 0 0 0\n")), Error);       // zero quaternion
  CHECK_THROWS_AS(io::read_tum(temp_file("huge.tum", "1 1e999 0 0 0 0 0 1\n")), Error);    // overflow
  CHECK_THROWS_AS(io::read_tum(temp_file("bin.tum", std::string("\x01\x02\xff\xfe", 4))), Error);
  CHECK_THROWS_AS(io::read_tum("/nonexistent/file.txt"), Error);
  CHECK_THROWS_AS(io::read_kitti(temp_file("k.txt", "1 0 0 0 0 1 0 0 0 0 1\n")), Error);   // 11 fields
  CHECK_THROWS_AS(io::read_euroc(temp_file("e.csv", "1403636580863555584,1,2,3\n")), Error);
  CHECK_THROWS_AS(io::detect_format(temp_file("empty.txt", "# nothing\n")), Error);
  // A slightly off quaternion and rotation matrix are fixed, not rejected.
  const auto ok = io::read_tum(temp_file("off.tum", "1 0 0 0 0 0 0 1.0001\n"));
  CHECK(ok[0].T_WC.quaternion().norm() == doctest::Approx(1.0));
  const auto k = io::read_kitti(temp_file("koff.txt", "1.0001 0 0 1 0 1 0 2 0 0 0.9999 3\n"));
  CHECK(k[0].T_WC.translation().y() == 2.0);
}

TEST_CASE("TUM write/read round trip") {
  std::vector<io::StampedPose> v(3);
  for (int i = 0; i < 3; ++i)
    v[i] = {1.5 + i, lie::SE3d(lie::SO3d::exp(Eigen::Vector3d(0.1 * i, 0.2, -0.3)), Eigen::Vector3d(i, -i, 0.5))};
  const std::string p = "/tmp/rayslam_test_rt.tum";
  {
    std::ofstream f(p);
    io::write_tum(f, v);
  }
  const auto w = io::read_tum(p);
  REQUIRE(w.size() == 3);
  for (int i = 0; i < 3; ++i) {
    CHECK(w[i].timestamp == doctest::Approx(v[i].timestamp));
    CHECK((w[i].T_WC.matrix() - v[i].T_WC.matrix()).norm() < 1e-8);
  }
}
