// The CPU tests' main: doctest's, with one rule added. A run whose filters match no test case fails. CTest runs one
// entry per test case (doctest_discover_tests), and an entry whose name the discovery mangles (a ';' in a test
// name splits it in two) would otherwise run nothing and pass.
#define DOCTEST_CONFIG_IMPLEMENT
#include <doctest/doctest.h>

#include <cstdio>

namespace {

int passing_filters = -1;  ///< test cases that passed the filters in the run; −1: no run (a query, e.g. --list-test-cases)

/// A listener that only records the run's count of test cases passing the filters.
struct FilterCount : doctest::IReporter {
  explicit FilterCount(const doctest::ContextOptions&) {}
  void report_query(const doctest::QueryData&) override {}
  void test_run_start() override {}
  void test_run_end(const doctest::TestRunStats& s) override { passing_filters = int(s.numTestCasesPassingFilters); }
  void test_case_start(const doctest::TestCaseData&) override {}
  void test_case_reenter(const doctest::TestCaseData&) override {}
  void test_case_end(const doctest::CurrentTestCaseStats&) override {}
  void test_case_exception(const doctest::TestCaseException&) override {}
  void subcase_start(const doctest::SubcaseSignature&) override {}
  void subcase_end() override {}
  void log_assert(const doctest::AssertData&) override {}
  void log_message(const doctest::MessageData&) override {}
  void test_case_skipped(const doctest::TestCaseData&) override {}
};
REGISTER_LISTENER("rayslam_filter_count", 1, FilterCount);

}  // namespace

int main(int argc, char** argv) {
  doctest::Context context(argc, argv);
  const int rc = context.run();
  if (rc == 0 && passing_filters == 0) {
    std::fprintf(stderr, "rayslam tests: no test case matches the filters, so nothing ran (a mangled test name?)\n");
    return 1;
  }
  return rc;
}
