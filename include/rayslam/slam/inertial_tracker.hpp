#pragma once
/// \file inertial_tracker.hpp
/// The System's inertial collaborator: it buffers the IMU readings that come with each frame and keeps inertial
/// states at tracked frames every InertialConfig::state_interval seconds — the visual keyframes of a dense system
/// are seconds apart on slow motion, too few for the IMU — each with its visual pose held as (keyframe, T_kf_f), so
/// that it follows the backend's keyframe corrections. It initialises from the states' visual poses
/// (inertial::align_visual_inertial: gyroscope and accelerometer biases, gravity, velocities and the map's metric
/// scale), then runs the fixed-lag smoother (inertial::ViSmoother) on every new state with the IMU factor from the
/// previous one and the visual relative pose between the two (from the map, made metric by the current scale, its
/// length loose by InertialConfig::visual_scale_drift). A monocular map's scale drifts: every rescale_interval the
/// alignment over the recent states re-estimates it for the edges to come.
/// Frames are reported in the smoother's metric, gravity-aligned world: the newest state's pose composed with the
/// frame's visual pose relative to it, and the velocity the IMU predicts from that state.
///
/// The IMU chain breaks on a gap between readings above InertialConfig::interval.max_gap, or on saturated readings:
/// the frames then have no inertial estimate (the visual system goes on unchanged) until an initialisation on the
/// keyframes after the break succeeds. Readings that are non-finite, or not after the previous reading, are
/// dropped and counted (InertialState::rejected_samples), never integrated.
///
/// Runs on the front end's thread only; keyframe poses are read through the caller's pose_of(k) (the keyframe
/// graph's lock).
#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <sstream>
#include <utility>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/slam/config.hpp"
#include "rayslam/slam/inertial_config.hpp"

namespace rayslam {
namespace slam {

class InertialTracker {
 public:
  using Sample = inertial::ImuSample<double>;

  explicit InertialTracker(const InertialConfig& cfg) : cfg_(cfg) {
    cfg_.alignment.visual_position_sigma = cfg_.visual_position_sigma;
    cfg_.alignment.visual_rotation_sigma = cfg_.visual_rotation_sigma;
    cfg_.alignment.gravity_magnitude = cfg.gravity_magnitude;
    cfg_.smoother.gravity = Eigen::Vector3d(0, 0, -cfg.gravity_magnitude);
  }

  /// Whether IMU readings have been received (from then on every frame goes through the tracker).
  bool active() const { return mode_ != InertialMode::off; }

  /// Throws rayslam::Error, changing nothing, unless t follows the previous frame's timestamp (the IMU chain needs
  /// time order) and, on the first readings, unless the configuration is usable.
  void check_frame(double t) const {
    RAYSLAM_CHECK(std::isfinite(t), "System::process: timestamp " << t << " is not finite");
    RAYSLAM_CHECK(!has_frame_ || t > last_frame_t_, "System::process: with IMU readings, frame timestamps must "
                                                    "increase (" << t << " after " << last_frame_t_ << ")");
    if (mode_ == InertialMode::off) {
      cfg_.noise.check("SystemConfig::inertial.noise");
      RAYSLAM_CHECK(cfg_.T_BC.params().allFinite(), "SystemConfig::inertial.T_BC is not finite");
      RAYSLAM_CHECK(std::isfinite(cfg_.gravity_magnitude) && cfg_.gravity_magnitude > 0,
                    "SystemConfig::inertial.gravity_magnitude " << cfg_.gravity_magnitude << " must be > 0");
      RAYSLAM_CHECK(cfg_.init_seconds > 0 && cfg_.init_max_seconds >= cfg_.init_seconds &&
                        cfg_.init_min_states >= 3 && cfg_.smoother.window >= 2,
                    "SystemConfig::inertial: init_seconds must be > 0 and ≤ init_max_seconds, init_min_states "
                    "≥ 3, smoother.window ≥ 2");
      RAYSLAM_CHECK(cfg_.visual_position_sigma > 0 && cfg_.visual_rotation_sigma > 0,
                    "SystemConfig::inertial: visual_position_sigma and visual_rotation_sigma must be > 0");
    }
  }

  /// Appends the readings that are finite and after the buffer's last (the others are dropped and counted).
  void add_samples(const std::vector<Sample>& s) {
    if (mode_ == InertialMode::off) mode_ = InertialMode::initializing;
    for (const Sample& x : s) {
      if (!(std::isfinite(x.t) && x.gyro.allFinite() && x.accel.allFinite())) {
        reject(x, "a non-finite reading");
      } else if (!buf_.empty() && x.t <= buf_.back().t) {
        std::ostringstream why;
        why << "not after the previous reading (t = " << buf_.back().t << ")";
        reject(x, why.str());
      } else {
        buf_.push_back(x);
        ++accepted_;
      }
    }
  }

  /// After the System processed frame `frame` at t with result r: a frame with a visual pose becomes an inertial
  /// state (of the initialisation or the smoother) when state_interval has passed since the last; returns the
  /// frame's inertial estimate (also kept for frames()).
  template <class PoseOf>
  InertialFrame on_frame(int frame, double t, const FrameResult& r, PoseOf&& pose_of) {
    has_frame_ = true;
    last_frame_t_ = t;
    VisualPose vp;
    if (r.keyframe >= 0) {
      const bool is_keyframe = r.outcome == FrameOutcome::initialized || r.outcome == FrameOutcome::new_keyframe ||
                               r.outcome == FrameOutcome::relocalized;
      vp = {frame, t, r.keyframe, is_keyframe ? lie::Sim3d() : r.tracking.T_kf};
      if (!has_state_ || t - last_state_.t >= cfg_.state_interval - 1e-9) on_state(vp, pose_of);
    }
    InertialFrame f = estimate(t, r.keyframe >= 0 ? &vp : nullptr, pose_of);
    frames_.push_back({frame, t, f});
    trim();
    return f;
  }

  InertialState state() const {
    InertialState s;
    s.mode = mode_;
    s.status = status_;
    s.alignments = alignments_;
    s.initializations = initializations_;
    s.rescales = rescales_;
    s.rescales_ok = rescales_ok_;
    s.chain_breaks = chain_breaks_;
    s.samples = accepted_;
    s.rejected_samples = rejected_;
    s.last_rejection = last_rejection_;
    if (mode_ == InertialMode::running) {
      s.scale = scale_;
      s.initial_scale = align_.scale;
      s.init_begin = init_begin_;
      s.init_end = init_end_;
      s.scale_std = align_.scale_std;
      s.gravity_std_deg = align_.gravity_std_deg;
      s.gravity_map = align_.gravity_W;
      s.T_gW = lie::Sim3d(align_.R_gW(), Eigen::Vector3d::Zero(), align_.scale);
      for (const inertial::ViKeyframe& k : sm_->keyframes())
        s.window.push_back({int(k.id), k.t, k.x.pose, k.x.velocity, k.b});
    }
    return s;
  }

  const std::vector<InertialFramePose>& frames() const { return frames_; }

 private:
  /// A frame's visual pose: its keyframe's current pose times T_kf_f.
  struct VisualPose {
    int frame = -1;
    double t = 0;
    int keyframe = -1;
    lie::Sim3d T_kf;
  };

  void reject(const Sample& x, const std::string& why) {
    ++rejected_;
    std::ostringstream m;
    m << "IMU reading at t = " << x.t << ": " << why;
    last_rejection_ = m.str();
  }

  /// A gap or saturation: one chain break however many states it spans (the states within it start chains that
  /// break again at once).
  void break_chain(Status s) {
    if (!broken_) ++chain_breaks_;
    broken_ = true;
    status_ = s;
    mode_ = InertialMode::initializing;
    sm_.reset();
    recent_.clear();
    recent_imu_.clear();
    has_state_ = false;
  }

  /// Preintegrates the buffered readings over [t0, t1] at bias b.
  Status preintegrate(double t0, double t1, const inertial::ImuBias<double>& b,
                      inertial::ImuPreintegration<double>& pre) const {
    pre = inertial::ImuPreintegration<double>(cfg_.noise, b);
    return pre.integrate(buf_, t0, t1, cfg_.interval);
  }

  /// The camera pose of a visual pose in the map (rotation and centre; the Sim(3) scale is the pointmap's).
  template <class PoseOf>
  static lie::SE3d map_pose(const VisualPose& v, PoseOf& pose_of) {
    const lie::Sim3d T = pose_of(v.keyframe) * v.T_kf;
    return lie::SE3d(T.so3(), T.translation());
  }

  template <class PoseOf>
  void on_state(const VisualPose& v, PoseOf& pose_of) {
    const double t = v.t;
    inertial::ImuPreintegration<double> pre;
    if (has_state_) {
      const inertial::ImuBias<double> b = mode_ == InertialMode::running ? sm_->newest().b : inertial::ImuBias<double>();
      const Status s = preintegrate(last_state_.t, t, b, pre);
      if (s != Status::ok) break_chain(s);
    }
    if (has_state_) {  // the chain goes on: pre joins the previous state to this one
      broken_ = false;
      if (mode_ == InertialMode::running) add_to_smoother(v, pre, pose_of);
      recent_imu_.push_back(pre);
    }
    recent_.push_back(v);
    last_state_ = v, has_state_ = true;
    const bool running = mode_ == InertialMode::running;
    const double window = running ? cfg_.rescale_window_seconds : cfg_.init_max_seconds;
    while (recent_.size() > 1 && t - recent_.front().t > window + 1e-9) {
      recent_.erase(recent_.begin());
      recent_imu_.erase(recent_imu_.begin());
    }
    const bool enough = int(recent_.size()) >= cfg_.init_min_states && t - recent_.front().t >= cfg_.init_seconds - 1e-9;
    if (!running && enough) {
      initialize(pose_of);
    } else if (running && enough && cfg_.rescale_interval > 0 && t - last_rescale_t_ >= cfg_.rescale_interval - 1e-9) {
      rescale(pose_of);
    }
  }

  /// The smoother's next state: the IMU factor from the newest and the visual relative pose between the two, in the
  /// body frame, made metric by the current scale.
  template <class PoseOf>
  void add_to_smoother(const VisualPose& v, const inertial::ImuPreintegration<double>& pre, PoseOf& pose_of) {
    const inertial::ViKeyframe& last = sm_->newest();
    const lie::SE3d Zc = map_pose(last_state_, pose_of).inverse() * map_pose(v, pose_of);
    graph::PoseEdge e;
    e.a = int(last.id);
    e.b = v.frame;
    e.Z = cfg_.T_BC * lie::SE3d(Zc.so3(), scale_ * Zc.translation()) * cfg_.T_BC.inverse();
    // Translation: σ⊥ across the motion, σ∥ = √(σ⊥² + (drift·|t|)²) along it (the residual's translation is in the
    // frame of Z's target, where the motion's direction is R_Zᵀ·t_Z), so the IMU fixes the length of the step.
    const double sp = cfg_.visual_position_sigma * scale_;
    const Eigen::Vector3d t = e.Z.translation();
    Eigen::Matrix3d St = Eigen::Matrix3d::Identity() / sp;
    if (t.norm() > 0 && cfg_.visual_scale_drift > 0) {
      const Eigen::Vector3d u = e.Z.so3().inverse().act(t.normalized());
      const double sl = std::hypot(sp, cfg_.visual_scale_drift * t.norm());
      St += (1 / sl - 1 / sp) * u * u.transpose();
    }
    e.sqrt_information.setZero();
    e.sqrt_information.topLeftCorner<3, 3>() = St;
    e.sqrt_information.bottomRightCorner<3, 3>() = Eigen::Matrix3d::Identity() / cfg_.visual_rotation_sigma;
    e.information = e.sqrt_information * e.sqrt_information;
    sm_->add(v.frame, v.t, pre, {e});
    status_ = Status::ok;
  }

  template <class PoseOf>
  inertial::ViAlignment align_recent(PoseOf& pose_of) {
    inertial::ViAlignmentInput in;
    in.T_CB = cfg_.T_BC.inverse();
    for (const VisualPose& k : recent_) in.T_WC.push_back(map_pose(k, pose_of));
    in.imu = recent_imu_;
    return inertial::align_visual_inertial(in, cfg_.alignment);
  }

  /// The visual–inertial alignment over the recent states; on success the smoother starts at the newest of them.
  template <class PoseOf>
  void initialize(PoseOf& pose_of) {
    ++alignments_;
    inertial::ViAlignment a = align_recent(pose_of);
    status_ = a.status;
    if (a.status != Status::ok) return;
    const VisualPose& v = recent_.back();
    inertial::ViKeyframe k0;
    k0.id = v.frame;
    k0.t = v.t;
    k0.x.pose = a.to_metric(map_pose(v, pose_of)) * cfg_.T_BC.inverse();
    k0.x.velocity = a.R_gW().act(a.velocities.back());
    k0.b = a.bias;
    inertial::Vec15 sd;
    sd << Eigen::Vector3d::Constant(cfg_.start_position_sigma), Eigen::Vector3d::Constant(cfg_.start_rotation_sigma),
        Eigen::Vector3d::Constant(cfg_.start_velocity_sigma), Eigen::Vector3d::Constant(cfg_.start_accel_bias_sigma),
        Eigen::Vector3d::Constant(cfg_.start_gyro_bias_sigma);
    inertial::Mat15 info = inertial::Mat15::Zero();
    info.diagonal() = sd.cwiseInverse().cwiseAbs2();
    auto sm = std::make_unique<inertial::ViSmoother>(cfg_.noise, cfg_.smoother);
    sm->start(k0, info);
    sm_ = std::move(sm);
    init_begin_ = recent_.front().t;
    init_end_ = v.t;
    scale_ = a.scale;
    align_ = std::move(a);
    mode_ = InertialMode::running;
    last_rescale_t_ = v.t;
    ++initializations_;
  }

  /// The map's scale drifts (a monocular map's does): the alignment over the recent states re-estimates it for the
  /// visual edges to come; an alignment that does not determine it leaves it as it was.
  template <class PoseOf>
  void rescale(PoseOf& pose_of) {
    last_rescale_t_ = recent_.back().t;
    ++rescales_;
    const inertial::ViAlignment a = align_recent(pose_of);
    if (a.status == Status::ok) scale_ = a.scale, ++rescales_ok_;
  }

  template <class PoseOf>
  InertialFrame estimate(double t, const VisualPose* v, PoseOf& pose_of) {
    InertialFrame f;
    if (mode_ != InertialMode::running) return f;
    const inertial::ViKeyframe& a = sm_->newest();
    const Eigen::Vector3d g(0, 0, -cfg_.gravity_magnitude);
    inertial::NavState<double> x = a.x;
    if (t > a.t) {
      inertial::ImuPreintegration<double> pre;
      const Status s = preintegrate(a.t, t, a.b, pre);
      if (s != Status::ok) {
        break_chain(s);
        return f;
      }
      x = pre.predict(a.x, a.b, g);
    }
    f.bias = a.b;
    f.velocity = x.velocity;
    if (v) {
      f.source = InertialSource::visual_inertial;
      lie::SE3d Zc;  // the frame's camera relative to the newest state's, metric
      if (v->frame != last_state_.frame) {
        Zc = map_pose(last_state_, pose_of).inverse() * map_pose(*v, pose_of);
        Zc = lie::SE3d(Zc.so3(), scale_ * Zc.translation());
      }
      f.T_WC = a.x.pose * cfg_.T_BC * Zc;
      f.T_WB = f.T_WC * cfg_.T_BC.inverse();
    } else if (t - a.t <= cfg_.max_inertial_only_seconds) {
      f.source = InertialSource::inertial_only;
      f.T_WB = x.pose;
      f.T_WC = x.pose * cfg_.T_BC;
    } else {
      f = InertialFrame();
    }
    return f;
  }

  /// Drops the readings no interval will need: those before the newest state (every interval starts there — while
  /// running it is the smoother's newest keyframe — and the alignment window keeps its intervals preintegrated) and
  /// older than a second, keeping one reading before that time.
  void trim() {
    if (buf_.size() < 4096) return;
    double keep_from = buf_.back().t - 1.0;
    if (has_state_) keep_from = std::min(keep_from, last_state_.t);
    auto it = std::lower_bound(buf_.begin(), buf_.end(), keep_from, [](const Sample& s, double v) { return s.t < v; });
    if (it != buf_.begin()) --it;
    const std::size_t drop = std::size_t(it - buf_.begin());
    if (2 * drop >= buf_.size()) buf_.erase(buf_.begin(), it);
  }

  InertialConfig cfg_;
  InertialMode mode_ = InertialMode::off;
  Status status_ = Status::ok;
  std::vector<Sample> buf_;
  /// The states of the alignment window (initialisation, then rescaling), on an unbroken IMU chain.
  std::vector<VisualPose> recent_;
  std::vector<inertial::ImuPreintegration<double>> recent_imu_;  ///< recent_imu_[k]: recent_[k] → recent_[k + 1]
  VisualPose last_state_;  ///< the newest state (the smoother's newest while running)
  bool has_state_ = false;
  bool broken_ = false;  ///< the latest interval broke the chain
  double scale_ = 1;  ///< metres per map unit, for the visual edges
  double init_begin_ = 0, init_end_ = 0, last_rescale_t_ = 0;
  int rescales_ = 0, rescales_ok_ = 0;
  std::unique_ptr<inertial::ViSmoother> sm_;
  inertial::ViAlignment align_;
  std::vector<InertialFramePose> frames_;
  bool has_frame_ = false;
  double last_frame_t_ = 0;
  int alignments_ = 0, initializations_ = 0, chain_breaks_ = 0;
  long long accepted_ = 0, rejected_ = 0;
  std::string last_rejection_;
};

}  // namespace slam
}  // namespace rayslam
