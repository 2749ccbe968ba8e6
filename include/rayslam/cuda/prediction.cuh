#pragma once
/// \file prediction.cuh
/// Deprecated: this SLAM-level device code lives next to the host code it mirrors, in rayslam/slam/cuda/prediction.cuh
/// (same names, namespace rayslam::cuda). This header keeps the old path for existing code.
#include "rayslam/slam/cuda/prediction.cuh"
