#pragma once
/// \file scoped_timer.hpp
/// The System's timings (config.hpp's Timings) behind their own lock, and a scoped timer that adds its scope's
/// wall time, less the stretches it was paused for, to one of them. Pauses mark work timed elsewhere: the predictor
/// (predict_s, check_s) inside the front end's or the backend's scope, a synchronous backend run inside a frame.
#include <chrono>
#include <mutex>

#include "rayslam/slam/config.hpp"

namespace rayslam {
namespace slam {

/// Timings written by the front end's and the backend's threads. Its lock is the last in the System's lock order
/// (shared_keyframe_graph.hpp): nothing else is locked while it is held.
class TimingsLog {
 public:
  void add(double Timings::*what, double seconds) {
    std::lock_guard<std::mutex> l(m_);
    t_.*what += seconds;
  }
  void count(int Timings::*what) {
    std::lock_guard<std::mutex> l(m_);
    ++(t_.*what);
  }
  Timings get() const {
    std::lock_guard<std::mutex> l(m_);
    return t_;
  }

 private:
  mutable std::mutex m_;
  Timings t_;
};

class ScopedTimer {
  using clock = std::chrono::steady_clock;

 public:
  ScopedTimer(TimingsLog& log, double Timings::*what) : log_(log), what_(what), t0_(clock::now()) {}
  ScopedTimer(const ScopedTimer&) = delete;
  ScopedTimer& operator=(const ScopedTimer&) = delete;
  ~ScopedTimer() { log_.add(what_, elapsed()); }

  /// Seconds since construction, less the paused ones.
  double elapsed() const { return std::chrono::duration<double>(clock::now() - t0_ - paused_).count(); }

  /// Stops the timer for the Pause's lifetime (a null timer: nothing to pause).
  class Pause {
   public:
    explicit Pause(ScopedTimer* t) : t_(t), t0_(clock::now()) {}
    Pause(const Pause&) = delete;
    Pause& operator=(const Pause&) = delete;
    ~Pause() {
      if (t_) t_->paused_ += clock::now() - t0_;
    }

   private:
    ScopedTimer* t_;
    clock::time_point t0_;
  };

 private:
  TimingsLog& log_;
  double Timings::*what_;
  clock::time_point t0_;
  clock::duration paused_{0};
};

}  // namespace slam
}  // namespace rayslam
