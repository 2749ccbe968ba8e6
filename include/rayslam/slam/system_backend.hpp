#pragma once
/// \file system_backend.hpp
/// slam::System's backend steps (reference §5, §6), run per new keyframe on the caller's thread or the backend
/// thread: the new keyframe's edges (consecutive + retrieval candidates, both directions matched together), the dense
/// Gauss–Newton over all keyframes (or the window), then culling. Included by system.hpp; not for direct use.
#include <algorithm>
#include <memory>
#include <mutex>
#include <type_traits>
#include <utility>
#include <vector>

#include "rayslam/slam/system.hpp"

namespace rayslam {
namespace slam {

template <class Predictor, class Model, class Policy, class Loss>
void System<Predictor, Model, Policy, Loss>::run_task(const Task& t) {
  // The predictor's and the checks' time is counted apart (predict_s, check_s), not as backend time.
  double pred_before;
  {
    std::lock_guard<std::mutex> l(time_m_);
    pred_before = timings_.predict_s + timings_.check_s;
  }
  const auto t0 = clock::now();
  if (!t.optimize_only) add_keyframe_edges(t);
  optimize();
  {
    std::lock_guard<std::mutex> l(state_m_);
    g_.cull(cfg_.max_keyframes, cfg_.backend, t.kf, cur_);
  }
  double pred_after;
  {
    std::lock_guard<std::mutex> l(time_m_);
    pred_after = timings_.predict_s + timings_.check_s;
  }
  std::lock_guard<std::mutex> l(state_m_);
  backend_s_ += since(t0) - (pred_after - pred_before);
  ++backend_runs_;
}

template <class Predictor, class Model, class Policy, class Loss>
void System<Predictor, Model, Policy, Loss>::add_keyframe_edges(const Task& t) {
  std::vector<retrieval::RetrievalCandidate> cands;
  {
    std::lock_guard<std::mutex> l(state_m_);
    cands = g_.retrieval.query(t.features, cfg_.retrieval_k, cfg_.retrieval_min_score);
    g_.retrieval.insert(t.kf, t.features);
  }
  std::vector<std::pair<int, EdgeKind>> partners{{t.consecutive, EdgeKind::consecutive}};
  for (const auto& c : cands)
    if (c.id != t.kf && c.id != t.consecutive) partners.push_back({c.id, EdgeKind::loop});
  const std::shared_ptr<Keyframe> nk = kf_ptr(t.kf);
  // Both directions of every partner's edge. Device predictions are matched all together (one batched launch);
  // host ones a partner at a time (a pair prediction is 46 MB at 512×384).
  constexpr bool together = !std::is_same<Pair, PairPrediction>::value;
  std::vector<std::pair<int, EdgeKind>> batch;
  std::vector<Pair> preds;
  std::vector<std::pair<int, int>> ij;
  auto match_batch = [&] {
    std::vector<const Pair*> ptrs;
    for (const Pair& p : preds) ptrs.push_back(&p);
    std::vector<DirectedEdge> e = match_pairs(policy_, cfg_, ptrs, ij, backend_mws_);
    for (std::size_t k = 0; k < batch.size(); ++k) {
      DirectedEdge& a = e[2 * k];      // (partner ← new)
      DirectedEdge& b = e[2 * k + 1];  // (new ← partner)
      const auto& pk = batch[k];
      const bool keep = pk.second == EdgeKind::consecutive || std::min(a.frac, b.frac) >= cfg_.edge_min_match_frac;
      if (!keep) continue;
      std::lock_guard<std::mutex> l(state_m_);
      if (!g_.kfs[std::size_t(pk.first)]) continue;  // culled while this edge was built
      g_.add_edge_pair({pk.first, t.kf, pk.second, a.frac, b.frac}, std::move(a.edge), std::move(b.edge));
    }
    batch.clear();
    preds.clear();
    ij.clear();
  };
  for (const auto& pk : partners) {
    const std::shared_ptr<Keyframe> ok = kf_ptr(pk.first);
    if (!ok) continue;  // culled
    preds.push_back(predict_pair(ok->frame, nk->frame));
    ij.emplace_back(pk.first, t.kf);
    preds.push_back(predict_pair(nk->frame, ok->frame));
    ij.emplace_back(t.kf, pk.first);
    batch.push_back(pk);
    if (!together) match_batch();
  }
  match_batch();
}

template <class Predictor, class Model, class Policy, class Loss>
void System<Predictor, Model, Policy, Loss>::optimize() {
  // Snapshot: frozen keyframes are read in place; the front end's current one is copied under its lock.
  std::vector<std::shared_ptr<Keyframe>> kfs;  // held: culling frees nothing this run reads
  std::vector<lie::Sim3d> T;
  std::vector<const solve::DenseEdge*> edge_ptrs;
  int current;
  {
    std::lock_guard<std::mutex> l(state_m_);
    kfs = g_.kfs;
    T = g_.T_WC;
    for (const auto& e : g_.edges)
      if (!e.idx.empty()) edge_ptrs.push_back(&e);  // released edges (outside the window for good) are skipped
    current = cur_;
    // Read in place from here on: the front end will not switch to (and fuse into) these until the run ends.
    g_.in_place.assign(g_.kfs.size(), 1);
    if (current >= 0) g_.in_place[std::size_t(current)] = 0;
  }
  struct ClearInPlace {
    System& s;
    ~ClearInPlace() {
      std::lock_guard<std::mutex> l(s.state_m_);
      s.g_.in_place.clear();
    }
  } clear_in_place{*this};
  if (kfs.size() < 2 || edge_ptrs.empty()) return;
  std::vector<solve::DenseKeyframe> views(kfs.size());
  Keyframe copy;
  for (std::size_t k = 0; k < kfs.size(); ++k) {
    if (!kfs[k]) {
      views[k] = g_.culled_view();  // outside state_m_: g_.kfs may grow meanwhile, the snapshot is what counts
    } else if (int(k) == current) {
      std::lock_guard<std::mutex> lk(kfs[k]->map_mutex);
      kfs[k]->sync_host();
      copy.map = kfs[k]->map;
      copy.conf_avg = kfs[k]->conf_avg;
      copy.uid = kfs[k]->uid;  // the same data: a device copy kept from the last run still serves
      copy.map_version = kfs[k]->map_version;
      views[k] = copy.view();
    } else {
      kfs[k]->sync_host_locked();  // a device front end's map comes back once, here
      views[k] = kfs[k]->view();
    }
  }
  // g_.edges may grow (relocalisation) while this runs: it is a deque, so the snapshot's elements stay in place.
  const std::vector<lie::Sim3d> T_before = T;
  const auto res = solve::optimize_dense(policy_, cfg_.backend, model_, loss_, views, edge_ptrs, T);
  std::lock_guard<std::mutex> l(state_m_);
  last_backend_ = res;
  g_.release_inactive_edges(int(T.size()), cfg_.backend.window);
  const std::size_t n = T.size();
  for (std::size_t k = 0; k < n; ++k) g_.T_WC[k] = T[k];
  // Keyframes created while this ran were placed from their parent's old pose: carry the correction over.
  for (std::size_t k = n; k < g_.T_WC.size(); ++k) {
    const int p = g_.parent[k];
    if (p >= 0 && std::size_t(p) < n) g_.T_WC[k] = T[std::size_t(p)] * T_before[std::size_t(p)].inverse() * g_.T_WC[k];
  }
}

}  // namespace slam
}  // namespace rayslam
