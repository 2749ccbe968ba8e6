// libFuzzer target: the g2o reader and the pose-graph construction (information repair) on arbitrary bytes.
// Every outcome must be a parsed graph or rayslam::Error; anything else (a crash, another exception, a sanitizer
// report) is a bug.
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>

#include "rayslam/graph/pose_graph.hpp"
#include "rayslam/io/g2o.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
  try {
    const auto file = rayslam::io::parse_g2o(in, "fuzz");
    const auto g = rayslam::io::to_pose_graph(file);
    if (g.num_poses() > 0) (void)rayslam::graph::g2o_chi2(g, g.initial);
    std::ostringstream out;
    rayslam::io::write_g2o(out, file, file.poses);
  } catch (const rayslam::Error&) {
  }
  return 0;
}
