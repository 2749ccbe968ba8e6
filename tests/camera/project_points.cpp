// project_points — projects points through an image camera, for cross-checks against other libraries
// (tests/camera/opencv_crosscheck.py). Reads from stdin: the first line `MODEL WIDTH HEIGHT P0 P1 …` (the model's
// parameters in its own order, model one of pinhole|radtan|equidistant|ds), then one `x y z` per line; writes one
// line per point: `u v` with 17 significant digits, or `invalid`.
#include <cstdio>
#include <iostream>
#include <sstream>
#include <string>
#include <variant>

#include "rayslam/io/camera_calibration.hpp"

int main() {
  using namespace rayslam;
  try {
    std::string head;
    std::getline(std::cin, head);
    std::istringstream hs(head);
    std::string model;
    int w = 0, h = 0;
    hs >> model >> w >> h;
    std::string rest;
    std::getline(hs, rest);
    const auto calib = io::parse_camera_calibrations(model + rest + "\n", "stdin");
    const auto cam = io::make_camera<double>(calib.at(0), w, h);
    double x, y, z;
    while (std::cin >> x >> y >> z) {
      std::visit(
          [&](const auto& c) {
            const Eigen::Vector3d X(x, y, z);
            if (!c.valid_point(X)) {
              std::printf("invalid\n");
              return;
            }
            const Eigen::Vector2d uv = c.project(X);
            std::printf("%.17g %.17g\n", uv.x(), uv.y());
          },
          cam);
    }
    return 0;
  } catch (const Error& e) {
    std::fprintf(stderr, "project_points: %s\n", e.what());
    return 1;
  }
}
