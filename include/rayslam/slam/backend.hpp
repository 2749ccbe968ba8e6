#pragma once
/// \file backend.hpp
/// The System's backend (reference §5, §6), run per new keyframe on the caller's thread (synchronous) or on its
/// own worker thread (SystemConfig::asynchronous): the new keyframe's edges (the consecutive one and those to its
/// retrieval candidates, both directions matched together), the dense optimisation over every keyframe (or the
/// window) on a snapshot of the graph, the write-back, then culling (SystemConfig::max_keyframes). Its time goes to
/// Timings::backend_s, without the predictor's.
#include <memory>
#include <type_traits>
#include <utility>
#include <vector>

#include "rayslam/retrieval/retrieval.hpp"
#include "rayslam/slam/config.hpp"
#include "rayslam/slam/edges.hpp"
#include "rayslam/slam/keyframe.hpp"
#include "rayslam/slam/shared_keyframe_graph.hpp"
#include "rayslam/slam/scoped_timer.hpp"
#include "rayslam/slam/task_worker.hpp"
#include "rayslam/slam/timed_predictor.hpp"
#include "rayslam/solve/dense_backend.hpp"

namespace rayslam {
namespace slam {

/// One backend run: the new keyframe, the keyframe it was made from (−1: relocalised, its edges exist already) and
/// its retrieval features (inserted by the run).
struct BackendTask {
  int kf = -1;
  int consecutive = -1;
  retrieval::FeatureSet features;
  bool optimize_only = false;
};

template <class Predictor, class Model, class Policy, class Loss>
class Backend {
  using Pair = typename TimedPredictor<Predictor>::Pair;

 public:
  /// Everything it is given is the System's and outlives it.
  Backend(TimedPredictor<Predictor>& predictor, SharedKeyframeGraph& graph, TimingsLog& timings, const SystemConfig& cfg,
          const Model& model, const Policy& policy, const Loss& loss)
      : pred_(predictor), g_(graph), timings_(timings), cfg_(cfg), model_(model), policy_(policy), loss_(loss),
        edges_(policy, cfg) {
    if (cfg_.asynchronous) worker_ = std::make_unique<TaskWorker<BackendTask>>([this](const BackendTask& t) { run(t); });
  }
  Backend(const Backend&) = delete;
  Backend& operator=(const Backend&) = delete;

  /// Runs t now (synchronous) or queues it for the worker.
  void schedule(BackendTask t) {
    if (worker_) worker_->push(std::move(t));
    else run(t);
  }
  /// Asynchronous: blocks until every queued run is done, then rethrows a run's exception. Synchronous: no-op.
  void wait_idle() {
    if (worker_) worker_->wait_idle();
  }
  /// Asynchronous: rethrows the first exception a run threw since the last call.
  void rethrow() {
    if (worker_) worker_->rethrow();
  }
  /// Runs queued or running.
  int pending() const { return worker_ ? worker_->pending() : 0; }

  /// Marginal covariances of keyframe poses from the backend's H at the current poses (after the queued runs).
  std::vector<Eigen::Matrix<double, 7, 7>> covariances(const std::vector<int>& which) {
    wait_idle();
    return g_.with_backend_problem([&](const std::vector<solve::DenseKeyframe>& views,
                                       const std::vector<const solve::DenseEdge*>& edges,
                                       const std::vector<lie::Sim3d>& T) {
      return solve::dense_marginal_covariances(policy_, cfg_.backend, model_, loss_, views, edges, T, which);
    });
  }

 private:
  void run(const BackendTask& t) {
    {
      ScopedTimer timer(timings_, &Timings::backend_s);
      if (!t.optimize_only) add_keyframe_edges(t, timer);
      optimize();
      g_.cull(cfg_.max_keyframes, cfg_.backend, t.kf);
    }
    timings_.count(&Timings::backend_runs);
  }

  void add_keyframe_edges(const BackendTask& t, ScopedTimer& timer) {
    const auto cands = g_.query_then_insert(t.kf, t.features, cfg_.retrieval_k, cfg_.retrieval_min_score);
    std::vector<std::pair<int, EdgeKind>> partners{{t.consecutive, EdgeKind::consecutive}};
    for (const auto& c : cands)
      if (c.id != t.kf && c.id != t.consecutive) partners.push_back({c.id, EdgeKind::loop});
    const std::shared_ptr<Keyframe> nk = g_.keyframe(t.kf);
    // Device predictions are matched all together (one batched launch); host ones a partner at a time (a pair
    // prediction is 46 MB at 512×384).
    constexpr bool together = !std::is_same<Pair, PairPrediction>::value;
    std::vector<Pair> preds;  // reserved: the requests point into it
    preds.reserve(2 * partners.size());
    std::vector<EdgeRequest<Pair>> requests;
    auto build = [&] {
      for (EdgePair& e : edges_.build_edge_pairs(requests))
        if (e.accepted) g_.add_edge_pair(std::move(e));
      requests.clear();
      preds.clear();
    };
    for (const auto& [partner, kind] : partners) {
      const std::shared_ptr<Keyframe> pk = g_.keyframe(partner);
      if (!pk) continue;  // culled
      preds.push_back(pred_.pair(pk->frame, nk->frame, &timer));
      preds.push_back(pred_.pair(nk->frame, pk->frame, &timer));
      requests.push_back({partner, t.kf, kind, &preds[preds.size() - 2], &preds.back()});
      if (!together) build();
    }
    build();
  }

  /// Optimises every keyframe pose over the current edges on a snapshot, then writes the poses back.
  void optimize() {
    const SharedKeyframeGraph::Snapshot snap = g_.snapshot();
    if (snap.kfs.size() < 2 || snap.edges.empty()) return;
    // Frozen keyframes are read in place; the front end's current one is copied under its map lock.
    std::vector<solve::DenseKeyframe> views(snap.kfs.size());
    Keyframe copy;
    for (std::size_t k = 0; k < snap.kfs.size(); ++k) {
      const auto& kf = snap.kfs[k];
      if (!kf) {
        views[k] = g_.culled_view();
      } else if (int(k) == snap.current) {
        std::lock_guard<std::mutex> lk(kf->map_mutex);
        kf->sync_host();
        copy.map = kf->map;
        copy.conf_avg = kf->conf_avg;
        copy.uid = kf->uid;  // the same data: a device copy kept from the last run still serves
        copy.map_version = kf->map_version;
        views[k] = copy.view();
      } else {
        kf->sync_host_locked();  // a device front end's map comes back once, here
        views[k] = kf->view();
      }
    }
    std::vector<lie::Sim3d> T = snap.T_WC;
    const auto res = solve::optimize_dense(policy_, cfg_.backend, model_, loss_, views, snap.edges, T);
    g_.apply(snap.T_WC, T, res, cfg_.backend.window);
  }

  TimedPredictor<Predictor>& pred_;
  SharedKeyframeGraph& g_;
  TimingsLog& timings_;
  const SystemConfig& cfg_;
  const Model& model_;
  const Policy& policy_;
  const Loss& loss_;
  EdgeBuilder<Policy> edges_;
  // The last member: destroyed first, the worker drains its queue and joins while everything its runs use exists.
  std::unique_ptr<TaskWorker<BackendTask>> worker_;
};

}  // namespace slam
}  // namespace rayslam
