#pragma once
/// \file json.hpp
/// JSON text that every parser accepts (RFC 8259): strings escaped (quotes, backslashes, control characters), numbers
/// printed round-trip or at a chosen precision, and a non-finite number written as `null` — JSON has no NaN or
/// infinity, so a value that could not be computed is null and the object's status says why.
/// JsonObject keeps its keys in insertion order; str() gives one line (the programs' last stdout line), pretty() one
/// key per line (report files).
#include <cmath>
#include <cstdio>
#include <string>
#include <utility>
#include <vector>

namespace rayslam {
namespace io {

/// `s` as a JSON string literal (with the quotes).
inline std::string json_string(const std::string& s) {
  std::string out = "\"";
  for (unsigned char c : s) {
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\r': out += "\\r"; break;
      case '\t': out += "\\t"; break;
      default:
        if (c < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof buf, "\\u%04x", c);
          out += buf;
        } else {
          out += char(c);
        }
    }
  }
  return out + "\"";
}

/// `x` as a JSON number with `significant` digits (17: round-trip), or null when it is not finite.
inline std::string json_number(double x, int significant = 17) {
  if (!std::isfinite(x)) return "null";
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.*g", significant, x);
  return buf;
}

/// `x` with `decimals` digits after the point (timings, metres), or null when it is not finite.
inline std::string json_fixed(double x, int decimals) {
  if (!std::isfinite(x)) return "null";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, x);
  return buf;
}

class JsonObject {
 public:
  JsonObject& add(const std::string& key, const std::string& value) { return raw(key, json_string(value)); }
  JsonObject& add(const std::string& key, const char* value) { return raw(key, json_string(value)); }
  JsonObject& add(const std::string& key, bool value) { return raw(key, value ? "true" : "false"); }
  JsonObject& add(const std::string& key, int value) { return raw(key, std::to_string(value)); }
  JsonObject& add(const std::string& key, long value) { return raw(key, std::to_string(value)); }
  JsonObject& add(const std::string& key, long long value) { return raw(key, std::to_string(value)); }
  JsonObject& add(const std::string& key, unsigned value) { return raw(key, std::to_string(value)); }
  JsonObject& add(const std::string& key, unsigned long value) { return raw(key, std::to_string(value)); }
  JsonObject& add(const std::string& key, unsigned long long value) { return raw(key, std::to_string(value)); }
  JsonObject& add(const std::string& key, double value, int significant = 9) {
    return raw(key, json_number(value, significant));
  }
  JsonObject& fixed(const std::string& key, double value, int decimals) { return raw(key, json_fixed(value, decimals)); }
  JsonObject& null(const std::string& key) { return raw(key, "null"); }
  /// `json` must already be valid JSON (a nested array or object).
  JsonObject& raw(const std::string& key, std::string json) {
    fields_.emplace_back(key, std::move(json));
    return *this;
  }

  std::string str() const { return join(", ", "{", "}"); }
  std::string pretty() const { return join(",\n  ", "{\n  ", "\n}\n"); }

 private:
  std::string join(const char* sep, const char* open, const char* close) const {
    std::string s = open;
    for (std::size_t k = 0; k < fields_.size(); ++k)
      s += (k ? sep : "") + json_string(fields_[k].first) + ": " + fields_[k].second;
    return s + close;
  }
  std::vector<std::pair<std::string, std::string>> fields_;
};

}  // namespace io
}  // namespace rayslam
