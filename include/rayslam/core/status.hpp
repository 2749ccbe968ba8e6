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
  }
  return "unknown";
}

}  // namespace rayslam
