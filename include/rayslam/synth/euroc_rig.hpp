#pragma once
/// \file euroc_rig.hpp
/// EuRoC MAV's stereo rig as published with the dataset (cam0/cam1 sensor.yaml): radial–tangential intrinsics at
/// 752×480 and the cameras' poses T_BC in the IMU body frame (the yaml's T_BS). The synthetic examples and tests put
/// it on real EuRoC trajectories.
#include <vector>

#include <Eigen/Core>

#include "rayslam/camera/radial_tangential.hpp"
#include "rayslam/lie/se3.hpp"
#include "rayslam/synth/landmarks.hpp"

namespace rayslam {
namespace synth {

/// T_BC of cam0 (camera 0) or cam1 (camera 1).
inline lie::SE3d euroc_T_BC(int camera) {
  Eigen::Matrix4d T;
  if (camera == 0)
    T << 0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975, 0.999557249008, 0.0149672133247,
        0.025715529948, -0.064676986768, -0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949, 0, 0,
        0, 1;
  else
    T << 0.0125552670891, -0.999755099723, 0.0182237714554, -0.0198435579556, 0.999598781151, 0.0130119051815,
        0.0251588363115, 0.0453689425024, -0.0253898008918, 0.0179005838253, 0.999517347078, 0.00786212447038, 0, 0,
        0, 1;
  return lie::SE3d(lie::SO3d::from_matrix(T.topLeftCorner<3, 3>()), T.topRightCorner<3, 1>());
}

/// Both cameras with their calibration.
inline std::vector<RigCamera<camera::RadialTangential<double>>> euroc_rig() {
  using Cam = camera::RadialTangential<double>;
  return {{Cam::make(458.654, 457.296, 367.215, 248.375, -0.28340811, 0.07395907, 0.00019359, 1.76187114e-05, 0, 752,
                     480),
           euroc_T_BC(0)},
          {Cam::make(457.587, 456.134, 379.999, 255.238, -0.28368365, 0.07451284, -0.00010473, -3.55590700e-05, 0, 752,
                     480),
           euroc_T_BC(1)}};
}

}  // namespace synth
}  // namespace rayslam
