// libFuzzer target: the g2o reader and the pose-graph construction (information repair) on arbitrary bytes.
// Every outcome must be a parsed graph or rayslam::Error; anything else (a crash, another exception, a sanitizer
// report) is a bug. An accepted graph has finite poses, a χ² that is finite and non-negative (the repaired information
// is positive definite), and writes a file that reads back to the same graph.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <sstream>
#include <string>

#include "rayslam/graph/pose_graph.hpp"
#include "rayslam/io/g2o.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
  auto require = [](bool ok) {
    if (!ok) std::abort();  // a broken promise of the reader: libFuzzer reports the input
  };
  try {
    const auto file = rayslam::io::parse_g2o(in, "fuzz");
    for (const auto& p : file.poses)
      require(p.translation().allFinite() && std::abs(p.quaternion().norm() - 1.0) < 1e-9);
    const auto g = rayslam::io::to_pose_graph(file);
    const double chi2 = rayslam::graph::g2o_chi2(g, g.initial);
    require(std::isfinite(chi2) && chi2 >= 0);
    std::stringstream out;
    rayslam::io::write_g2o(out, file, file.poses);
    const auto back = rayslam::io::parse_g2o(out, "roundtrip");  // what was written must read back
    require(back.poses.size() == file.poses.size() && back.edges.size() == file.edges.size() && back.ids == file.ids);
    for (std::size_t i = 0; i < file.poses.size(); ++i)
      require((back.poses[i].translation() - file.poses[i].translation()).cwiseAbs().maxCoeff() <=
              1e-12 * (1.0 + file.poses[i].translation().cwiseAbs().maxCoeff()));
  } catch (const rayslam::Error&) {
  }
  return 0;
}
