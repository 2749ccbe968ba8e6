#pragma once
/// \file uid.hpp
/// Process-wide unique ids (never reused, unlike addresses): keyframes and dense edges carry one, so device-side
/// caches can tell whether they hold a copy of the same data (with a version for data that changes).
#include <atomic>
#include <cstdint>

namespace rayslam {

/// A new id, > 0 (0 means "no id": never cached).
inline std::uint64_t next_uid() {
  static std::atomic<std::uint64_t> n{0};
  return ++n;
}

}  // namespace rayslam
