#pragma once
/// \file prediction.hpp
/// The prediction types live in the data layer (rayslam/data/prediction.hpp); the SLAM system's names for them.
#include "rayslam/data/prediction.hpp"

namespace rayslam {
namespace slam {
using rayslam::check_prediction;
using rayslam::host_of;
using rayslam::ImagePrediction;
using rayslam::PairPrediction;
}  // namespace slam
}  // namespace rayslam
