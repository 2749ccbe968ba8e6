#pragma once
/// \file frontend.cuh
/// Deprecated: this SLAM-level device code lives next to the host code it mirrors, in rayslam/slam/cuda/front_end.cuh
/// (same names, namespace rayslam::cuda). This header keeps the old path for existing code.
#include "rayslam/slam/cuda/front_end.cuh"
