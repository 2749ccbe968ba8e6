#pragma once
/// \file timed_predictor.hpp
/// The caller's predictor (the network) as the System calls it: every prediction checked against the configured
/// size before use (ImagePrediction::check, check_prediction), the call timed into predict_s and the check into
/// check_s, and the caller's own scoped timer paused meanwhile. Called from the front end's thread and, in
/// asynchronous mode, the backend's (the predictor must then be thread-safe).
#include <string>
#include <type_traits>
#include <utility>

#include "rayslam/slam/prediction.hpp"
#include "rayslam/slam/scoped_timer.hpp"

namespace rayslam {
namespace slam {

namespace detail {
template <class P, class = void>
struct is_predictor : std::false_type {};
template <class P>
struct is_predictor<P, std::void_t<decltype(ImagePrediction(std::declval<P&>().mono(0))),
                                   decltype(std::declval<P&>().pair(0, 0).ii), decltype(std::declval<P&>().pair(0, 0).ji)>>
    : std::true_type {};
}  // namespace detail

/// True when P is a predictor: mono(frame) → ImagePrediction and pair(i, j) → a pair with images ii and ji
/// (PairPrediction, or a device pair such as cuda::DevicePairPrediction).
template <class P>
struct is_predictor : detail::is_predictor<P> {};

template <class Predictor>
class TimedPredictor {
  static_assert(is_predictor<Predictor>::value,
                "slam::System: Predictor needs mono(frame) -> ImagePrediction and pair(i, j) -> {ii, ji} "
                "(slam/prediction.hpp)");

 public:
  /// What the predictor's pair() returns (PairPrediction, or cuda::DevicePairPrediction), and one image of it.
  using Pair = decltype(std::declval<Predictor&>().pair(0, 0));
  using Image = std::decay_t<decltype(std::declval<const Pair&>().ii)>;

  TimedPredictor(Predictor& p, int width, int height, TimingsLog& log) : p_(p), w_(width), h_(height), log_(log) {}

  /// Frame f decoded against itself; `caller` (may be null) is paused for the call.
  ImagePrediction mono(int f, ScopedTimer* caller) {
    const ScopedTimer::Pause paused(caller);
    ImagePrediction p = [&] {
      const ScopedTimer t(log_, &Timings::predict_s);
      return ImagePrediction(p_.mono(f));
    }();
    const ScopedTimer t(log_, &Timings::check_s);
    p.check(w_, h_, "mono prediction of frame " + std::to_string(f));
    return p;
  }

  /// Frames i and j, both in frame i; `caller` (may be null) is paused for the call.
  Pair pair(int i, int j, ScopedTimer* caller) {
    const ScopedTimer::Pause paused(caller);
    Pair p = [&] {
      const ScopedTimer t(log_, &Timings::predict_s);
      return p_.pair(i, j);
    }();
    const ScopedTimer t(log_, &Timings::check_s);
    const std::string what = "pair prediction (" + std::to_string(i) + ", " + std::to_string(j) + ")";
    check_prediction(p.ii, w_, h_, what + ", image " + std::to_string(i));
    check_prediction(p.ji, w_, h_, what + ", image " + std::to_string(j));
    return p;
  }

 private:
  Predictor& p_;
  int w_, h_;
  TimingsLog& log_;
};

}  // namespace slam
}  // namespace rayslam
