#pragma once
/// The splines through EuRoC MH_01 and V1_01's ground truth in ../shared/data (20 Hz, control poses every 0.1 s):
/// the motion of the synthetic IMU tests. A file that is absent is reported and left out.
#include <doctest/doctest.h>

#include <fstream>
#include <string>
#include <utility>
#include <vector>

#include "rayslam/io/trajectory.hpp"
#include "rayslam/synth/imu.hpp"

namespace rayslam_test {
namespace imu {

inline std::vector<std::pair<std::string, rayslam::synth::SplineTrajectory>> euroc_splines() {
  std::vector<std::pair<std::string, rayslam::synth::SplineTrajectory>> out;
  for (const std::string name : {"MH_01_easy", "V1_01_easy"}) {
    const std::string path =
        std::string(RAYSLAM_SOURCE_DIR) + "/../shared/data/trajectories/euroc/droid_slam_20hz/" + name + ".txt";
    if (!std::ifstream(path).good()) {
      MESSAGE(path << " not present: skipped");
      continue;
    }
    out.emplace_back(name, rayslam::synth::SplineTrajectory::fit(rayslam::io::read_trajectory(path), 0.1));
  }
  return out;
}

}  // namespace imu
}  // namespace rayslam_test
