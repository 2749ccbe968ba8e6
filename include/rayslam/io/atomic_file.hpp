#pragma once
/// \file atomic_file.hpp
/// Output files that are either complete or untouched. AtomicFile writes to a temporary file beside the target
/// (`.NAME.tmp-PID-N` in the same folder, so the rename cannot cross file systems), checks every byte reached the file
/// (flush and close are checked: a full disk or a size limit is an Error naming the file), and only then renames it
/// over the target. Destroyed without commit() (an exception on the way), it removes the temporary and the target
/// keeps its old contents. A target that exists and is not a regular file (/dev/stdout, a FIFO, /dev/full) is
/// written in place, since renaming over it would replace the device; its write errors are still checked.
/// A process killed between the two steps leaves the old target intact and a stray temporary.
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <string>
#include <utility>

#include <sys/stat.h>
#include <unistd.h>

#include "rayslam/core/error.hpp"

namespace rayslam {
namespace io {

class AtomicFile {
 public:
  explicit AtomicFile(std::string path, std::ios::openmode mode = std::ios::out) : path_(std::move(path)) {
    RAYSLAM_CHECK(!path_.empty(), "cannot write a file with an empty name");
    struct stat st {};
    const bool exists = ::stat(path_.c_str(), &st) == 0;
    RAYSLAM_CHECK(!(exists && S_ISDIR(st.st_mode)), "cannot write '" << path_ << "': it is a folder");
    in_place_ = exists && !S_ISREG(st.st_mode);
    if (in_place_) {
      tmp_ = path_;
    } else {
      static std::atomic<unsigned> counter{0};
      const auto slash = path_.find_last_of('/');
      const std::string dir = slash == std::string::npos ? "" : path_.substr(0, slash + 1);
      const std::string base = slash == std::string::npos ? path_ : path_.substr(slash + 1);
      tmp_ = dir + "." + base + ".tmp-" + std::to_string(long(::getpid())) + "-" + std::to_string(counter++);
    }
    f_.open(tmp_, mode | std::ios::out | std::ios::trunc);
    RAYSLAM_CHECK(f_.is_open(), "cannot write '" << path_ << "': " << std::strerror(errno));
  }
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  ~AtomicFile() {
    if (committed_) return;
    f_.close();
    if (!in_place_) std::remove(tmp_.c_str());
  }

  std::ostream& stream() { return f_; }
  const std::string& path() const { return path_; }

  /// Flushes and closes the file, checks that nothing failed, and renames it over the target.
  void commit() {
    RAYSLAM_CHECK(!committed_, "AtomicFile: '" << path_ << "' committed twice");
    f_.flush();
    const bool wrote = f_.good();
    errno = 0;
    f_.close();
    const int close_errno = errno;
    if (!wrote || f_.fail()) {
      if (!in_place_) std::remove(tmp_.c_str());
      committed_ = true;
      RAYSLAM_CHECK(false, "writing '" << path_ << "' failed"
                                       << (close_errno ? std::string(": ") + std::strerror(close_errno)
                                                       : std::string(" (disk full or file size limit?)")));
    }
    committed_ = true;
    if (!in_place_ && std::rename(tmp_.c_str(), path_.c_str()) != 0) {
      const int e = errno;
      std::remove(tmp_.c_str());
      RAYSLAM_CHECK(false, "cannot replace '" << path_ << "': " << std::strerror(e));
    }
  }

 private:
  std::string path_, tmp_;
  std::ofstream f_;
  bool in_place_ = false, committed_ = false;
};

/// Writes `path` atomically: write(stream) fills it, then it is checked and renamed into place.
template <class Write>
void write_file_atomically(const std::string& path, Write&& write, std::ios::openmode mode = std::ios::out) {
  AtomicFile f(path, mode);
  write(f.stream());
  f.commit();
}

}  // namespace io
}  // namespace rayslam
