#pragma once
/// rapidcheck properties inside doctest cases. Each property runs `trials` random cases from a seed derived from its
/// name and the suite's base seed (RAYSLAM_TEST_SEED, as property.hpp), shrinks a failing case to a minimal one and
/// fails the doctest case with rapidcheck's report (the counterexample) and the seed that reproduces it.
#include <doctest/doctest.h>
#include <rapidcheck.h>

#include <sstream>
#include <string>

#include "support/property.hpp"

namespace rayslam_test {

template <class Testable>
void rc_property(const std::string& name, int trials, Testable&& testable) {
  rc::detail::TestParams params = rc::detail::configuration().testParams;
  params.seed = seed_for(name);
  params.maxSuccess = trials;
  rc::detail::TestMetadata metadata;
  metadata.id = name;
  metadata.description = name;
  const rc::detail::TestResult result =
      rc::detail::checkTestable(std::forward<Testable>(testable), metadata, params);
  std::ostringstream report;
  rc::detail::printResultMessage(result, report);
  const bool ok = result.template is<rc::detail::SuccessResult>();
  if (verbose() || !ok) MESSAGE(name << ": " << report.str());
  CHECK_MESSAGE(ok, name << " failed; seed: RAYSLAM_TEST_SEED=" << base_seed() << " (property seed " << params.seed
                         << ")\n" << report.str());
}

}  // namespace rayslam_test
