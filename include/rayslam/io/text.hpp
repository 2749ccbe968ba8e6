#pragma once
/// \file text.hpp
/// Line parsing shared by the text readers (TUM, EuRoC, KITTI, g2o): one pass over a stream (files, pipes and FIFOs
/// alike), a UTF-8 byte-order mark skipped, CR-LF accepted, lines longer than a limit refused, blank and comment
/// lines, fields that must be finite numbers, and quaternions normalised without overflow. Errors are rayslam::Error
/// naming file:line and the field; an echoed token is cut to 80 characters.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <istream>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "rayslam/core/error.hpp"

namespace rayslam {
namespace io {

/// `text` in quotes for a message, cut to `max` characters (with its length) so a huge token is never echoed whole.
inline std::string quoted(const std::string& text, std::size_t max = 80) {
  if (text.size() <= max) return "'" + text + "'";
  return "'" + text.substr(0, max) + "...' (" + std::to_string(text.size()) + " characters)";
}

namespace detail {

/// Reads `in` line by line, once: a UTF-8 BOM at the start is dropped, a trailing '\r' removed, a line longer than
/// `max_line` bytes is an Error (binary or runaway input never fills memory). where() is "name:line".
class LineReader {
 public:
  LineReader(std::istream& in, std::string name, std::size_t max_line = std::size_t(1) << 20)
      : in_(in), name_(std::move(name)), max_(max_line) {}

  bool next(std::string& line) {
    line.clear();
    std::streambuf* sb = in_.rdbuf();
    RAYSLAM_CHECK(sb != nullptr, name_ << ": no stream to read");
    bool any = false;
    for (;;) {
      const int c = sb->sbumpc();
      if (c == std::char_traits<char>::eof()) break;
      any = true;
      if (c == '\n') break;
      RAYSLAM_CHECK(line.size() < max_, name_ << ":" << lineno_ + 1 << ": line longer than " << max_ << " bytes");
      line.push_back(char(c));
    }
    if (!any) return false;
    ++lineno_;
    if (lineno_ == 1 && line.compare(0, 3, "\xEF\xBB\xBF") == 0) line.erase(0, 3);
    if (!line.empty() && line.back() == '\r') line.pop_back();
    return true;
  }
  int line_number() const { return lineno_; }
  const std::string& name() const { return name_; }
  std::string where() const { return name_ + ":" + std::to_string(lineno_); }

 private:
  std::istream& in_;
  std::string name_;
  std::size_t max_;
  int lineno_ = 0;
};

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
                  where << ": field " << v.size() + 1 << " " << quoted(tok, 40) << " is not a number");
    RAYSLAM_CHECK(std::isfinite(x), where << ": field " << v.size() + 1 << " " << quoted(tok, 40) << " is not finite");
    v.push_back(x);
  }
  return v;
}

inline std::vector<double> parse_numbers(const std::string& line, const std::string& where) {
  std::istringstream in(line);
  return parse_numbers(in, where);
}

/// The unit quaternion of finite components (w, x, y, z) of any magnitude: scaled by the largest component before the
/// norm is taken, so 1e200 or 1e-200 components neither overflow nor vanish. All zero is an Error.
inline Eigen::Quaterniond unit_quaternion(double w, double x, double y, double z, const std::string& where) {
  const double m = std::max(std::max(std::abs(w), std::abs(x)), std::max(std::abs(y), std::abs(z)));
  RAYSLAM_CHECK(std::isfinite(m), where << ": non-finite quaternion");
  RAYSLAM_CHECK(m > 0, where << ": zero quaternion");
  Eigen::Quaterniond q(w / m, x / m, y / m, z / m);
  q.normalize();
  return q;
}

/// Largest accepted coordinate magnitude (metres): beyond it sums of squares lose every digit a trajectory needs, and a
/// value that large is a corrupt field, not a position.
constexpr double kMaxCoordinate = 1e12;

/// Checks that the translation fields are within ±kMaxCoordinate.
inline Eigen::Vector3d position(double x, double y, double z, const std::string& where) {
  RAYSLAM_CHECK(std::abs(x) <= kMaxCoordinate && std::abs(y) <= kMaxCoordinate && std::abs(z) <= kMaxCoordinate,
                where << ": position (" << x << ", " << y << ", " << z << ") exceeds " << kMaxCoordinate
                      << " in magnitude");
  return Eigen::Vector3d(x, y, z);
}

/// The numbers of a file one at a time across lines, with the line each came from.
class NumberCursor {
 public:
  NumberCursor(std::istream& in, const std::string& name) : lines_(in, name) {}
  double next(const char* what) {
    while (pos_ == buf_.size()) {
      std::string line;
      RAYSLAM_CHECK(lines_.next(line), lines_.name() << ": ends early, expected " << what);
      buf_ = parse_numbers(line, lines_.where());
      pos_ = 0;
    }
    return buf_[pos_++];
  }
  /// A non-negative integer no larger than `max`.
  int next_index(const char* what, long long max) {
    const double x = next(what);
    RAYSLAM_CHECK(x == std::floor(x) && x >= 0 && x <= double(max),
                  lines_.where() << ": " << what << " " << x << " is not an integer in [0, " << max << "]");
    return int(x);
  }
  bool at_end() {
    std::string line;
    while (pos_ == buf_.size()) {
      if (!lines_.next(line)) return true;
      buf_ = parse_numbers(line, lines_.where());
      pos_ = 0;
    }
    return false;
  }
  std::string where() const { return lines_.where(); }
  /// The next whole line, unparsed (a header), when no numbers of the current line are left; false at the end.
  bool next_line(std::string& line) {
    RAYSLAM_CHECK(pos_ == buf_.size(), lines_.where() << ": a line read in the middle of a line's numbers");
    return lines_.next(line);
  }

 private:
  LineReader lines_;
  std::vector<double> buf_;
  std::size_t pos_ = 0;
};

}  // namespace detail
}  // namespace io
}  // namespace rayslam
