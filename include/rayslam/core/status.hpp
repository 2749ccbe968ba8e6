#pragma once
/// \file status.hpp
/// Numerical outcomes are values, not exceptions.
namespace rayslam {

enum class Status : int {
  ok = 0,
  too_few_matches,
  singular,
  diverged,
  max_iterations,
  invalid_input,
  stalled,  ///< a step the local model predicted to lower the cost raised it: stopped short of a minimum
  // Multi-view geometry (geometry/):
  behind_camera,  ///< the solution lies behind a camera that observes it (cheirality)
  low_parallax,   ///< the rays are too close to parallel (or the disparity too small) for a reliable point
  degenerate,     ///< the configuration does not determine the answer: zero baseline, coincident or colinear points
  // Sensor streams (inertial/):
  data_gap,   ///< the samples do not cover the interval: none at all, or a gap longer than the allowed one
  saturated,  ///< a sample reached the sensor's range, so the reading is clipped
};

inline const char* to_string(Status s) {
  switch (s) {
    case Status::ok: return "ok";
    case Status::too_few_matches: return "too_few_matches";
    case Status::singular: return "singular";
    case Status::diverged: return "diverged";
    case Status::max_iterations: return "max_iterations";
    case Status::invalid_input: return "invalid_input";
    case Status::stalled: return "stalled";
    case Status::behind_camera: return "behind_camera";
    case Status::low_parallax: return "low_parallax";
    case Status::degenerate: return "degenerate";
    case Status::data_gap: return "data_gap";
    case Status::saturated: return "saturated";
  }
  return "unknown";
}

}  // namespace rayslam
