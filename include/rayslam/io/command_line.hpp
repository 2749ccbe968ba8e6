#pragma once
/// \file command_line.hpp
/// The programs' one command-line parser, and full-string number parsing for any text a user types.
///  * parse_integer / parse_real take the whole string or throw: `1e12`, `1.9`, `3abc`, ` 4`, `nan` and values outside
///    [lo, hi] are errors naming the option and the value (echoed at most 80 characters).
///  * CommandLine declares each option once (flag, text, choice, integer, real) and the positionals; parse() accepts
///    `--name value` and `--name=value`, refuses an unknown option, a missing value, an option given twice and a
///    missing positional, and prints the usage for --help / -h.
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/io/text.hpp"

namespace rayslam {
namespace io {

/// The integer spelled by all of `text`, in [lo, hi]; `what` names it in the message (e.g. "--frames").
inline long long parse_integer(const std::string& text, const std::string& what,
                               long long lo = std::numeric_limits<long long>::min(),
                               long long hi = std::numeric_limits<long long>::max()) {
  const char* s = text.c_str();
  char* end = nullptr;
  errno = 0;
  const long long x = std::strtoll(s, &end, 10);
  const bool whole = !text.empty() && end == s + text.size() && !std::isspace(static_cast<unsigned char>(text[0]));
  RAYSLAM_CHECK(whole, what << ": " << quoted(text) << " is not an integer");
  RAYSLAM_CHECK(errno != ERANGE && x >= lo && x <= hi,
                what << ": " << quoted(text) << " is out of range [" << lo << ", " << hi << "]");
  return x;
}

/// The finite real number spelled by all of `text`, in [lo, hi].
inline double parse_real(const std::string& text, const std::string& what,
                         double lo = -std::numeric_limits<double>::max(),
                         double hi = std::numeric_limits<double>::max()) {
  const char* s = text.c_str();
  char* end = nullptr;
  errno = 0;
  const double x = std::strtod(s, &end);
  const bool whole = !text.empty() && end == s + text.size() && !std::isspace(static_cast<unsigned char>(text[0]));
  RAYSLAM_CHECK(whole, what << ": " << quoted(text) << " is not a number");
  RAYSLAM_CHECK(std::isfinite(x), what << ": " << quoted(text) << " is not finite");
  RAYSLAM_CHECK(x >= lo && x <= hi, what << ": " << quoted(text) << " is out of range [" << lo << ", " << hi << "]");
  return x;
}

/// A robust loss as the programs spell it: `none`, `huber:K` or `cauchy:K` with K > 0 finite.
struct LossSpec {
  std::string kind = "none";
  double scale = 0;
};
inline LossSpec parse_loss(const std::string& text, const std::string& what) {
  LossSpec l;
  const auto colon = text.find(':');
  l.kind = text.substr(0, colon);
  if (l.kind == "none" && colon == std::string::npos) return l;
  RAYSLAM_CHECK((l.kind == "huber" || l.kind == "cauchy") && colon != std::string::npos,
                what << ": " << quoted(text) << " is not none, huber:K or cauchy:K");
  l.scale = parse_real(text.substr(colon + 1), what + " scale");
  RAYSLAM_CHECK(l.scale > 0, what << ": the scale of " << quoted(text) << " must be positive");
  return l;
}

class CommandLine {
 public:
  CommandLine(std::string program, std::string usage) : program_(std::move(program)), usage_(std::move(usage)) {}

  CommandLine& flag(const std::string& name, bool* dst) {
    return add(name, false, [dst](const std::string&) { *dst = true; });
  }
  CommandLine& text(const std::string& name, std::string* dst) {
    return add(name, true, [dst](const std::string& v) { *dst = v; });
  }
  CommandLine& choice(const std::string& name, std::string* dst, std::vector<std::string> choices) {
    return add(name, true, [name, dst, choices](const std::string& v) {
      std::string list;
      for (const auto& c : choices) {
        if (c == v) {
          *dst = v;
          return;
        }
        list += (list.empty() ? "" : ", ") + c;
      }
      throw Error(name + ": " + quoted(v) + " is not one of " + list);
    });
  }
  template <class Int>
  CommandLine& integer(const std::string& name, Int* dst, long long lo, long long hi) {
    return add(name, true, [=](const std::string& v) { *dst = Int(parse_integer(v, name, lo, hi)); });
  }
  CommandLine& real(const std::string& name, double* dst, double lo, double hi) {
    return add(name, true, [=](const std::string& v) { *dst = parse_real(v, name, lo, hi); });
  }
  /// A positional argument, in declaration order; `required` ones must be given.
  CommandLine& positional(const std::string& what, std::string* dst, bool required = true) {
    positionals_.push_back({what, dst, required});
    return *this;
  }

  /// Parses argv; false when --help / -h printed the usage (the program then exits 0).
  bool parse(int argc, char** argv) {
    std::size_t next = 0;
    std::map<std::string, bool> seen;
    for (int i = 1; i < argc; ++i) {
      std::string a = argv[i];
      if (a == "--help" || a == "-h") {
        std::printf("%s", usage_.c_str());
        return false;
      }
      if (a.size() > 1 && a[0] == '-') {
        std::string value;
        bool inline_value = false;
        const auto eq = a.find('=');
        if (a.rfind("--", 0) == 0 && eq != std::string::npos) {
          value = a.substr(eq + 1);
          a = a.substr(0, eq);
          inline_value = true;
        }
        const auto it = options_.find(a);
        RAYSLAM_CHECK(it != options_.end(), "unknown option " << quoted(a) << " (try --help)");
        RAYSLAM_CHECK(!seen[a], a << " is given twice");
        seen[a] = true;
        if (it->second.takes_value) {
          if (!inline_value) {
            RAYSLAM_CHECK(i + 1 < argc, a << " needs a value");
            value = argv[++i];
          }
          it->second.set(value);
        } else {
          RAYSLAM_CHECK(!inline_value, a << " takes no value");
          it->second.set("");
        }
      } else {
        RAYSLAM_CHECK(next < positionals_.size(), "unexpected argument " << quoted(a) << " (try --help)");
        *positionals_[next++].dst = a;
      }
    }
    for (std::size_t k = next; k < positionals_.size(); ++k)
      RAYSLAM_CHECK(!positionals_[k].required, "missing " << positionals_[k].what << " (try --help)");
    return true;
  }

  const std::string& program() const { return program_; }
  const std::string& usage() const { return usage_; }

 private:
  struct Option {
    bool takes_value = false;
    std::function<void(const std::string&)> set;
  };
  struct Positional {
    std::string what;
    std::string* dst;
    bool required;
  };
  template <class Set>
  CommandLine& add(const std::string& name, bool takes_value, Set set) {
    RAYSLAM_CHECK(name.rfind("--", 0) == 0 && !options_.count(name), "CommandLine: bad or repeated option " << name);
    options_[name] = Option{takes_value, set};
    return *this;
  }
  std::string program_, usage_;
  std::map<std::string, Option> options_;
  std::vector<Positional> positionals_;
};

}  // namespace io
}  // namespace rayslam
