#pragma once
/// \file keyframe_map.cuh
/// Deprecated: this SLAM-level device code lives next to the host code it mirrors, in rayslam/slam/cuda/keyframe_map.cuh
/// (same names, namespace rayslam::cuda). This header keeps the old path for existing code.
#include "rayslam/slam/cuda/keyframe_map.cuh"
