#pragma once
/// Seeded property-based testing on doctest: every property runs many random trials from a seed derived from its
/// name and a base seed (env RAYSLAM_TEST_SEED, default 20261212), stops at the first failure and prints the seed.
/// With RAYSLAM_TEST_VERBOSE=1 each property also reports the largest error it saw.
#include <doctest/doctest.h>

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <random>
#include <sstream>
#include <string>

namespace rayslam_test {

inline std::uint64_t base_seed() {
  const char* e = std::getenv("RAYSLAM_TEST_SEED");
  return e ? std::strtoull(e, nullptr, 10) : 20261212ull;
}

inline std::uint64_t seed_for(const std::string& name) {
  std::uint64_t h = 1469598103934665603ull;  // FNV-1a
  for (unsigned char c : name) h = (h ^ c) * 1099511628211ull;
  return h ^ base_seed();
}

inline bool verbose() {
  const char* e = std::getenv("RAYSLAM_TEST_VERBOSE");
  return e && e[0] == '1';
}

/// Outcome of one trial: the error measured and the tolerance it must stay within.
struct Trial {
  double error = 0.0;
  double tolerance = 0.0;
  std::string what;  ///< description, used in the failure message
};

/// Runs fn(rng, i) -> Trial for i < n. Fails (once) with the seed on the first trial whose error exceeds its
/// tolerance or is NaN.
template <class Fn>
void check_property(const std::string& name, int n, Fn&& fn) {
  const std::uint64_t seed = seed_for(name);
  std::mt19937_64 rng(seed);
  double worst = 0.0;
  std::string failure;
  for (int i = 0; i < n && failure.empty(); ++i) {
    const Trial t = fn(rng, i);
    worst = std::max(worst, t.error);
    if (!(t.error <= t.tolerance)) {
      std::ostringstream os;
      os << name << ": trial " << i << " of " << n << " failed, error " << t.error << " > tolerance " << t.tolerance
         << " [" << t.what << "]; seed: RAYSLAM_TEST_SEED=" << base_seed() << " (property seed " << seed << ")";
      failure = os.str();
    }
  }
  if (verbose()) MESSAGE(name << ": " << n << " trials, max error " << worst);
  CHECK_MESSAGE(failure.empty(), failure);
}

}  // namespace rayslam_test
