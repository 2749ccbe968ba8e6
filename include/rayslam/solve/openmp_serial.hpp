#pragma once
/// \file openmp_serial.hpp
/// Keeps a third-party library's OpenMP regions serial on the calling thread for a scope.
///
/// Why: CHOLMOD's supernodal numeric factorisation opens an OpenMP region per supernode with a thread count fixed
/// when SuiteSparse was built (`num_threads(CHOLMOD_OMP_NUM_THREADS)`, 4 in Debian's build), which overrides
/// OMP_NUM_THREADS. Those regions only copy small blocks, so on few cores the thread hand-offs dominate: on the 2-core
/// box, sphere2500's factorisation takes ≈ 100 ms with them and ≈ 25 ms without (bench/RESULTS.md). The BLAS calls
/// inside are unaffected (their threading is OPENBLAS_NUM_THREADS's business).
///
/// How: the OpenMP runtime's max-active-levels ICV of the calling thread is set to 0 for the scope (every region it
/// opens then runs on one thread) and restored afterwards. The runtime is looked up with dlsym, so rayslam neither
/// links libgomp nor needs -fopenmp; where no OpenMP runtime is loaded (or on platforms without dlfcn.h) this is a
/// no-op.
#if defined(__has_include)
#if __has_include(<dlfcn.h>)
#include <dlfcn.h>
#define RAYSLAM_HAVE_DLSYM 1
#endif
#endif

namespace rayslam {
namespace solve {

class ScopedOpenMPSerial {
 public:
  explicit ScopedOpenMPSerial(bool enable = true) {
#ifdef RAYSLAM_HAVE_DLSYM
    if (!enable) return;
    const Runtime& rt = runtime();
    if (rt.get && rt.set) {
      saved_ = rt.get();
      rt.set(0);
      active_ = true;
    }
#else
    (void)enable;
#endif
  }
  ~ScopedOpenMPSerial() {
#ifdef RAYSLAM_HAVE_DLSYM
    if (active_) runtime().set(saved_);
#endif
  }
  ScopedOpenMPSerial(const ScopedOpenMPSerial&) = delete;
  ScopedOpenMPSerial& operator=(const ScopedOpenMPSerial&) = delete;

  /// Whether an OpenMP runtime was found in the process (and so whether the guard does anything).
  static bool available() {
#ifdef RAYSLAM_HAVE_DLSYM
    return runtime().get && runtime().set;
#else
    return false;
#endif
  }

 private:
#ifdef RAYSLAM_HAVE_DLSYM
  struct Runtime {
    int (*get)() = nullptr;
    void (*set)(int) = nullptr;
  };
  static const Runtime& runtime() {
    static const Runtime rt = [] {
      Runtime r;
      r.get = reinterpret_cast<int (*)()>(dlsym(RTLD_DEFAULT, "omp_get_max_active_levels"));
      r.set = reinterpret_cast<void (*)(int)>(dlsym(RTLD_DEFAULT, "omp_set_max_active_levels"));
      return r;
    }();
    return rt;
  }
  int saved_ = 0;
  bool active_ = false;
#endif
};

}  // namespace solve
}  // namespace rayslam
