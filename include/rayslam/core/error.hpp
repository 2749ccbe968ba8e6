#pragma once
/// \file error.hpp
/// Errors at the API boundary. Invalid arguments (shape mismatch, non-finite intrinsics, malformed files) throw
/// rayslam::Error whose message says what and where. Numerical outcomes are status values (status.hpp), never
/// exceptions; device code never throws.
#include <sstream>
#include <stdexcept>
#include <string>

namespace rayslam {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

namespace detail {
[[noreturn]] inline void throw_error(const char* file, int line, const std::string& msg) {
  std::ostringstream os;
  os << "rayslam: " << msg << " (" << file << ":" << line << ")";
  throw Error(os.str());
}
}  // namespace detail

}  // namespace rayslam

/// Throws rayslam::Error with a streamed message when `cond` is false. Host code only.
#define RAYSLAM_CHECK(cond, msg)                                              \
  do {                                                                        \
    if (!(cond)) {                                                            \
      std::ostringstream rayslam_check_os_;                                   \
      rayslam_check_os_ << msg;                                               \
      ::rayslam::detail::throw_error(__FILE__, __LINE__, rayslam_check_os_.str()); \
    }                                                                         \
  } while (0)
