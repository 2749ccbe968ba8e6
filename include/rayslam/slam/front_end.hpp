#pragma once
/// \file front_end.hpp
/// slam::System's per-frame steps against the current keyframe (reference §2–§4): match the keyframe's pixels into
/// the frame (from the previous frame's matches), q = √(Q_f[idx]·Q_k), track T_kf_f, fuse the keyframe's new
/// prediction into its map. Two implementations with one interface:
///  * HostFrontEnd<Policy>: the algorithms through Policy on host memory (exec::seq, exec::Par, and device policies
///    that take host views, such as cuda_host::Policy);
///  * a policy's resident front end: a device policy whose namespace declares make_resident_front_end(policy)
///    (exec::Cuda: rayslam/slam/cuda/front_end.cuh) keeps the frame's predictions, the keyframe's map and the matches on
///    the device between the steps.
/// front_end_for<Policy> picks the resident one where it exists. The interface:
///   track(cfg, model, loss, Xff, Xkf, kf, kf_conf, T0, use_init) → TrackResult   (Xkf: the keyframe's prediction
///        in the frame's coordinates; kf_conf: kf's C/N; use_init: start from the kept matches, if any; the
///        resident one locks kf.map_mutex, so the caller must not hold it)
///   fuse(cfg, kf, Xkf, T_kf)      Xkf moved by T_kf into kf's map, C/N refreshed, map_version bumped (locks
///                                 kf.map_mutex; the resident one leaves kf's host map.X/map.C/conf_avg behind
///                                 until kf.sync_host(), see Keyframe::newer)
///   keep_matches_as_init(), drop_matches_init()
#include <cmath>
#include <cstdint>
#include <mutex>
#include <type_traits>
#include <utility>
#include <vector>

#include "rayslam/match/match.hpp"
#include "rayslam/residual/models.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/slam/config.hpp"
#include "rayslam/slam/keyframe.hpp"
#include "rayslam/slam/prediction.hpp"
#include "rayslam/track/fusion.hpp"
#include "rayslam/track/tracker.hpp"

namespace rayslam {
namespace slam {

template <class Policy>
class HostFrontEnd {
 public:
  explicit HostFrontEnd(const Policy& policy) : policy_(policy) {}

  template <class Model, class Loss>
  track::TrackResult track(const SystemConfig& cfg, const Model& model, const Loss& loss, const ImagePrediction& Xff,
                           const ImagePrediction& Xkf, const Keyframe& kf, const std::vector<float>& kf_conf,
                           const lie::Sim3d& T0, bool use_init) {
    const int N = Xff.size();
    const std::size_t n_px = static_cast<std::size_t>(N);
    idx_.resize(n_px);
    valid_.resize(n_px);
    q_.resize(n_px);
    psub_.resize(2 * n_px);
    const bool init = use_init && prev_.size() == n_px;
    match::match_into(policy_, cfg.matching, Xff.points(), Xkf.points(), Xff.desc(), Xkf.desc(),
                      init ? prev_.data() : nullptr, idx_.data(), valid_.data(), psub_.data(), mws_);
    for (std::size_t n = 0; n < n_px; ++n) q_[n] = match_confidence(Xff.Q[std::size_t(idx_[n])], Xkf.Q[n]);
    track::TrackInput in;
    in.X_frame = Xff.points();
    in.C_frame = Xff.conf();
    in.X_kf = PointmapView<const float>(kf.map.X.data(), kf.map.width, kf.map.height);
    in.C_kf = ImageView<const float, 1>(kf_conf.data(), kf.map.width, kf.map.height);
    in.idx = idx_.data();
    in.valid = valid_.data();
    in.q = q_.data();
    in.p_sub = cfg.subpixel ? psub_.data() : nullptr;
    return track::track(policy_, cfg.tracking, model, loss, in, T0, &tws_);
  }

  void fuse(const SystemConfig& cfg, Keyframe& kf, const ImagePrediction& Xkf, const lie::Sim3d& T_kf) {
    const int N = Xkf.size();
    moved_.resize(3 * static_cast<std::size_t>(N));
    for (int n = 0; n < N; ++n) {
      const Eigen::Vector3d x = T_kf.act(point_at(Xkf.points(), n).cast<double>());
      for (int c = 0; c < 3; ++c) moved_[3 * std::size_t(n) + std::size_t(c)] = float(x[c]);
    }
    std::lock_guard<std::mutex> lk(kf.map_mutex);
    track::fuse(policy_, cfg.fusion, kf.map, PointmapView<const float>(moved_.data(), Xkf.width, Xkf.height),
                Xkf.conf());
    kf.refresh_conf();
    ++kf.map_version;
  }

  void keep_matches_as_init() { prev_ = idx_; }
  void drop_matches_init() { prev_.clear(); }

 private:
  Policy policy_;
  std::vector<std::int32_t> prev_, idx_;
  std::vector<std::uint8_t> valid_;
  std::vector<float> q_, psub_, moved_;
  match::MatchWorkspace mws_;
  track::TrackWorkspace tws_;
};

namespace detail {
template <class Policy, class = void>
struct has_resident_front_end : std::false_type {};
template <class Policy>
struct has_resident_front_end<Policy, std::void_t<decltype(make_resident_front_end(std::declval<const Policy&>()))>>
    : std::true_type {};
}  // namespace detail

namespace detail {
/// A device policy whose context says it has a resident front end (cuda::Context): one translation unit must not
/// build System with the host front end while another builds it with the resident one.
template <class Policy, class = void>
struct context_has_resident_front_end : std::false_type {};
template <class Policy>
struct context_has_resident_front_end<Policy, std::void_t<decltype(Policy::context_type::has_resident_front_end)>>
    : std::bool_constant<Policy::context_type::has_resident_front_end> {};
}  // namespace detail

namespace detail {
template <class F, class = void>
struct is_front_end : std::false_type {};
template <class F>
struct is_front_end<
    F, std::void_t<decltype(std::declval<F&>().track(
                       std::declval<const SystemConfig&>(), std::declval<const residual::RayDistance<double>&>(),
                       std::declval<const robust::Huber<double>&>(), std::declval<const ImagePrediction&>(),
                       std::declval<const ImagePrediction&>(), std::declval<Keyframe&>(),
                       std::declval<const std::vector<float>&>(), std::declval<const lie::Sim3d&>(), true)),
                   decltype(std::declval<F&>().fuse(std::declval<const SystemConfig&>(), std::declval<Keyframe&>(),
                                                    std::declval<const ImagePrediction&>(),
                                                    std::declval<const lie::Sim3d&>())),
                   decltype(std::declval<F&>().keep_matches_as_init()),
                   decltype(std::declval<F&>().drop_matches_init())>> : std::true_type {};
}  // namespace detail

/// True when F offers the front-end interface at the top of this file (checked with the reference model and loss;
/// the members are templates over both).
template <class F>
struct is_front_end : detail::is_front_end<F> {};

/// The front end System runs under Policy.
template <class Policy, bool Resident = detail::has_resident_front_end<Policy>::value>
struct front_end_for {
  static_assert(!detail::context_has_resident_front_end<Policy>::value,
                "slam::System on exec::Cuda: include rayslam/cuda.cuh (its resident front end, slam/cuda/front_end.cuh)");
  using type = HostFrontEnd<Policy>;
  static constexpr bool resident = false;
  static type make(const Policy& policy) { return type(policy); }
};
template <class Policy>
struct front_end_for<Policy, true> {
  using type = decltype(make_resident_front_end(std::declval<const Policy&>()));
  static_assert(is_front_end<type>::value,
                "make_resident_front_end(policy) must return a front end: track, fuse, keep_matches_as_init and "
                "drop_matches_init as at the top of slam/front_end.hpp");
  static constexpr bool resident = true;
  static type make(const Policy& policy) { return make_resident_front_end(policy); }
};

}  // namespace slam
}  // namespace rayslam
