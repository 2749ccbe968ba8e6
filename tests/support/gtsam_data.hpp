#pragma once
/// Where the gtsam wheel's Data folder is (its real BA and VO problems): $RAYSLAM_GTSAM_DATA, else the folder CMake
/// found in the test venv (scripts/test_venv.sh installs gtsam there), else "" — tests that need it then skip.
#include <cstdlib>
#include <fstream>
#include <string>

namespace rayslam_test {

inline std::string gtsam_data_dir() {
  if (const char* e = std::getenv("RAYSLAM_GTSAM_DATA")) return e;
#ifdef RAYSLAM_GTSAM_DATA_DIR
  return RAYSLAM_GTSAM_DATA_DIR;
#else
  return "";
#endif
}

/// The path of a gtsam data file, or "" when the folder or the file is absent.
inline std::string gtsam_data_file(const std::string& name) {
  const std::string dir = gtsam_data_dir();
  if (dir.empty()) return "";
  const std::string path = dir + "/" + name;
  return std::ifstream(path).good() ? path : "";
}

}  // namespace rayslam_test
