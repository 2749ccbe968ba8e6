// Timestamp order, empty files and the index-stamped format of io/trajectory.hpp.
#include <doctest/doctest.h>

#include <fstream>
#include <string>

#include "rayslam/io/trajectory.hpp"

using namespace rayslam;

namespace {
std::string temp_file(const std::string& name, const std::string& text) {
  const std::string p = "/tmp/rayslam_order_" + name;
  std::ofstream(p) << text;
  return p;
}
std::string data(const std::string& rel) { return std::string(RAYSLAM_SOURCE_DIR) + "/../shared/data/" + rel; }
}  // namespace

TEST_CASE("unsorted and duplicate timestamps: strict is an error naming the pose, sort_and_dedupe repairs") {
  const auto dup = temp_file("dup.tum", "1 0 0 0 0 0 0 1\n2 1 0 0 0 0 0 1\n2 5 0 0 0 0 0 1\n3 2 0 0 0 0 0 1\n");
  const auto uns = temp_file("uns.tum", "1 0 0 0 0 0 0 1\n3 2 0 0 0 0 0 1\n2 1 0 0 0 0 0 1\n");
  try {
    io::read_trajectory(dup);
    FAIL("duplicate accepted");
  } catch (const Error& e) {
    CHECK(std::string(e.what()).find("repeats timestamp") != std::string::npos);
  }
  try {
    io::read_trajectory(uns);
    FAIL("unsorted accepted");
  } catch (const Error& e) {
    CHECK(std::string(e.what()).find("before the previous") != std::string::npos);
  }
  int dropped = -1;
  const auto d = io::read_trajectory(dup, io::TrajectoryFormat::automatic, io::TimestampOrder::sort_and_dedupe, &dropped);
  CHECK(dropped == 1);
  REQUIRE(d.size() == 3);
  CHECK(d[1].T_WC.translation().x() == 1.0);  // the first of the duplicates is kept
  const auto u = io::read_trajectory(uns, io::TrajectoryFormat::automatic, io::TimestampOrder::sort_and_dedupe, &dropped);
  CHECK(dropped == 0);
  REQUIRE(u.size() == 3);
  CHECK(u[1].timestamp == 2.0);
  CHECK(u[1].T_WC.translation().x() == 1.0);
  CHECK(io::read_trajectory(uns, io::TrajectoryFormat::automatic, io::TimestampOrder::as_is).size() == 3);
}

TEST_CASE("empty and comment-only trajectory files are errors") {
  CHECK_THROWS_AS(io::read_trajectory(temp_file("empty.tum", "")), Error);
  CHECK_THROWS_AS(io::read_trajectory(temp_file("comments.tum", "# nothing\n\n% here\n")), Error);
  CHECK_THROWS_AS(io::read_trajectory(temp_file("empty2.tum", ""), io::TrajectoryFormat::tum), Error);
}

TEST_CASE("index-stamped trajectories: 7 fields, timestamps are the pose index") {
  const auto p = temp_file("idx.txt", "0 0 0 0 0 0 1\n1 0 0 0 0 0 1\n# c\n2 0 0 0 0.7071068 0 0.7071068\n");
  CHECK(io::detect_format(p) == io::TrajectoryFormat::index);
  const auto v = io::read_trajectory(p);
  REQUIRE(v.size() == 3);
  CHECK(v[2].timestamp == 2.0);
  CHECK(v[2].T_WC.translation().x() == 2.0);
  CHECK(v[2].T_WC.so3().log().norm() == doctest::Approx(M_PI / 2).epsilon(1e-6));
  CHECK_THROWS_AS(io::read_index_stamped(temp_file("idx_bad.txt", "0 0 0 0 0 1\n")), Error);
}

TEST_CASE("TUM fr2_desk ground truth: its duplicate stamp is reported strictly and dropped on request") {
  const auto path = data("trajectories/tum_rgbd/fr2_desk_groundtruth.txt");
  if (!std::ifstream(path).good()) {
    MESSAGE("skipped: " << path << " not found");
    return;
  }
  CHECK_THROWS_AS(io::read_trajectory(path), Error);
  int dropped = 0;
  const auto v = io::read_trajectory(path, io::TrajectoryFormat::automatic, io::TimestampOrder::sort_and_dedupe, &dropped);
  CHECK(dropped == 1);
  CHECK(v.size() == 20956);
  for (std::size_t k = 1; k < v.size(); ++k) REQUIRE(v[k].timestamp > v[k - 1].timestamp);
}
