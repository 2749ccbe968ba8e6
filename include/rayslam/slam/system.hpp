#pragma once
/// \file system.hpp
/// The SLAM system (reference §3, §5, §6): per frame predict with the current keyframe, match, track, fuse, test for
/// a keyframe; on a new keyframe add the consecutive edge and the retrieval candidates' edges, then run the dense
/// backend over all keyframes. Tracking loss → relocalisation against retrieved keyframes with the stricter edge
/// threshold, then tracking resumes from the relocalised keyframe.
///
/// System<Predictor, Model, Policy, Loss>:
///  * Predictor (the network, the caller's): `ImagePrediction mono(int frame)` (the image decoded against itself, in
///    its own frame) and `PairPrediction pair(int i, int j)` (frames i and j, both in frame i); under exec::Cuda,
///    pair() may return cuda::DevicePairPrediction instead (the network's outputs in device memory, read in place:
///    rayslam/cuda/prediction.cuh). Every prediction is cfg.width × cfg.height and is checked
///    (ImagePrediction::check, check_prediction) before use;
///  * Model: a residual model of residual/models.hpp (its camera model inside: RayDistance = generic central rays,
///    PixelLogDepth = calibrated pinhole); Policy: exec::Seq, exec::Par or a device policy (exec::Cuda,
///    cuda_host::Policy); Loss: a robust loss (Huber 1.345).
///
/// Every frame's pose is kept relative to its keyframe (T_WC = T_WC_kf · T_kf_f), so backend corrections carry over
/// to all frames. Lost frames have no pose. By default keyframes carry no cap; memory grows with keyframes (their
/// canonical map, ≈ 16 bytes per pixel) and edges (≈ 17 bytes per pixel per direction); cfg.backend.window bounds
/// the backend cost, and cfg.max_keyframes (with the window) bounds the memory by culling redundant keyframes.
/// Keyframe ids stay stable under culling: a culled keyframe keeps its slot and pose, without its map.
#include <chrono>
#include <memory>
#include <mutex>
#include <type_traits>
#include <utility>
#include <vector>

#include "rayslam/exec/policy.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/slam/config.hpp"
#include "rayslam/slam/dense_map.hpp"
#include "rayslam/slam/keyframe.hpp"
#include "rayslam/slam/keyframe_graph.hpp"
#include "rayslam/slam/front_end.hpp"
#include "rayslam/slam/task_worker.hpp"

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

template <class Predictor, class Model, class Policy = exec::Seq, class Loss = robust::Huber<double>>
class System {
  static_assert(is_predictor<Predictor>::value,
                "slam::System: Predictor needs mono(frame) -> ImagePrediction and pair(i, j) -> {ii, ji} "
                "(slam/prediction.hpp)");
  static_assert(residual::is_dense_model<Model>::value,
                "slam::System: Model must be a dense residual model (residual/models.hpp)");
  static_assert(robust::is_loss<Loss>::value, "slam::System: Loss must be a robust loss (robust/loss.hpp)");

 public:
  System(Predictor& predictor, SystemConfig cfg = {}, Model model = {}, Policy policy = {}, Loss loss = {})
      : pred_(predictor), cfg_(std::move(cfg)), model_(model), policy_(policy), loss_(loss),
        fe_(front_end_for<Policy>::make(policy_)), g_(cfg_.retrieval) {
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
    if (cfg_.asynchronous) worker_ = std::make_unique<TaskWorker<Task>>([this](const Task& t) { run_task(t); });
  }
  System(const System&) = delete;
  System& operator=(const System&) = delete;

  /// Processes the caller's frame `frame` (an id the predictor understands) taken at `timestamp`.
  FrameResult process(int frame, double timestamp) {
    if (worker_) worker_->rethrow();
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
    if (worker_) worker_->wait_idle();
  }

  Mode mode() const { return mode_; }
  const SystemConfig& config() const { return cfg_; }
  /// Keyframes ever made (ids 0 … n−1), culled ones included.
  int num_keyframes() const {
    std::lock_guard<std::mutex> l(state_m_);
    return g_.size();
  }
  /// Keyframes held now (num_keyframes() less the culled ones).
  int num_live_keyframes() const {
    std::lock_guard<std::mutex> l(state_m_);
    return g_.live();
  }

  std::vector<KeyframeInfo> keyframes() const {
    std::lock_guard<std::mutex> l(state_m_);
    return g_.infos();
  }

  /// Every processed frame, in order, with its current world pose (lost frames: keyframe = −1, identity pose).
  std::vector<FramePose> frame_poses() const {
    std::lock_guard<std::mutex> l(state_m_);
    std::vector<FramePose> v = records_;
    for (auto& f : v)
      if (f.keyframe >= 0) f.T_WC = g_.T_WC[std::size_t(f.keyframe)] * f.T_kf;
    return v;
  }

  /// Keyframe canonical pointmaps in the world frame, pixels with C/N > conf_threshold (default: the config's).
  DenseMap dense_map(float conf_threshold = -1.f) const {
    if (conf_threshold < 0) conf_threshold = cfg_.map_conf_threshold;
    std::lock_guard<std::mutex> l(state_m_);
    DenseMap m;
    for (std::size_t k = 0; k < g_.kfs.size(); ++k) {
      if (!g_.kfs[k]) continue;  // culled
      std::lock_guard<std::mutex> lk(g_.kfs[k]->map_mutex);
      g_.kfs[k]->sync_host();
      append_keyframe_points(m, int(k), g_.kfs[k]->map, g_.kfs[k]->conf_avg, g_.kfs[k]->rgb, g_.T_WC[k], conf_threshold);
    }
    return m;
  }

  /// Colour for keyframe k's map export: H·W·3 values in [0, 1] (e.g. the keyframe's image).
  void set_keyframe_colour(int k, std::vector<float> rgb) {
    std::lock_guard<std::mutex> l(state_m_);
    RAYSLAM_CHECK(k >= 0 && k < int(g_.kfs.size()), "set_keyframe_colour: keyframe " << k << " out of range");
    RAYSLAM_CHECK(g_.kfs[std::size_t(k)], "set_keyframe_colour: keyframe " << k << " was culled (max_keyframes)");
    RAYSLAM_CHECK(rgb.size() == 3 * std::size_t(cfg_.width) * std::size_t(cfg_.height),
                  "set_keyframe_colour: " << rgb.size() << " values for " << cfg_.width << "x" << cfg_.height << "x3");
    std::lock_guard<std::mutex> lk(g_.kfs[std::size_t(k)]->map_mutex);
    g_.kfs[std::size_t(k)]->rgb = std::move(rgb);
  }

  /// Marginal covariances of keyframe poses (7×7, [τ, ω, σ], left perturbation of T_WC) from the backend's H at the
  /// current poses; pinned keyframes get zero.
  std::vector<Eigen::Matrix<double, 7, 7>> keyframe_covariances(const std::vector<int>& which) {
    wait_backend();
    std::lock_guard<std::mutex> l(state_m_);
    std::vector<solve::DenseKeyframe> views;
    for (int k = 0; k < g_.size(); ++k) {
      if (const auto& kf = g_.kfs[std::size_t(k)]) kf->sync_host_locked();
      views.push_back(g_.view(k));
    }
    std::vector<const solve::DenseEdge*> edges;
    for (const auto& e : g_.edges)
      if (!e.idx.empty()) edges.push_back(&e);
    return solve::dense_marginal_covariances(policy_, cfg_.backend, model_, loss_, views, edges, g_.T_WC, which);
  }

  SystemState state() const {
    SystemState s;
    {
      std::lock_guard<std::mutex> l(state_m_);
      s.mode = mode_;
      s.frames = int(records_.size());
      s.lost_frames = lost_;
      s.reloc_count = reloc_count_;
      s.keyframes = g_.infos();
      s.culled_keyframes = g_.culled;
      s.live_keyframes = g_.live();
      s.edges = g_.edge_info;
      for (const auto& e : g_.edge_info) s.loop_edges += e.kind == EdgeKind::loop;
      {
        std::lock_guard<std::mutex> lt(time_m_);
        s.timings = timings_;
      }
      s.timings.backend_s = backend_s_;
      s.timings.backend_runs = backend_runs_;
    }
    s.backend_pending = worker_ ? worker_->pending() : 0;
    return s;
  }

 private:
  using clock = std::chrono::steady_clock;
  /// What the predictor's pair() returns (PairPrediction, or cuda::DevicePairPrediction), and one image of it.
  using Pair = decltype(std::declval<Predictor&>().pair(0, 0));
  using Image = std::decay_t<decltype(std::declval<const Pair&>().ii)>;
  static double since(clock::time_point t0) { return std::chrono::duration<double>(clock::now() - t0).count(); }

  ImagePrediction predict_mono(int f) {
    const auto t0 = clock::now();
    ImagePrediction p = pred_.mono(f);
    add_time(&Timings::predict_s, since(t0));
    const auto t1 = clock::now();
    p.check(cfg_.width, cfg_.height, "mono prediction of frame " + std::to_string(f));
    add_time(&Timings::check_s, since(t1));
    return p;
  }
  Pair predict_pair(int i, int j) {
    const auto t0 = clock::now();
    Pair p = pred_.pair(i, j);
    add_time(&Timings::predict_s, since(t0));
    const auto t1 = clock::now();
    const std::string what = "pair prediction (" + std::to_string(i) + ", " + std::to_string(j) + ")";
    check_prediction(p.ii, cfg_.width, cfg_.height, what + ", image " + std::to_string(i));
    check_prediction(p.ji, cfg_.width, cfg_.height, what + ", image " + std::to_string(j));
    add_time(&Timings::check_s, since(t1));
    return p;
  }
  void add_time(double Timings::*what, double s) {
    std::lock_guard<std::mutex> l(time_m_);
    timings_.*what += s;
  }

  retrieval::FeatureSet features_of(int frame, const ImagePrediction& p) const {
    return cfg_.features ? cfg_.features(frame, p) : descriptor_features(p, cfg_.feature_stride, cfg_.max_features);
  }

  std::shared_ptr<Keyframe> make_keyframe(int frame, double ts, const ImagePrediction& p) const {
    auto k = std::make_shared<Keyframe>();
    k->frame = frame;
    k->timestamp = ts;
    k->median_depth = median_point_distance(p);
    // A resident front end uploads the keyframe's map itself when it adopts it: a device round trip here buys nothing.
    if constexpr (front_end_for<Policy>::resident) track::fuse(exec::seq, cfg_.fusion, k->map, p.points(), p.conf());
    else track::fuse(policy_, cfg_.fusion, k->map, p.points(), p.conf());
    k->refresh_conf();
    return k;
  }

  FrameResult initialize(int frame, double ts) {
    const ImagePrediction mono = predict_mono(frame);
    const auto t0 = clock::now();
    auto kf = make_keyframe(frame, ts, mono);
    const retrieval::FeatureSet feats = features_of(frame, mono);
    {
      std::lock_guard<std::mutex> l(state_m_);
      g_.push(std::move(kf), lie::Sim3d(), -1);
      g_.retrieval.insert(0, feats);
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

  /// Matches the keyframe's pixels into the frame and tracks T_kf_f (front_end.hpp); use_init: from the matches
  /// of the previous frame, when kept.
  track::TrackResult track_against(const Image& Xff, const Image& Xkf, Keyframe& kf,
                                   const std::vector<float>& kf_conf, const lie::Sim3d& T0, bool use_init) {
    return fe_.track(cfg_, model_, loss_, Xff, Xkf, kf, kf_conf, T0, use_init);
  }

  /// Fuses the keyframe's new prediction Xkf (in the frame's coordinates), moved into the keyframe's frame by T_kf.
  void fuse_into(Keyframe& kf, const Image& Xkf, const lie::Sim3d& T_kf) { fe_.fuse(cfg_, kf, Xkf, T_kf); }

  /// Keyframe reuse (SystemConfig::reuse_keyframes): tracks the frame against the best retrieved older keyframes
  /// from the pose the current estimate predicts; on a good track switches to that keyframe and fills r. `Xff` is
  /// the frame's own prediction, T_WF the frame's current world pose.
  bool try_reuse_keyframe(int frame, double ts, const Image& Xff, const lie::Sim3d& T_WF, FrameResult& r,
                          double& front) {
    auto t0 = clock::now();
    const retrieval::FeatureSet feats = features_of(frame, host_of(Xff));
    std::vector<retrieval::RetrievalCandidate> cands;
    {
      std::lock_guard<std::mutex> l(state_m_);
      cands = g_.retrieval.query(feats, cfg_.retrieval_k + 1, cfg_.retrieval_min_score);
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
        T0 = g_.T_WC[std::size_t(c.id)].inverse() * T_WF;
      }
      const Pair p = predict_pair(frame, ckf.frame);
      t0 = clock::now();
      std::vector<float> conf;
      {
        // No sync_host() here: a resident front end adopts ckf's lent device map (syncing would copy it back only
        // to upload it again) and reads conf only when it uploads, when ckf's host copy is current.
        std::lock_guard<std::mutex> lk(ckf.map_mutex);
        conf = ckf.conf_avg;
      }
      const track::TrackResult tr = track_against(p.ii, p.ji, ckf, conf, T0, false);
      // A good track: converged (a reuse that ran out of iterations would fuse a wrong pose into an old keyframe's
      // map for good) and covering the view.
      if (tr.status == Status::ok && tr.iterations < cfg_.tracking.max_iters &&
          !tr.needs_new_keyframe(cfg_.keyframe_threshold)) {
        {
          // Asynchronous backend: a keyframe culled meanwhile, or one a running optimisation reads in place (the
          // front end would fuse into it under the solver), is not switched to.
          std::lock_guard<std::mutex> l(state_m_);
          if (!g_.kfs[std::size_t(c.id)] || g_.read_in_place(c.id)) {
            front += since(t0);
            continue;
          }
          cur_ = c.id;
          records_.push_back({frame, ts, cur_, tr.T_kf, {}});
          r.T_WC = g_.T_WC[std::size_t(cur_)] * tr.T_kf;
        }
        fuse_into(ckf, p.ji, tr.T_kf);
        T_kf_last_ = tr.T_kf;
        keep_matches_as_init();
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
    const Pair p = predict_pair(frame, kf.frame);
    auto t0 = clock::now();
    FrameResult r;
    r.tracking = track_against(p.ii, p.ji, kf, kf.conf_avg, T_kf_last_, true);
    const auto& tr = r.tracking;
    if (tr.status != Status::ok || tr.match_frac < cfg_.tracking.min_match_frac) {
      mode_ = Mode::relocalizing;
      drop_matches_init();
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
    keep_matches_as_init();
    r.outcome = FrameOutcome::tracked;
    r.keyframe = cur_;
    if (tr.needs_new_keyframe(cfg_.keyframe_threshold)) {
      if (cfg_.reuse_keyframes) {
        lie::Sim3d T_WF;
        {
          std::lock_guard<std::mutex> l(state_m_);
          T_WF = g_.T_WC[std::size_t(cur_)] * tr.T_kf;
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
      const ImagePrediction& ii = host_of(p.ii);  // a device prediction comes to the host once, here
      auto nk = make_keyframe(frame, ts, ii);
      const retrieval::FeatureSet feats = features_of(frame, ii);
      int k;
      const int prev = cur_;
      {
        std::lock_guard<std::mutex> l(state_m_);
        const lie::Sim3d T = g_.T_WC[std::size_t(cur_)] * tr.T_kf;
        k = g_.push(std::move(nk), T, cur_);
        records_.push_back({frame, ts, k, lie::Sim3d(), {}});
        r.T_WC = T;
        cur_ = k;
      }
      T_kf_last_ = lie::Sim3d();
      drop_matches_init();
      r.outcome = FrameOutcome::new_keyframe;
      r.keyframe = k;
      timings_.frontend_s += since(t0);
      schedule({k, prev, feats, false});
      return r;
    }
    {
      std::lock_guard<std::mutex> l(state_m_);
      records_.push_back({frame, ts, cur_, tr.T_kf, {}});
      r.T_WC = g_.T_WC[std::size_t(cur_)] * tr.T_kf;
    }
    timings_.frontend_s += since(t0);
    return r;
  }

  FrameResult relocalize(int frame, double ts) {
    FrameResult r;
    const ImagePrediction mono = predict_mono(frame);
    auto t0 = clock::now();
    const retrieval::FeatureSet feats = features_of(frame, mono);
    std::vector<retrieval::RetrievalCandidate> cands;
    {
      std::lock_guard<std::mutex> l(state_m_);
      cands = g_.retrieval.query(feats, cfg_.retrieval_k, cfg_.retrieval_min_score);
    }
    double front = since(t0);
    std::vector<DirectedEdge> accepted;
    std::vector<int> accepted_cands;
    bool ok = !cands.empty();
    auto nk = make_keyframe(frame, ts, mono);
    int n_new;
    {
      std::lock_guard<std::mutex> l(state_m_);
      n_new = int(g_.kfs.size());
    }
    track::TrackResult best_track;
    best_track.status = Status::too_few_matches;
    for (std::size_t c = 0; c < cands.size() && ok; ++c) {
      const int ck = cands[c].id;
      const std::shared_ptr<Keyframe> held = kf_ptr(ck);
      if (!held) continue;  // culled since the query (asynchronous backend)
      Keyframe& ckf = *held;
      const Pair p1 = predict_pair(ckf.frame, frame);  // edge (ck ← new)
      const Pair p2 = predict_pair(frame, ckf.frame);  // edge (new ← ck)
      t0 = clock::now();
      DirectedEdge a = match_pair(policy_, cfg_, p1, ck, n_new, mws_);
      DirectedEdge b = match_pair(policy_, cfg_, p2, n_new, ck, mws_);
      const bool pass = std::min(a.frac, b.frac) >= cfg_.reloc_min_match_frac;
      if (pass) {
        if (accepted_cands.empty() && cfg_.reloc_track_pose) {
          std::vector<float> conf;
          {
            std::lock_guard<std::mutex> lk(ckf.map_mutex);  // no sync_host(): as in try_reuse_keyframe
            conf = ckf.conf_avg;
          }
          best_track = track_against(p2.ii, p2.ji, ckf, conf, lie::Sim3d(), false);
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
      ok = ok && g_.kfs[std::size_t(accepted_cands.front())] != nullptr;
      if (!ok) {
        records_.push_back({frame, ts, -1, lie::Sim3d(), {}});
        ++lost_;
        timings_.frontend_s += front;
        r.outcome = FrameOutcome::lost;
        return r;
      }
      const int c0 = accepted_cands.front();
      lie::Sim3d T = g_.T_WC[std::size_t(c0)];
      if (best_track.status == Status::ok) T = T * best_track.T_kf;
      RAYSLAM_CHECK(g_.push(std::move(nk), T, -1) == n_new, "System: keyframes were added behind the front end");
      g_.retrieval.insert(n_new, feats);
      for (std::size_t c = 0; c < accepted_cands.size(); ++c) {
        if (!g_.kfs[std::size_t(accepted_cands[c])]) continue;
        g_.add_edge_pair({accepted_cands[c], n_new, EdgeKind::reloc, accepted[2 * c].frac, accepted[2 * c + 1].frac},
                         std::move(accepted[2 * c].edge), std::move(accepted[2 * c + 1].edge));
      }
      records_.push_back({frame, ts, n_new, lie::Sim3d(), {}});
      ++reloc_count_;
      r.T_WC = T;
      cur_ = n_new;
    }
    T_kf_last_ = lie::Sim3d();
    drop_matches_init();
    mode_ = Mode::tracking;
    timings_.frontend_s += front + since(t0);
    r.outcome = FrameOutcome::relocalized;
    r.keyframe = n_new;
    r.tracking = best_track;
    schedule({n_new, -1, {}, true});
    return r;
  }

  /// The last match starts the next frame's matcher / the next match starts from scratch.
  void keep_matches_as_init() { fe_.keep_matches_as_init(); }
  void drop_matches_init() { fe_.drop_matches_init(); }

  // ---- backend -------------------------------------------------------------------------------------------------

  struct Task {
    int kf;                    ///< the new keyframe
    int consecutive;           ///< the keyframe it was created from (−1: relocalised, edges exist already)
    retrieval::FeatureSet features;
    bool optimize_only;
  };

  void schedule(Task t) {
    if (worker_) worker_->push(std::move(t));
    else run_task(t);
  }

  /// The keyframe, held for the caller (nullptr when culled): culling never frees a map that is in use.
  std::shared_ptr<Keyframe> kf_ptr(int k) const {
    std::lock_guard<std::mutex> l(state_m_);
    return g_.kfs[std::size_t(k)];
  }

  /// Edges for a new keyframe (consecutive + retrieval candidates), then the global optimisation
  /// (system_backend.hpp, like the two below).
  void run_task(const Task& t);
  void add_keyframe_edges(const Task& t);
  /// Optimises every keyframe pose over the current edges (the dense backend), then carries the correction over to
  /// keyframes made meanwhile.
  void optimize();

  Predictor& pred_;
  SystemConfig cfg_;
  Model model_;
  Policy policy_;
  Loss loss_;
  typename front_end_for<Policy>::type fe_;  ///< match, track, fuse (the front end thread's)

  // Front end (its thread only; cur_ is also read by the backend, so it is written under state_m_).
  Mode mode_ = Mode::initializing;
  int cur_ = -1;
  lie::Sim3d T_kf_last_;
  match::MatchWorkspace mws_;  ///< relocalisation's edges
  Timings timings_;

  // Shared state (state_m_).
  mutable std::mutex state_m_;
  KeyframeGraph g_;  ///< keyframes, poses, edges, retrieval
  std::vector<FramePose> records_;
  int lost_ = 0, reloc_count_ = 0;
  double backend_s_ = 0;
  int backend_runs_ = 0;
  solve::DenseBackendResult last_backend_;
  mutable std::mutex time_m_;

  // Backend thread (asynchronous mode). The worker is the last member: destroyed first, it drains its queue and
  // joins while everything its tasks use still exists.
  match::MatchWorkspace backend_mws_;
  std::unique_ptr<TaskWorker<Task>> worker_;
};

}  // namespace slam
}  // namespace rayslam

#include "rayslam/slam/system_backend.hpp"
