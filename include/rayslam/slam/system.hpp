#pragma once
/// \file system.hpp
/// The SLAM system (reference §3, §5, §6): per frame predict with the current keyframe, match, track, fuse, test for
/// a keyframe; on a new keyframe add the consecutive edge and the retrieval candidates' edges, then run the dense
/// backend over all keyframes. Tracking loss → relocalisation against retrieved keyframes with the stricter edge
/// threshold, then tracking resumes from the relocalised keyframe.
///
/// System<Predictor, Model, Policy, Loss>:
///  * Predictor (the network, the caller's): `ImagePrediction mono(int frame)` (the image decoded against itself, in
///    its own frame) and `PairPrediction pair(int i, int j)` (frames i and j, both in frame i); every prediction is
///    cfg.width × cfg.height and is checked (ImagePrediction::check) before use;
///  * Model: a residual model of residual/models.hpp (its camera model inside: RayDistance = generic central rays,
///    PixelLogDepth = calibrated pinhole); Policy: exec::Seq or exec::Par; Loss: a robust loss (Huber 1.345).
///
/// Every frame's pose is kept relative to its keyframe (T_WC = T_WC_kf · T_kf_f), so backend corrections carry over
/// to all frames. Lost frames have no pose. By default keyframes carry no cap; memory grows with keyframes (their
/// canonical map, ≈ 16 bytes per pixel) and edges (≈ 17 bytes per pixel per direction); cfg.backend.window bounds
/// the backend cost, and cfg.max_keyframes (with the window) bounds the memory by culling redundant keyframes.
/// Keyframe ids stay stable under culling: a culled keyframe keeps its slot and pose, without its map.
#include <chrono>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

#include "rayslam/exec/policy.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/slam/config.hpp"
#include "rayslam/slam/dense_map.hpp"
#include "rayslam/slam/keyframe.hpp"
#include "rayslam/slam/keyframe_culling.hpp"

namespace rayslam {
namespace slam {

/// One processed frame; pose() composes with the keyframe's current pose.
struct FramePose {
  int frame = 0;
  double timestamp = 0;
  int keyframe = -1;  ///< −1: lost
  lie::Sim3d T_kf;    ///< T_kf_f
  lie::Sim3d T_WC;    ///< filled by System::frame_poses()
};

template <class Predictor, class Model, class Policy = exec::Seq, class Loss = robust::Huber<double>>
class System {
 public:
  System(Predictor& predictor, SystemConfig cfg = {}, Model model = {}, Policy policy = {}, Loss loss = {})
      : pred_(predictor), cfg_(std::move(cfg)), model_(model), policy_(policy), loss_(loss), retrieval_(cfg_.retrieval) {
    RAYSLAM_CHECK(cfg_.width >= 1 && cfg_.height >= 1, "System: image size " << cfg_.width << "x" << cfg_.height);
    RAYSLAM_CHECK(cfg_.retrieval_k >= 0 && cfg_.feature_stride >= 0 && cfg_.max_features >= 0,
                  "System: retrieval_k, feature_stride and max_features must be non-negative");
    if (cfg_.feature_stride == 0) cfg_.feature_stride = std::max(1, cfg_.width / 32);
    RAYSLAM_CHECK(cfg_.max_keyframes >= 0, "System: max_keyframes " << cfg_.max_keyframes << " is negative");
    if (cfg_.max_keyframes > 0) {
      RAYSLAM_CHECK(cfg_.backend.window > 0, "System: max_keyframes needs the windowed backend (backend.window > 0): "
                                             "the full backend would optimise culled keyframes");
      const int least = cfg_.backend.window + int(cfg_.backend.pinned.size()) + 2;
      RAYSLAM_CHECK(cfg_.max_keyframes >= least, "System: max_keyframes " << cfg_.max_keyframes << " is below window + "
                                                                          "pinned + 2 = " << least);
    }
    if (cfg_.asynchronous) worker_ = std::thread([this] { backend_loop(); });
  }
  System(const System&) = delete;
  System& operator=(const System&) = delete;
  ~System() {
    if (worker_.joinable()) {
      {
        std::lock_guard<std::mutex> l(queue_m_);
        stop_ = true;
      }
      queue_cv_.notify_all();
      worker_.join();
    }
  }

  /// Processes the caller's frame `frame` (an id the predictor understands) taken at `timestamp`.
  FrameResult process(int frame, double timestamp) {
    rethrow_backend_error();
    RAYSLAM_CHECK(std::isfinite(timestamp), "System::process: timestamp of frame " << frame << " is not finite");
    FrameResult r;
    if (mode_ == Mode::initializing) r = initialize(frame, timestamp);
    else if (mode_ == Mode::tracking) r = track_frame(frame, timestamp);
    else r = relocalize(frame, timestamp);
    ++timings_.frames;
    return r;
  }

  /// Asynchronous mode: blocks until the backend has processed every queued keyframe. Synchronous: no-op.
  void wait_backend() {
    if (!cfg_.asynchronous) return;
    std::unique_lock<std::mutex> l(queue_m_);
    idle_cv_.wait(l, [&] { return queue_.empty() && !busy_; });
    l.unlock();
    rethrow_backend_error();
  }

  Mode mode() const { return mode_; }
  const SystemConfig& config() const { return cfg_; }
  /// Keyframes ever made (ids 0 … n−1), culled ones included.
  int num_keyframes() const {
    std::lock_guard<std::mutex> l(state_m_);
    return int(kfs_.size());
  }
  /// Keyframes held now (num_keyframes() less the culled ones).
  int num_live_keyframes() const {
    std::lock_guard<std::mutex> l(state_m_);
    return int(kfs_.size()) - culled_;
  }

  std::vector<KeyframeInfo> keyframes() const {
    std::lock_guard<std::mutex> l(state_m_);
    return keyframe_infos();
  }

  /// Every processed frame, in order, with its current world pose (lost frames: keyframe = −1, identity pose).
  std::vector<FramePose> frame_poses() const {
    std::lock_guard<std::mutex> l(state_m_);
    std::vector<FramePose> v = records_;
    for (auto& f : v)
      if (f.keyframe >= 0) f.T_WC = T_WC_[std::size_t(f.keyframe)] * f.T_kf;
    return v;
  }

  /// Keyframe canonical pointmaps in the world frame, pixels with C/N > conf_threshold (default: the config's).
  DenseMap dense_map(float conf_threshold = -1.f) const {
    if (conf_threshold < 0) conf_threshold = cfg_.map_conf_threshold;
    std::lock_guard<std::mutex> l(state_m_);
    DenseMap m;
    for (std::size_t k = 0; k < kfs_.size(); ++k) {
      if (!kfs_[k]) continue;  // culled
      std::lock_guard<std::mutex> lk(kfs_[k]->map_mutex);
      append_keyframe_points(m, int(k), kfs_[k]->map, kfs_[k]->conf_avg, kfs_[k]->rgb, T_WC_[k], conf_threshold);
    }
    return m;
  }

  /// Colour for keyframe k's map export: H·W·3 values in [0, 1] (e.g. the keyframe's image).
  void set_keyframe_colour(int k, std::vector<float> rgb) {
    std::lock_guard<std::mutex> l(state_m_);
    RAYSLAM_CHECK(k >= 0 && k < int(kfs_.size()), "set_keyframe_colour: keyframe " << k << " out of range");
    RAYSLAM_CHECK(kfs_[std::size_t(k)], "set_keyframe_colour: keyframe " << k << " was culled (max_keyframes)");
    RAYSLAM_CHECK(rgb.size() == 3 * std::size_t(cfg_.width) * std::size_t(cfg_.height),
                  "set_keyframe_colour: " << rgb.size() << " values for " << cfg_.width << "x" << cfg_.height << "x3");
    std::lock_guard<std::mutex> lk(kfs_[std::size_t(k)]->map_mutex);
    kfs_[std::size_t(k)]->rgb = std::move(rgb);
  }

  /// Marginal covariances of keyframe poses (7×7, [τ, ω, σ], left perturbation of T_WC) from the backend's H at the
  /// current poses; pinned keyframes get zero.
  std::vector<Eigen::Matrix<double, 7, 7>> keyframe_covariances(const std::vector<int>& which) {
    wait_backend();
    std::lock_guard<std::mutex> l(state_m_);
    std::vector<solve::DenseKeyframe> views;
    for (const auto& k : kfs_) views.push_back(k ? k->view() : culled_view());
    std::vector<const solve::DenseEdge*> edges;
    for (const auto& e : edges_)
      if (!e.idx.empty()) edges.push_back(&e);
    return solve::dense_marginal_covariances(policy_, cfg_.backend, model_, loss_, views, edges, T_WC_, which);
  }

  SystemState state() const {
    SystemState s;
    {
      std::lock_guard<std::mutex> l(state_m_);
      s.mode = mode_;
      s.frames = int(records_.size());
      s.lost_frames = lost_;
      s.reloc_count = reloc_count_;
      s.keyframes = keyframe_infos();
      s.culled_keyframes = culled_;
      s.live_keyframes = int(kfs_.size()) - culled_;
      s.edges = edge_info_;
      for (const auto& e : edge_info_) s.loop_edges += e.kind == EdgeKind::loop;
      {
        std::lock_guard<std::mutex> lt(time_m_);
        s.timings = timings_;
      }
      s.timings.backend_s = backend_s_;
      s.timings.backend_runs = backend_runs_;
    }
    std::lock_guard<std::mutex> q(queue_m_);
    s.backend_pending = int(queue_.size()) + (busy_ ? 1 : 0);
    return s;
  }

 private:
  using clock = std::chrono::steady_clock;
  static double since(clock::time_point t0) { return std::chrono::duration<double>(clock::now() - t0).count(); }

  ImagePrediction predict_mono(int f) {
    const auto t0 = clock::now();
    ImagePrediction p = pred_.mono(f);
    add_predict_time(since(t0));
    p.check(cfg_.width, cfg_.height, "mono prediction of frame " + std::to_string(f));
    return p;
  }
  PairPrediction predict_pair(int i, int j) {
    const auto t0 = clock::now();
    PairPrediction p = pred_.pair(i, j);
    add_predict_time(since(t0));
    const std::string what = "pair prediction (" + std::to_string(i) + ", " + std::to_string(j) + ")";
    p.ii.check(cfg_.width, cfg_.height, what + ", image " + std::to_string(i));
    p.ji.check(cfg_.width, cfg_.height, what + ", image " + std::to_string(j));
    return p;
  }
  void add_predict_time(double s) {
    std::lock_guard<std::mutex> l(time_m_);
    timings_.predict_s += s;
  }

  /// Under state_m_.
  std::vector<KeyframeInfo> keyframe_infos() const {
    std::vector<KeyframeInfo> v;
    for (std::size_t k = 0; k < kfs_.size(); ++k)
      v.push_back({kf_frame_[k], kf_timestamp_[k], T_WC_[k], kfs_[k] == nullptr});
    return v;
  }
  /// The backend's stand-in for a culled keyframe: 1×1, zero confidence (it has no edges and is always fixed).
  solve::DenseKeyframe culled_view() const {
    return {PointmapView<const float>(culled_X_, 1, 1), ImageView<const float, 1>(culled_C_, 1, 1)};
  }

  graph::FeatureSet features_of(int frame, const ImagePrediction& p) const {
    return cfg_.features ? cfg_.features(frame, p) : descriptor_features(p, cfg_.feature_stride, cfg_.max_features);
  }

  std::shared_ptr<Keyframe> make_keyframe(int frame, double ts, const ImagePrediction& p) const {
    auto k = std::make_shared<Keyframe>();
    k->frame = frame;
    k->timestamp = ts;
    k->median_depth = median_point_distance(p);
    track::fuse(exec::seq, cfg_.fusion, k->map, p.points(), p.conf());
    k->refresh_conf();
    return k;
  }

  FrameResult initialize(int frame, double ts) {
    const ImagePrediction mono = predict_mono(frame);
    const auto t0 = clock::now();
    auto kf = make_keyframe(frame, ts, mono);
    const graph::FeatureSet feats = features_of(frame, mono);
    {
      std::lock_guard<std::mutex> l(state_m_);
      push_keyframe(std::move(kf), lie::Sim3d(), -1);
      retrieval_.insert(0, feats);
      records_.push_back({frame, ts, 0, lie::Sim3d(), {}});
      cur_ = 0;
    }
    T_kf_last_ = lie::Sim3d();
    mode_ = Mode::tracking;
    timings_.frontend_s += since(t0);
    FrameResult r;
    r.outcome = FrameOutcome::initialized;
    r.keyframe = 0;
    return r;
  }

  /// Matches the keyframe's pixels into the frame and tracks T_kf_f; fills idx/valid/q/p_sub.
  track::TrackResult track_against(const ImagePrediction& Xff, const ImagePrediction& Xkf, const Keyframe& kf,
                                   const std::vector<float>& kf_conf, const lie::Sim3d& T0,
                                   const std::vector<std::int32_t>* init) {
    const int N = Xff.size();
    idx_.resize(std::size_t(N));
    valid_.resize(std::size_t(N));
    q_.resize(std::size_t(N));
    psub_.resize(2 * std::size_t(N));
    match::match_into(policy_, cfg_.matching, Xff.points(), Xkf.points(), Xff.desc(), Xkf.desc(),
                      init && init->size() == std::size_t(N) ? init->data() : nullptr, idx_.data(), valid_.data(),
                      psub_.data(), mws_);
    for (int n = 0; n < N; ++n)
      q_[std::size_t(n)] = std::sqrt(Xff.Q[std::size_t(idx_[std::size_t(n)])] * Xkf.Q[std::size_t(n)]);
    track::TrackInput in;
    in.X_frame = Xff.points();
    in.C_frame = Xff.conf();
    in.X_kf = PointmapView<const float>(kf.map.X.data(), kf.map.width, kf.map.height);
    in.C_kf = ImageView<const float, 1>(kf_conf.data(), kf.map.width, kf.map.height);
    in.idx = idx_.data();
    in.valid = valid_.data();
    in.q = q_.data();
    in.p_sub = cfg_.subpixel ? psub_.data() : nullptr;
    return track::track(policy_, cfg_.tracking, model_, loss_, in, T0, &tws_);
  }

  /// Fuses the keyframe's new prediction Xkf (in the frame's coordinates), moved into the keyframe's frame by T_kf.
  void fuse_into(Keyframe& kf, const ImagePrediction& Xkf, const lie::Sim3d& T_kf) {
    const int N = Xkf.size();
    fuse_buf_.resize(3 * std::size_t(N));
    for (int n = 0; n < N; ++n) {
      const Eigen::Vector3d x = T_kf.act(point_at(Xkf.points(), n).cast<double>());
      for (int c = 0; c < 3; ++c) fuse_buf_[3 * std::size_t(n) + std::size_t(c)] = float(x[c]);
    }
    std::lock_guard<std::mutex> lk(kf.map_mutex);
    track::fuse(exec::seq, cfg_.fusion, kf.map, PointmapView<const float>(fuse_buf_.data(), Xkf.width, Xkf.height),
                Xkf.conf());
    kf.refresh_conf();
  }

  /// Keyframe reuse (SystemConfig::reuse_keyframes): tracks the frame against the best retrieved older keyframes
  /// from the pose the current estimate predicts; on a good track switches to that keyframe and fills r. `Xff` is
  /// the frame's own prediction, T_WF the frame's current world pose.
  bool try_reuse_keyframe(int frame, double ts, const ImagePrediction& Xff, const lie::Sim3d& T_WF, FrameResult& r,
                          double& front) {
    auto t0 = clock::now();
    const graph::FeatureSet feats = features_of(frame, Xff);
    std::vector<graph::RetrievalCandidate> cands;
    {
      std::lock_guard<std::mutex> l(state_m_);
      cands = retrieval_.query(feats, cfg_.retrieval_k + 1, cfg_.retrieval_min_score);
    }
    front += since(t0);
    int tried = 0;
    for (const auto& c : cands) {
      if (c.id == cur_ || tried >= cfg_.reuse_candidates) continue;
      const std::shared_ptr<Keyframe> held = kf_ptr(c.id);
      if (!held) continue;  // culled since the query (asynchronous backend)
      ++tried;
      Keyframe& ckf = *held;
      lie::Sim3d T0;
      {
        std::lock_guard<std::mutex> l(state_m_);
        T0 = T_WC_[std::size_t(c.id)].inverse() * T_WF;
      }
      const PairPrediction p = predict_pair(frame, ckf.frame);
      t0 = clock::now();
      std::vector<float> conf;
      {
        std::lock_guard<std::mutex> lk(ckf.map_mutex);
        conf = ckf.conf_avg;
      }
      const track::TrackResult tr = track_against(p.ii, p.ji, ckf, conf, T0, nullptr);
      // A good track: converged (a reuse that ran out of iterations would fuse a wrong pose into an old keyframe's
      // map for good) and covering the view.
      if (tr.status == Status::ok && tr.iterations < cfg_.tracking.max_iters &&
          !tr.needs_new_keyframe(cfg_.keyframe_threshold)) {
        {
          // Asynchronous backend: a keyframe culled meanwhile, or one a running optimisation reads in place (the
          // front end would fuse into it under the solver), is not switched to.
          std::lock_guard<std::mutex> l(state_m_);
          if (!kfs_[std::size_t(c.id)] || read_in_place(c.id)) {
            front += since(t0);
            continue;
          }
          cur_ = c.id;
          records_.push_back({frame, ts, cur_, tr.T_kf, {}});
          r.T_WC = T_WC_[std::size_t(cur_)] * tr.T_kf;
        }
        fuse_into(ckf, p.ji, tr.T_kf);
        T_kf_last_ = tr.T_kf;
        prev_idx_ = idx_;
        r.tracking = tr;
        r.outcome = FrameOutcome::reused_keyframe;
        r.keyframe = cur_;
        front += since(t0);
        return true;
      }
      front += since(t0);
    }
    return false;
  }

  FrameResult track_frame(int frame, double ts) {
    const std::shared_ptr<Keyframe> held = kf_ptr(cur_);  // the current keyframe is never culled
    Keyframe& kf = *held;
    const PairPrediction p = predict_pair(frame, kf.frame);
    auto t0 = clock::now();
    FrameResult r;
    r.tracking = track_against(p.ii, p.ji, kf, kf.conf_avg, T_kf_last_, &prev_idx_);
    const auto& tr = r.tracking;
    if (tr.status != Status::ok || tr.match_frac < cfg_.tracking.min_match_frac) {
      mode_ = Mode::relocalizing;
      prev_idx_.clear();
      {
        std::lock_guard<std::mutex> l(state_m_);
        records_.push_back({frame, ts, -1, lie::Sim3d(), {}});
        ++lost_;
      }
      timings_.frontend_s += since(t0);
      r.outcome = FrameOutcome::lost;
      return r;
    }
    T_kf_last_ = tr.T_kf;
    fuse_into(kf, p.ji, tr.T_kf);
    prev_idx_ = idx_;
    r.outcome = FrameOutcome::tracked;
    r.keyframe = cur_;
    if (tr.needs_new_keyframe(cfg_.keyframe_threshold)) {
      if (cfg_.reuse_keyframes) {
        lie::Sim3d T_WF;
        {
          std::lock_guard<std::mutex> l(state_m_);
          T_WF = T_WC_[std::size_t(cur_)] * tr.T_kf;
        }
        double front = since(t0);
        const track::TrackResult kept = r.tracking;
        if (try_reuse_keyframe(frame, ts, p.ii, T_WF, r, front)) {
          timings_.frontend_s += front;
          return r;
        }
        r.tracking = kept;
        // Keep counting from here, with the front-end time the failed attempt already used (excluding its predictor
        // calls) carried over.
        t0 = clock::now() - std::chrono::duration_cast<clock::duration>(std::chrono::duration<double>(front));
      }
      auto nk = make_keyframe(frame, ts, p.ii);
      const graph::FeatureSet feats = features_of(frame, p.ii);
      int k;
      const int prev = cur_;
      {
        std::lock_guard<std::mutex> l(state_m_);
        const lie::Sim3d T = T_WC_[std::size_t(cur_)] * tr.T_kf;
        k = push_keyframe(std::move(nk), T, cur_);
        records_.push_back({frame, ts, k, lie::Sim3d(), {}});
        r.T_WC = T;
        cur_ = k;
      }
      T_kf_last_ = lie::Sim3d();
      prev_idx_.clear();
      r.outcome = FrameOutcome::new_keyframe;
      r.keyframe = k;
      timings_.frontend_s += since(t0);
      schedule({k, prev, feats, false});
      return r;
    }
    {
      std::lock_guard<std::mutex> l(state_m_);
      records_.push_back({frame, ts, cur_, tr.T_kf, {}});
      r.T_WC = T_WC_[std::size_t(cur_)] * tr.T_kf;
    }
    timings_.frontend_s += since(t0);
    return r;
  }

  FrameResult relocalize(int frame, double ts) {
    FrameResult r;
    const ImagePrediction mono = predict_mono(frame);
    auto t0 = clock::now();
    const graph::FeatureSet feats = features_of(frame, mono);
    std::vector<graph::RetrievalCandidate> cands;
    {
      std::lock_guard<std::mutex> l(state_m_);
      cands = retrieval_.query(feats, cfg_.retrieval_k, cfg_.retrieval_min_score);
    }
    double front = since(t0);
    std::vector<DirectedEdge> accepted;
    std::vector<int> accepted_cands;
    bool ok = !cands.empty();
    auto nk = make_keyframe(frame, ts, mono);
    int n_new;
    {
      std::lock_guard<std::mutex> l(state_m_);
      n_new = int(kfs_.size());
    }
    track::TrackResult best_track;
    best_track.status = Status::too_few_matches;
    for (std::size_t c = 0; c < cands.size() && ok; ++c) {
      const int ck = cands[c].id;
      const std::shared_ptr<Keyframe> held = kf_ptr(ck);
      if (!held) continue;  // culled since the query (asynchronous backend)
      Keyframe& ckf = *held;
      const PairPrediction p1 = predict_pair(ckf.frame, frame);  // edge (ck ← new)
      const PairPrediction p2 = predict_pair(frame, ckf.frame);  // edge (new ← ck)
      t0 = clock::now();
      DirectedEdge a = match_pair(policy_, cfg_, p1, ck, n_new, mws_);
      DirectedEdge b = match_pair(policy_, cfg_, p2, n_new, ck, mws_);
      const bool pass = std::min(a.frac, b.frac) >= cfg_.reloc_min_match_frac;
      if (pass) {
        if (accepted_cands.empty() && cfg_.reloc_track_pose) {
          std::vector<float> conf;
          {
            std::lock_guard<std::mutex> lk(ckf.map_mutex);
            conf = ckf.conf_avg;
            best_track = track_against(p2.ii, p2.ji, ckf, conf, lie::Sim3d(), nullptr);
          }
        }
        accepted.push_back(std::move(a));
        accepted.push_back(std::move(b));
        accepted_cands.push_back(ck);
      } else if (cfg_.reloc_strict) {
        ok = false;
      }
      front += since(t0);
    }
    ok = ok && !accepted_cands.empty();
    t0 = clock::now();
    {
      std::lock_guard<std::mutex> l(state_m_);
      // Asynchronous backend: the first candidate (the pose source) must still be held; culled others lose their edges.
      ok = ok && kfs_[std::size_t(accepted_cands.front())] != nullptr;
      if (!ok) {
        records_.push_back({frame, ts, -1, lie::Sim3d(), {}});
        ++lost_;
        timings_.frontend_s += front;
        r.outcome = FrameOutcome::lost;
        return r;
      }
      const int c0 = accepted_cands.front();
      lie::Sim3d T = T_WC_[std::size_t(c0)];
      if (best_track.status == Status::ok) T = T * best_track.T_kf;
      RAYSLAM_CHECK(push_keyframe(std::move(nk), T, -1) == n_new, "System: keyframes were added behind the front end");
      retrieval_.insert(n_new, feats);
      for (std::size_t c = 0; c < accepted_cands.size(); ++c) {
        if (!kfs_[std::size_t(accepted_cands[c])]) continue;
        edge_info_.push_back({accepted_cands[c], n_new, EdgeKind::reloc, accepted[2 * c].frac, accepted[2 * c + 1].frac});
        edges_.push_back(std::move(accepted[2 * c].edge));
        edges_.push_back(std::move(accepted[2 * c + 1].edge));
      }
      records_.push_back({frame, ts, n_new, lie::Sim3d(), {}});
      ++reloc_count_;
      r.T_WC = T;
      cur_ = n_new;
    }
    T_kf_last_ = lie::Sim3d();
    prev_idx_.clear();
    mode_ = Mode::tracking;
    timings_.frontend_s += front + since(t0);
    r.outcome = FrameOutcome::relocalized;
    r.keyframe = n_new;
    r.tracking = best_track;
    schedule({n_new, -1, {}, true});
    return r;
  }

  // ---- backend -------------------------------------------------------------------------------------------------

  struct Task {
    int kf;                    ///< the new keyframe
    int consecutive;           ///< the keyframe it was created from (−1: relocalised, edges exist already)
    graph::FeatureSet features;
    bool optimize_only;
  };

  void schedule(Task t) {
    if (!cfg_.asynchronous) {
      run_task(t);
      return;
    }
    {
      std::lock_guard<std::mutex> l(queue_m_);
      queue_.push_back(std::move(t));
    }
    queue_cv_.notify_one();
  }

  void backend_loop() {
    for (;;) {
      Task t;
      {
        std::unique_lock<std::mutex> l(queue_m_);
        queue_cv_.wait(l, [&] { return stop_ || !queue_.empty(); });
        if (queue_.empty()) return;  // stop requested and drained
        t = std::move(queue_.front());
        queue_.pop_front();
        busy_ = true;
      }
      try {
        run_task(t);
      } catch (...) {
        std::lock_guard<std::mutex> l(queue_m_);
        if (!backend_error_) backend_error_ = std::current_exception();
      }
      {
        std::lock_guard<std::mutex> l(queue_m_);
        busy_ = false;
      }
      idle_cv_.notify_all();
    }
  }

  void rethrow_backend_error() {
    std::exception_ptr e;
    {
      std::lock_guard<std::mutex> l(queue_m_);
      std::swap(e, backend_error_);
    }
    if (e) std::rethrow_exception(e);
  }

  /// The keyframe, held for the caller (nullptr when culled): culling never frees a map that is in use.
  std::shared_ptr<Keyframe> kf_ptr(int k) const {
    std::lock_guard<std::mutex> l(state_m_);
    return kfs_[std::size_t(k)];
  }

  /// Appends a keyframe with its world pose and parent (−1: none); returns its id. Under state_m_.
  int push_keyframe(std::shared_ptr<Keyframe> kf, const lie::Sim3d& T, int parent) {
    kf_frame_.push_back(kf->frame);
    kf_timestamp_.push_back(kf->timestamp);
    kf_depth_.push_back(kf->median_depth);
    kfs_.push_back(std::move(kf));
    T_WC_.push_back(T);
    parent_.push_back(parent);
    return int(kfs_.size()) - 1;
  }

  /// Edges for a new keyframe (consecutive + retrieval candidates), then the global optimisation.
  void run_task(const Task& t) {
    double pred_before;
    {
      std::lock_guard<std::mutex> l(time_m_);
      pred_before = timings_.predict_s;
    }
    const auto t0 = clock::now();
    if (!t.optimize_only) add_keyframe_edges(t);
    optimize();
    {
      std::lock_guard<std::mutex> l(state_m_);
      cull_keyframes(t.kf);
    }
    double pred_after;
    {
      std::lock_guard<std::mutex> l(time_m_);
      pred_after = timings_.predict_s;
    }
    std::lock_guard<std::mutex> l(state_m_);
    backend_s_ += since(t0) - (pred_after - pred_before);
    ++backend_runs_;
  }

  void add_keyframe_edges(const Task& t) {
    std::vector<graph::RetrievalCandidate> cands;
    {
      std::lock_guard<std::mutex> l(state_m_);
      cands = retrieval_.query(t.features, cfg_.retrieval_k, cfg_.retrieval_min_score);
      retrieval_.insert(t.kf, t.features);
    }
    std::vector<std::pair<int, EdgeKind>> partners{{t.consecutive, EdgeKind::consecutive}};
    for (const auto& c : cands)
      if (c.id != t.kf && c.id != t.consecutive) partners.push_back({c.id, EdgeKind::loop});
    const std::shared_ptr<Keyframe> nk = kf_ptr(t.kf);
    for (const auto& pk : partners) {
      const std::shared_ptr<Keyframe> ok = kf_ptr(pk.first);
      if (!ok) continue;  // culled
      const PairPrediction p1 = predict_pair(ok->frame, nk->frame);  // (partner ← new)
      const PairPrediction p2 = predict_pair(nk->frame, ok->frame);  // (new ← partner)
      DirectedEdge a = match_pair(policy_, cfg_, p1, pk.first, t.kf, backend_mws_);
      DirectedEdge b = match_pair(policy_, cfg_, p2, t.kf, pk.first, backend_mws_);
      const bool keep = pk.second == EdgeKind::consecutive || std::min(a.frac, b.frac) >= cfg_.edge_min_match_frac;
      if (!keep) continue;
      std::lock_guard<std::mutex> l(state_m_);
      if (!kfs_[std::size_t(pk.first)]) continue;  // culled while this edge was built
      edge_info_.push_back({pk.first, t.kf, pk.second, a.frac, b.frac});
      edges_.push_back(std::move(a.edge));
      edges_.push_back(std::move(b.edge));
    }
  }

  void optimize() {
    // Snapshot: frozen keyframes are read in place; the front end's current one is copied under its lock.
    std::vector<std::shared_ptr<Keyframe>> kfs;  // held: culling frees nothing this run reads
    std::vector<lie::Sim3d> T;
    std::vector<const solve::DenseEdge*> edge_ptrs;
    int current;
    {
      std::lock_guard<std::mutex> l(state_m_);
      kfs = kfs_;
      T = T_WC_;
      for (const auto& e : edges_)
        if (!e.idx.empty()) edge_ptrs.push_back(&e);  // released edges (outside the window for good) are skipped
      current = cur_;
      // Read in place from here on: the front end will not switch to (and fuse into) these until the run ends.
      in_place_.assign(kfs_.size(), 1);
      if (current >= 0) in_place_[std::size_t(current)] = 0;
    }
    struct ClearInPlace {
      System& s;
      ~ClearInPlace() {
        std::lock_guard<std::mutex> l(s.state_m_);
        s.in_place_.clear();
      }
    } clear_in_place{*this};
    if (kfs.size() < 2 || edge_ptrs.empty()) return;
    std::vector<solve::DenseKeyframe> views(kfs.size());
    Keyframe copy;
    for (std::size_t k = 0; k < kfs.size(); ++k) {
      if (!kfs[k]) {
        views[k] = culled_view();
      } else if (int(k) == current) {
        std::lock_guard<std::mutex> lk(kfs[k]->map_mutex);
        copy.map = kfs[k]->map;
        copy.conf_avg = kfs[k]->conf_avg;
        views[k] = copy.view();
      } else {
        views[k] = kfs[k]->view();
      }
    }
    // edges_ may grow (relocalisation) while this runs: it is a deque, so the snapshot's elements stay in place.
    const std::vector<lie::Sim3d> T_before = T;
    const auto res = solve::optimize_dense(policy_, cfg_.backend, model_, loss_, views, edge_ptrs, T);
    std::lock_guard<std::mutex> l(state_m_);
    last_backend_ = res;
    release_inactive_edges(int(T.size()));
    const std::size_t n = T.size();
    for (std::size_t k = 0; k < n; ++k) T_WC_[k] = T[k];
    // Keyframes created while this ran were placed from their parent's old pose: carry the correction over.
    for (std::size_t k = n; k < T_WC_.size(); ++k) {
      const int p = parent_[k];
      if (p >= 0 && std::size_t(p) < n) T_WC_[k] = T[std::size_t(p)] * T_before[std::size_t(p)].inverse() * T_WC_[k];
    }
  }

  /// Under state_m_: whether a running optimisation reads keyframe k's map in place.
  bool read_in_place(int k) const { return std::size_t(k) < in_place_.size() && in_place_[std::size_t(k)]; }

  /// SystemConfig::max_keyframes: culls the most redundant keyframes until the cap holds. Candidates: held, older
  /// than the backend window, below `below` (keyframes from `below` on may still have their backend run queued),
  /// not pinned, not the front end's current one, and not the last anchor of a group of window keyframes
  /// (keeps_window_anchored: culling never makes the backend singular). When every candidate is such an anchor the
  /// cap waits for a later run. Under state_m_.
  void cull_keyframes(int below) {
    if (cfg_.max_keyframes <= 0) return;
    const int n = int(kfs_.size());
    while (n - culled_ > cfg_.max_keyframes) {
      std::vector<bool> live(static_cast<std::size_t>(n), false), cullable(live), fixed(live);
      for (int k = 0; k < n; ++k) {
        live[std::size_t(k)] = kfs_[std::size_t(k)] != nullptr;
        const bool pinned = std::find(cfg_.backend.pinned.begin(), cfg_.backend.pinned.end(), k) != cfg_.backend.pinned.end();
        fixed[std::size_t(k)] = pinned || k < n - cfg_.backend.window;
        cullable[std::size_t(k)] = live[std::size_t(k)] && fixed[std::size_t(k)] && !pinned && k < below && k != cur_;
      }
      std::vector<std::pair<int, int>> active;
      for (const auto& e : edges_)
        if (!e.idx.empty()) active.emplace_back(e.i, e.j);
      for (const auto& e : active) cullable[std::size_t(e.first)] = cullable[std::size_t(e.second)] = false;
      int victim = -1;
      for (const CullChoice& c : rank_redundant_keyframes(T_WC_, kf_depth_, live, cullable))
        if (keeps_window_anchored(active, fixed, c.keyframe)) {
          victim = c.keyframe;
          break;
        }
      if (victim < 0) return;
      retrieval_.erase(victim);
      kfs_[std::size_t(victim)].reset();  // freed here, or when the last holder lets go
      for (auto& e : edges_)
        if (e.i == victim || e.j == victim) release(e);
      ++culled_;
    }
  }

  static void release(solve::DenseEdge& e) {
    std::vector<std::int32_t>().swap(e.idx);
    std::vector<std::uint8_t>().swap(e.valid);
    std::vector<float>().swap(e.q);
    std::vector<float>().swap(e.p_sub);
  }

  /// Windowed backend: an edge whose two keyframes are both older than the window can never be optimised again
  /// (the window only moves forward), so its per-pixel arrays are freed; memory then grows with keyframes by their
  /// canonical maps and features only. The edge's EdgeInfo stays. Called under state_m_.
  void release_inactive_edges(int n) {
    if (cfg_.backend.window <= 0) return;
    const int oldest_free = n - cfg_.backend.window;
    for (auto& e : edges_) {
      if (e.idx.empty() || e.i >= oldest_free || e.j >= oldest_free) continue;
      release(e);
      ++released_edges_;
    }
  }

  Predictor& pred_;
  SystemConfig cfg_;
  Model model_;
  Policy policy_;
  Loss loss_;

  // Front end (its thread only; cur_ is also read by the backend, so it is written under state_m_).
  Mode mode_ = Mode::initializing;
  int cur_ = -1;
  lie::Sim3d T_kf_last_;
  std::vector<std::int32_t> prev_idx_, idx_;
  std::vector<std::uint8_t> valid_;
  std::vector<float> q_, psub_, fuse_buf_;
  match::MatchWorkspace mws_;
  track::TrackWorkspace tws_;
  Timings timings_;

  // Shared state (state_m_).
  mutable std::mutex state_m_;
  std::vector<std::shared_ptr<Keyframe>> kfs_;  ///< nullptr: culled
  std::vector<lie::Sim3d> T_WC_;
  std::vector<int> parent_, kf_frame_;
  std::vector<double> kf_timestamp_, kf_depth_;
  std::vector<char> in_place_;  ///< during an optimisation: keyframes it reads in place
  int culled_ = 0;
  float culled_X_[3] = {0, 0, 1}, culled_C_[1] = {0};
  std::deque<solve::DenseEdge> edges_;  ///< directed
  std::vector<EdgeInfo> edge_info_;
  std::vector<FramePose> records_;
  graph::AsmkRetrieval retrieval_;
  int lost_ = 0, reloc_count_ = 0, released_edges_ = 0;
  double backend_s_ = 0;
  int backend_runs_ = 0;
  solve::DenseBackendResult last_backend_;
  mutable std::mutex time_m_;

  // Backend thread.
  match::MatchWorkspace backend_mws_;
  std::thread worker_;
  mutable std::mutex queue_m_;
  std::condition_variable queue_cv_, idle_cv_;
  std::deque<Task> queue_;
  bool busy_ = false, stop_ = false;
  std::exception_ptr backend_error_;
};

}  // namespace slam
}  // namespace rayslam
