// libFuzzer target: every trajectory parser (TUM, EuRoC, KITTI, index-stamped), timestamp repair and association on
// arbitrary bytes. Every outcome must be poses or rayslam::Error.
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>

#include "rayslam/eval/trajectory_error.hpp"
#include "rayslam/io/trajectory.hpp"

namespace {
void exercise(std::vector<rayslam::io::StampedPose> t) {
  rayslam::io::check_timestamps(t, "fuzz", rayslam::io::TimestampOrder::sort_and_dedupe);
  if (t.size() >= 3) {
    try {
      (void)rayslam::eval::trajectory_ate(t, t, rayslam::eval::Alignment::sim3, 0.02);
    } catch (const rayslam::Error&) {  // e.g. all positions equal: alignment undefined
    }
  }
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  using namespace rayslam::io;
  auto attempt = [&](auto parse) {
    std::istringstream in(text);
    try {
      exercise(parse(in));
    } catch (const rayslam::Error&) {
    }
  };
  attempt([](std::istream& in) { return parse_tum(in, "fuzz.tum"); });
  attempt([](std::istream& in) { return parse_euroc(in, "fuzz.csv"); });
  attempt([](std::istream& in) { return parse_kitti(in, "fuzz.kitti"); });
  attempt([](std::istream& in) { return parse_index_stamped(in, "fuzz.txt"); });
  return 0;
}
