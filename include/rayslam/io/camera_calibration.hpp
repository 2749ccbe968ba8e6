#pragma once
/// \file camera_calibration.hpp
/// Camera intrinsics from the calibrations users have, and the camera models made from them:
///  * Kalibr camchain (`cam0:`, `cam1:` … sections with `camera_model` pinhole|ds, `intrinsics`, `distortion_model`
///    radtan|equidistant|none, `distortion_coeffs`, `resolution`);
///  * EuRoC `sensor.yaml` (one camera: `camera_model: pinhole`, `intrinsics: [fu, fv, cu, cv]`,
///    `distortion_model: radial-tangential`, `distortion_coefficients`, `resolution`);
///  * plain text, one camera per line: `[model] fx fy cx cy [coefficients]` — 4 numbers a pinhole, 8 or 9 (k1 k2 p1
///    p2 [k3], TUM RGB-D's and OpenCV's order) radial–tangential unless a model word comes first: `pinhole`,
///    `radtan`, `equidistant` (fx fy cx cy k1 k2 k3 k4) or `ds` (fx fy cx cy ξ α); an optional `resolution W H` line
///    gives the size of every camera of the file.
/// Kalibr's ds intrinsics are [ξ, α, fu, fv, cu, cv]; CameraCalibration::params is always in the model's own order
/// (camera::*::param_name). Unsupported models (omni, eucm, fov) and malformed fields are an Error naming file:line.
/// The YAML reader is small on purpose: `key: value` lines, inline `[a, b, …]` lists (over several lines too),
/// `#` comments, top-level `camN:` sections, block-list items (`- …`, skipped); it is not a general YAML parser.
#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <variant>
#include <vector>

#include "rayslam/camera/camera.hpp"
#include "rayslam/io/text.hpp"

namespace rayslam {
namespace io {

enum class CameraModel { pinhole, radial_tangential, kannala_brandt, double_sphere };

inline const char* to_string(CameraModel m) {
  switch (m) {
    case CameraModel::pinhole: return "pinhole";
    case CameraModel::radial_tangential: return "radial-tangential";
    case CameraModel::kannala_brandt: return "equidistant";
    case CameraModel::double_sphere: return "double-sphere";
  }
  return "?";
}

struct CameraCalibration {
  std::string name;            ///< "cam0" … for a camchain, "" otherwise
  CameraModel model = CameraModel::pinhole;
  std::vector<double> params;  ///< in the model's order: fx fy cx cy, then its coefficients
  int width = 0, height = 0;   ///< 0 when the file does not give the resolution
};

namespace detail {

inline std::string trim(const std::string& s) {
  const auto a = s.find_first_not_of(" \t\r");
  if (a == std::string::npos) return "";
  const auto b = s.find_last_not_of(" \t\r");
  return s.substr(a, b - a + 1);
}

inline std::string lower(std::string s) {
  for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

/// One `key: value` of a YAML calibration, with its section (the enclosing top-level key, "" at top level).
struct YamlEntry {
  std::string section, key, value, where;
};

/// The entries of a small YAML file: inline lists may continue over lines until their ']'.
inline std::vector<YamlEntry> yaml_entries(std::istream& in, const std::string& name) {
  std::vector<YamlEntry> out;
  LineReader lines(in, name);
  std::string line, section;
  while (lines.next(line)) {
    const auto hash = line.find('#');
    if (hash != std::string::npos) line.erase(hash);
    if (trim(line).empty() || trim(line)[0] == '%' || trim(line) == "---") continue;
    const bool top = line[0] != ' ' && line[0] != '\t';
    if (trim(line)[0] == '-') {  // an item of a block list (Kalibr's T_cam_imu rows): not a key, skipped whole
      std::string item = line;
      while (item.find('[') != std::string::npos && item.find(']') == std::string::npos) {
        RAYSLAM_CHECK(lines.next(item), lines.where() << ": a list item has no closing ']'");
        const auto h = item.find('#');
        if (h != std::string::npos) item.erase(h);
      }
      continue;
    }
    const auto colon = line.find(':');
    RAYSLAM_CHECK(colon != std::string::npos, lines.where() << ": expected 'key: value', got " << quoted(trim(line)));
    YamlEntry e{section, trim(line.substr(0, colon)), trim(line.substr(colon + 1)), lines.where()};
    if (top) e.section = "";
    if (!e.value.empty() && e.value[0] == '[') {
      while (e.value.find(']') == std::string::npos) {
        std::string more;
        RAYSLAM_CHECK(lines.next(more), e.where << ": the list of '" << e.key << "' has no closing ']'");
        const auto h = more.find('#');
        if (h != std::string::npos) more.erase(h);
        e.value += " " + trim(more);
      }
    }
    if (top && e.value.empty()) section = e.key;  // a mapping: its entries follow, indented
    else if (top) section = "";
    out.push_back(e);
  }
  return out;
}

/// The numbers of an inline list "[a, b, c]".
inline std::vector<double> yaml_numbers(const YamlEntry& e) {
  const auto a = e.value.find('['), b = e.value.rfind(']');
  RAYSLAM_CHECK(a == 0 && b != std::string::npos && trim(e.value.substr(b + 1)).empty(),
                e.where << ": '" << e.key << "' must be a list [a, b, ...], got " << quoted(e.value));
  std::string body = e.value.substr(1, b - 1);
  for (char& c : body)
    if (c == ',') c = ' ';
  return parse_numbers(body, e.where + " ('" + e.key + "')");
}

/// The calibration of one camera from its entries (camera_model, intrinsics, distortion_model, coefficients,
/// resolution).
inline CameraCalibration calibration_from_entries(const std::vector<YamlEntry>& es, const std::string& name,
                                                  const std::string& where) {
  std::string camera_model = "pinhole", distortion = "none";
  std::vector<double> intr, coeffs;
  const YamlEntry* intr_at = nullptr;
  const YamlEntry* coeffs_at = nullptr;
  CameraCalibration c;
  c.name = name;
  for (const auto& e : es) {
    if (e.key == "camera_model") camera_model = lower(e.value);
    else if (e.key == "distortion_model") distortion = lower(e.value);
    else if (e.key == "intrinsics") intr = yaml_numbers(e), intr_at = &e;
    else if (e.key == "distortion_coeffs" || e.key == "distortion_coefficients") coeffs = yaml_numbers(e), coeffs_at = &e;
    else if (e.key == "resolution") {
      const auto r = yaml_numbers(e);
      RAYSLAM_CHECK(r.size() == 2 && r[0] >= 1 && r[1] >= 1 && r[0] <= 1e6 && r[1] <= 1e6 && r[0] == int(r[0]) &&
                        r[1] == int(r[1]),
                    e.where << ": resolution must be two positive integers [width, height]");
      c.width = int(r[0]), c.height = int(r[1]);
    }
  }
  RAYSLAM_CHECK(intr_at, where << ": no 'intrinsics' for camera " << quoted(name.empty() ? "(unnamed)" : name));
  const std::string at = intr_at->where;
  if (camera_model == "pinhole") {
    RAYSLAM_CHECK(intr.size() == 4, at << ": pinhole intrinsics are [fu, fv, cu, cv], got " << intr.size() << " numbers");
    c.params = intr;
    const std::string cat = coeffs_at ? coeffs_at->where : at;
    if (distortion == "radtan" || distortion == "radial-tangential" || distortion == "plumb_bob") {
      RAYSLAM_CHECK(coeffs.size() == 4 || coeffs.size() == 5,
                    cat << ": radial-tangential coefficients are [k1, k2, p1, p2(, k3)], got " << coeffs.size());
      c.model = CameraModel::radial_tangential;
      c.params.insert(c.params.end(), coeffs.begin(), coeffs.end());
      if (coeffs.size() == 4) c.params.push_back(0.0);
    } else if (distortion == "equidistant" || distortion == "equi" || distortion == "kannala-brandt") {
      RAYSLAM_CHECK(coeffs.size() == 4, cat << ": equidistant coefficients are [k1, k2, k3, k4], got " << coeffs.size());
      c.model = CameraModel::kannala_brandt;
      c.params.insert(c.params.end(), coeffs.begin(), coeffs.end());
    } else {
      RAYSLAM_CHECK(distortion == "none" || distortion.empty(),
                    where << ": distortion model " << quoted(distortion)
                          << " is not supported (radtan, radial-tangential, equidistant, none)");
      for (double k : coeffs) RAYSLAM_CHECK(k == 0, cat << ": distortion coefficients given with distortion model none");
      c.model = CameraModel::pinhole;
    }
  } else if (camera_model == "ds" || camera_model == "double-sphere" || camera_model == "double_sphere") {
    RAYSLAM_CHECK(intr.size() == 6, at << ": ds intrinsics are [xi, alpha, fu, fv, cu, cv], got " << intr.size());
    RAYSLAM_CHECK(distortion == "none" || distortion.empty(),
                  where << ": the ds model takes no distortion model, got " << quoted(distortion));
    c.model = CameraModel::double_sphere;
    c.params = {intr[2], intr[3], intr[4], intr[5], intr[0], intr[1]};
  } else {
    RAYSLAM_CHECK(false, where << ": camera model " << quoted(camera_model)
                               << " is not supported (pinhole with radtan/equidistant/none, ds)");
  }
  return c;
}

inline bool is_number(const std::string& tok) {
  char* end = nullptr;
  std::strtod(tok.c_str(), &end);
  return end == tok.c_str() + tok.size() && end != tok.c_str();
}

/// Plain text: one camera per line, `[model] fx fy cx cy [coefficients]`, and an optional `resolution W H` line.
inline std::vector<CameraCalibration> plain_calibrations(std::istream& in, const std::string& name) {
  std::vector<CameraCalibration> out;
  LineReader lines(in, name);
  std::string line;
  int width = 0, height = 0;
  while (lines.next(line)) {
    if (blank_or_comment(line)) continue;
    std::istringstream ss(line);
    std::string first;
    ss >> first;
    const std::string word = lower(first);
    if (word == "resolution" || word == "size") {
      const auto r = parse_numbers(ss, lines.where());
      RAYSLAM_CHECK(r.size() == 2 && r[0] >= 1 && r[1] >= 1 && r[0] <= 1e6 && r[1] <= 1e6 && r[0] == int(r[0]) &&
                        r[1] == int(r[1]),
                    lines.where() << ": '" << first << "' takes two positive integers, width and height");
      width = int(r[0]), height = int(r[1]);
      continue;
    }
    CameraCalibration c;
    std::vector<double> v;
    if (is_number(first)) {
      v = parse_numbers(line, lines.where());
      RAYSLAM_CHECK(v.size() == 4 || v.size() == 8 || v.size() == 9,
                    lines.where() << ": " << v.size() << " numbers: expected fx fy cx cy (pinhole) or fx fy cx cy k1 "
                                  << "k2 p1 p2 [k3] (radial-tangential); name other models first (equidistant, ds)");
      c.model = v.size() == 4 ? CameraModel::pinhole : CameraModel::radial_tangential;
      if (v.size() == 8) v.push_back(0.0);  // k3 absent
    } else {
      v = parse_numbers(ss, lines.where());
      std::size_t n = 0;
      if (word == "pinhole") c.model = CameraModel::pinhole, n = 4;
      else if (word == "radtan" || word == "radial-tangential") c.model = CameraModel::radial_tangential, n = 9;
      else if (word == "equidistant" || word == "kannala-brandt") c.model = CameraModel::kannala_brandt, n = 8;
      else if (word == "ds" || word == "double-sphere") c.model = CameraModel::double_sphere, n = 6;
      else RAYSLAM_CHECK(false, lines.where() << ": unknown camera model " << quoted(first, 40)
                                              << " (pinhole, radtan, equidistant, ds)");
      if (c.model == CameraModel::radial_tangential && v.size() == 8) v.push_back(0.0);
      RAYSLAM_CHECK(v.size() == n, lines.where() << ": the " << first << " model takes " << n << " numbers, got "
                                                 << v.size());
    }
    c.params = v;
    out.push_back(c);
  }
  for (auto& c : out) c.width = width, c.height = height;
  return out;
}

}  // namespace detail

/// Every camera of a calibration text (format detected: a camchain has top-level `camN:` sections, a sensor.yaml an
/// `intrinsics:` key, anything else is plain). `source` names it in errors. No camera is an Error.
inline std::vector<CameraCalibration> parse_camera_calibrations(const std::string& text, const std::string& source) {
  std::vector<CameraCalibration> out;
  const bool yaml = text.find("intrinsics") != std::string::npos;
  std::istringstream in(text);
  if (yaml) {
    const auto es = detail::yaml_entries(in, source);
    std::vector<std::string> sections;
    for (const auto& e : es)
      if (e.section.empty() && e.value.empty() && e.key.size() > 3 && e.key.compare(0, 3, "cam") == 0 &&
          std::all_of(e.key.begin() + 3, e.key.end(), [](char c) { return std::isdigit(static_cast<unsigned char>(c)); }))
        sections.push_back(e.key);
    if (sections.empty()) {
      out.push_back(detail::calibration_from_entries(es, "", source));
    } else {
      for (const auto& s : sections) {
        std::vector<detail::YamlEntry> mine;
        for (const auto& e : es)
          if (e.section == s) mine.push_back(e);
        out.push_back(detail::calibration_from_entries(mine, s, source + " (" + s + ")"));
      }
    }
  } else {
    out = detail::plain_calibrations(in, source);
  }
  RAYSLAM_CHECK(!out.empty(), source << ": no camera calibration found");
  return out;
}

inline std::vector<CameraCalibration> read_camera_calibrations(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  RAYSLAM_CHECK(f.good(), "read_camera_calibrations: cannot open " << quoted(path, 200));
  std::ostringstream ss;
  ss << f.rdbuf();
  RAYSLAM_CHECK(ss.str().size() <= (std::size_t(1) << 24), path << ": larger than 16 MiB: not a calibration file");
  return parse_camera_calibrations(ss.str(), path);
}

/// Any of the image cameras.
template <class S>
using AnyImageCamera = std::variant<camera::Pinhole<S>, camera::RadialTangential<S>, camera::KannalaBrandt<S>,
                                    camera::DoubleSphere<S>>;

/// The camera of a calibration; width/height override (or supply, when the file has none) the resolution.
template <class S>
AnyImageCamera<S> make_camera(const CameraCalibration& c, int width = 0, int height = 0) {
  const int w = width > 0 ? width : c.width, h = height > 0 ? height : c.height;
  RAYSLAM_CHECK(w > 0 && h > 0, "make_camera: the calibration " << quoted(c.name.empty() ? "(unnamed)" : c.name)
                                                                 << " has no resolution: pass width and height");
  const auto build = [&](auto tag) -> AnyImageCamera<S> {
    using Cam = decltype(tag);
    RAYSLAM_CHECK(int(c.params.size()) == Cam::ParamDim, "make_camera: the " << to_string(c.model) << " model takes "
                                                                             << Cam::ParamDim << " parameters, got "
                                                                             << c.params.size());
    typename Cam::Params p;
    for (int k = 0; k < Cam::ParamDim; ++k) p[k] = S(c.params[std::size_t(k)]);
    return Cam::make(p, w, h);
  };
  switch (c.model) {
    case CameraModel::pinhole: return build(camera::Pinhole<S>());
    case CameraModel::radial_tangential: return build(camera::RadialTangential<S>());
    case CameraModel::kannala_brandt: return build(camera::KannalaBrandt<S>());
    case CameraModel::double_sphere: return build(camera::DoubleSphere<S>());
  }
  RAYSLAM_CHECK(false, "make_camera: unknown model");
  return camera::Pinhole<S>();
}

}  // namespace io
}  // namespace rayslam
