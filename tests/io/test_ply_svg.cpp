// PLY export (binary and ASCII, read back) and the SVG trajectory plot.
#include <doctest/doctest.h>

#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "rayslam/io/ply.hpp"
#include "rayslam/io/svg_plot.hpp"

using namespace rayslam;

namespace {
std::string slurp(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}
}  // namespace

TEST_CASE("write_ply: binary and ASCII carry the same points, colours and confidences") {
  const std::vector<Eigen::Vector3f> pts = {{0, 0, 0}, {1.5f, -2.f, 3.25f}, {1e-3f, 4.f, -5.f}};
  const std::vector<Eigen::Vector3f> rgb = {{1, 0, 0}, {0, 1, 0}, {0, 0, 0.5f}};
  const std::vector<float> conf = {1.f, 2.5f, 9.f};
  io::write_ply("/tmp/rayslam_test.ply", pts, rgb, conf, io::PlyFormat::binary);
  const std::string b = slurp("/tmp/rayslam_test.ply");
  const std::size_t h = b.find("end_header\n");
  REQUIRE(h != std::string::npos);
  CHECK(b.find("format binary_little_endian 1.0") != std::string::npos);
  CHECK(b.find("element vertex 3") != std::string::npos);
  const std::size_t rec = 3 * 4 + 3 + 4;
  REQUIRE(b.size() == h + 11 + 3 * rec);
  for (int k = 0; k < 3; ++k) {
    const char* r = b.data() + h + 11 + k * rec;
    float xyz[3], c;
    std::memcpy(xyz, r, 12);
    std::memcpy(&c, r + 15, 4);
    CHECK(Eigen::Vector3f(xyz[0], xyz[1], xyz[2]) == pts[std::size_t(k)]);
    CHECK(c == conf[std::size_t(k)]);
    CHECK((unsigned char)r[12] == (unsigned char)std::lround(255 * rgb[std::size_t(k)].x()));
    CHECK((unsigned char)r[14] == (unsigned char)std::lround(255 * rgb[std::size_t(k)].z()));
  }
  io::write_ply("/tmp/rayslam_test_ascii.ply", pts, {}, conf, io::PlyFormat::ascii);
  std::istringstream a(slurp("/tmp/rayslam_test_ascii.ply"));
  std::string line;
  while (std::getline(a, line) && line != "end_header") {}
  for (int k = 0; k < 3; ++k) {
    float x, y, z, c;
    int r, g, bl;
    REQUIRE(bool(a >> x >> y >> z >> r >> g >> bl >> c));
    CHECK(Eigen::Vector3f(x, y, z).isApprox(pts[std::size_t(k)], 1e-5f));
    CHECK(c == doctest::Approx(conf[std::size_t(k)]));
    CHECK(r >= 0);
    CHECK(r <= 255);
  }
  // Colour from confidence: the ramp's ends.
  CHECK(io::confidence_colour(0.f).isApprox(Eigen::Vector3f(0.267f, 0.005f, 0.329f)));
  CHECK(io::confidence_colour(1.f).isApprox(Eigen::Vector3f(0.993f, 0.906f, 0.144f)));
  CHECK(io::confidence_colour(std::nanf("")).allFinite());
  CHECK_THROWS_AS(io::write_ply("/tmp/rayslam_test.ply", pts, {rgb[0]}, conf), Error);
  CHECK_THROWS_AS(io::write_ply("/nonexistent/dir/x.ply", pts, rgb, conf), Error);
  io::write_ply("/tmp/rayslam_test_empty.ply", {}, {}, {});
  CHECK(slurp("/tmp/rayslam_test_empty.ply").find("element vertex 0") != std::string::npos);
}

TEST_CASE("write_trajectory_svg: a well-formed figure with both panels, mismatched series are an error") {
  io::TrajectoryPlot p;
  p.title = "test";
  for (int i = 0; i < 50; ++i) {
    p.gt.emplace_back(std::cos(0.1 * i), std::sin(0.1 * i), 0.01 * i);
    p.est.push_back(p.gt.back() + Eigen::Vector3d(0.01, 0, 0));
    p.time.push_back(0.1 * i);
    p.error.push_back(0.01);
  }
  p.keyframes = {p.est[0], p.est[25]};
  io::write_trajectory_svg("/tmp/rayslam_test.svg", p);
  const std::string s = slurp("/tmp/rayslam_test.svg");
  CHECK(s.rfind("<svg", 0) == 0);
  CHECK(s.find("</svg>") != std::string::npos);
  CHECK(s.find("top view: x (right) / y (up)") != std::string::npos);
  CHECK(s.find("position error over time") != std::string::npos);
  std::size_t polylines = 0;
  for (std::size_t k = s.find("<polyline"); k != std::string::npos; k = s.find("<polyline", k + 1)) ++polylines;
  CHECK(polylines == 3);
  p.error.pop_back();
  CHECK_THROWS_AS(io::write_trajectory_svg("/tmp/rayslam_test.svg", p), Error);
}
