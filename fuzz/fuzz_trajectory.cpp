// libFuzzer target: every trajectory parser (TUM, EuRoC, KITTI, index-stamped, and the one-pass automatic reader),
// timestamp repair and association on arbitrary bytes. Every outcome must be poses or rayslam::Error; every accepted
// pose must be finite with a unit quaternion, and a TUM write of it must read back to the same poses.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <sstream>
#include <string>

#include "rayslam/eval/trajectory_error.hpp"
#include "rayslam/io/trajectory.hpp"

namespace {
/// A broken promise of the readers: abort so libFuzzer reports the input.
void require(bool ok) {
  if (!ok) std::abort();
}

void exercise(std::vector<rayslam::io::StampedPose> t) {
  for (const auto& p : t) {
    require(std::isfinite(p.timestamp) && p.T_WC.translation().allFinite() && p.T_WC.quaternion().coeffs().allFinite());
    require(std::abs(p.T_WC.quaternion().norm() - 1.0) < 1e-9);
  }
  // TUM write → read: the same poses (to the 9 written decimals; stamps to the 6 written).
  std::stringstream io;
  rayslam::io::write_tum(io, t);
  const auto back = rayslam::io::parse_tum(io, "roundtrip");
  require(back.size() == t.size());
  for (std::size_t k = 0; k < t.size(); ++k) {
    const double scale = 1.0 + t[k].T_WC.translation().cwiseAbs().maxCoeff();
    require((back[k].T_WC.translation() - t[k].T_WC.translation()).cwiseAbs().maxCoeff() <= 1e-8 * scale);
    require(std::abs(std::abs(back[k].T_WC.quaternion().dot(t[k].T_WC.quaternion())) - 1.0) < 1e-8);
  }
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
  attempt([](std::istream& in) {
    TrajectoryReadOptions opt;
    opt.order = TimestampOrder::as_is;
    return parse_trajectory(in, "fuzz.auto", opt);
  });
  return 0;
}
