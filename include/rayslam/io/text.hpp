#pragma once
/// \file text.hpp
/// Line parsing shared by the text readers (TUM, EuRoC, KITTI, g2o): blank and comment lines, and fields that must
/// be finite numbers, with rayslam::Error naming file:line and the field.
#include <cmath>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include "rayslam/core/error.hpp"

namespace rayslam {
namespace io {
namespace detail {

/// True for a blank line or one whose first non-blank character is in `comment` ("#" by default).
inline bool blank_or_comment(const std::string& line, const char* comment = "#") {
  const auto f = line.find_first_not_of(" \t\r");
  return f == std::string::npos || std::string(comment).find(line[f]) != std::string::npos;
}

/// The remaining whitespace-separated fields of `in`, each a finite number; `where` is "file:line".
inline std::vector<double> parse_numbers(std::istream& in, const std::string& where) {
  std::vector<double> v;
  std::string tok;
  while (in >> tok) {
    char* end = nullptr;
    const double x = std::strtod(tok.c_str(), &end);
    // The whole token must be the number: an embedded NUL (binary input) must not end the conversion early.
    RAYSLAM_CHECK(end == tok.c_str() + tok.size() && end != tok.c_str(),
                  where << ": field " << v.size() + 1 << " is not a number");
    RAYSLAM_CHECK(std::isfinite(x), where << ": field " << v.size() + 1 << " '" << tok << "' is not finite");
    v.push_back(x);
  }
  return v;
}

inline std::vector<double> parse_numbers(const std::string& line, const std::string& where) {
  std::istringstream in(line);
  return parse_numbers(in, where);
}

}  // namespace detail
}  // namespace io
}  // namespace rayslam
