#pragma once
/// \file rayslam.hpp
/// Everything in rayslam's foundation: Lie groups, camera models, robust losses.
#include "rayslam/camera/camera.hpp"
#include "rayslam/core/error.hpp"
#include "rayslam/core/status.hpp"
#include "rayslam/lie.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/robust/weighting.hpp"
