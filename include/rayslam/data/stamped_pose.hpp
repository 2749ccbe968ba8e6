#pragma once
/// \file stamped_pose.hpp
/// A camera pose with its timestamp: what trajectory files hold and what the evaluation compares. The data layer
/// (this folder) holds the vocabulary every layer passes, in namespace rayslam.
#include "rayslam/lie/se3.hpp"

namespace rayslam {

struct StampedPose {
  double timestamp = 0.0;
  lie::SE3d T_WC;  ///< camera to world
};

namespace io {
using rayslam::StampedPose;  // the trajectory readers' name for it
}  // namespace io
}  // namespace rayslam
