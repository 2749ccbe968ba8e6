#pragma once
/// \file slam.hpp
/// The SLAM system with what it needs to be instantiated: execution policies, residual models, robust losses,
/// trajectory evaluation and output writers.
#include "rayslam/eval/trajectory_error.hpp"
#include "rayslam/exec/policy.hpp"
#include "rayslam/io/ply.hpp"
#include "rayslam/io/trajectory.hpp"
#include "rayslam/residual/models.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/slam/system.hpp"
