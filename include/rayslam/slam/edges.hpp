#pragma once
/// \file edges.hpp
/// Dense keyframe edges (reference §5, add_factors). The directed edge (i ← j) comes from the pair prediction
/// (i, j): for each pixel of j its match in i, q = √(Q_i[idx]·Q_j) and the match fraction mean(valid ∧ q > Q_conf).
/// A keyframe pair always gets both directions; EdgeBuilder::build_edge_pairs matches them and says which pairs
/// pass their kind's threshold, for keyframe insertion (consecutive and loop edges) and relocalisation alike.
#include <algorithm>
#include <cstdint>
#include <utility>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/core/uid.hpp"
#include "rayslam/data/dense_matches.hpp"
#include "rayslam/match/match.hpp"
#include "rayslam/slam/config.hpp"
#include "rayslam/slam/prediction.hpp"
#include "rayslam/solve/dense_backend.hpp"

namespace rayslam {
namespace slam {

/// The directed edge (i ← j) and its match fraction.
struct DirectedEdge {
  solve::DenseEdge edge;
  double frac = 0;
};

/// Completes an edge whose idx, valid and q are filled (any policy, any memory they came from): its ids, a fresh
/// uid, the sub-pixel points (psub: 2 per pixel, dropped unless cfg.subpixel) and the match fraction.
inline DirectedEdge finish_edge(solve::DenseEdge e, int i, int j, std::vector<float> psub, const SystemConfig& cfg) {
  const std::size_t N = e.idx.size();
  RAYSLAM_CHECK(e.valid.size() == N && e.q.size() == N && (!cfg.subpixel || psub.size() == 2 * N),
                "finish_edge: " << N << " matches with " << e.valid.size() << " flags, " << e.q.size()
                                << " confidences and " << psub.size() << " sub-pixel values");
  DirectedEdge d;
  d.edge = std::move(e);
  d.edge.uid = next_uid();
  d.edge.i = i;
  d.edge.j = j;
  std::size_t good = 0;
  for (std::size_t n = 0; n < N; ++n) good += d.edge.valid[n] && d.edge.q[n] > cfg.backend.Q_conf;
  if (cfg.subpixel) d.edge.p_sub = std::move(psub);
  d.frac = N > 0 ? double(good) / double(N) : 0.0;
  return d;
}

/// The edge (i ← j) from the host pair prediction p = (i, j) through Policy.
template <class Policy>
DirectedEdge match_pair(const Policy& policy, const SystemConfig& cfg, const PairPrediction& p, int i, int j,
                        match::MatchWorkspace& ws) {
  const std::size_t N = std::size_t(p.ii.size());
  solve::DenseEdge e;
  e.idx.resize(N);
  e.valid.resize(N);
  e.q.resize(N);
  std::vector<float> psub(2 * N);
  match::match_into(policy, cfg.matching, p.ii.points(), p.ji.points(), p.ii.desc(), p.ji.desc(), nullptr, e.idx.data(),
                    e.valid.data(), psub.data(), ws);
  for (std::size_t n = 0; n < N; ++n) e.q[n] = match_confidence(p.ii.Q[std::size_t(e.idx[n])], p.ji.Q[n]);
  return finish_edge(std::move(e), i, j, std::move(psub), cfg);
}

/// Several directed edges: pairs[k] gives the edge (ij[k].first ← ij[k].second). Host predictions are matched one
/// by one (match_pair); device pair predictions under exec::Cuda get an overload that matches them all in one
/// batched launch (rayslam/slam/cuda/prediction.cuh).
template <class Policy, class Pair>
std::vector<DirectedEdge> match_pairs(const Policy& policy, const SystemConfig& cfg, const std::vector<const Pair*>& pairs,
                                      const std::vector<std::pair<int, int>>& ij, match::MatchWorkspace& ws) {
  RAYSLAM_CHECK(pairs.size() == ij.size(), "match_pairs: " << pairs.size() << " pairs, " << ij.size() << " edges");
  std::vector<DirectedEdge> out;
  out.reserve(pairs.size());
  for (std::size_t k = 0; k < pairs.size(); ++k)
    out.push_back(match_pair(policy, cfg, *pairs[k], ij[k].first, ij[k].second, ws));
  return out;
}

/// One keyframe pair to connect: the pair predictions (i, j) and (j, i) of keyframes i and j.
template <class Pair>
struct EdgeRequest {
  int i = 0, j = 0;
  EdgeKind kind = EdgeKind::consecutive;
  const Pair* ij = nullptr;  ///< pair(frame of i, frame of j): gives the edge (i ← j)
  const Pair* ji = nullptr;  ///< pair(frame of j, frame of i): gives the edge (j ← i)
};

/// Both directed edges of a keyframe pair, with the pair's EdgeInfo and whether its kind's threshold passed.
struct EdgePair {
  EdgeInfo info;
  solve::DenseEdge ij, ji;  ///< (i ← j), (j ← i)
  bool accepted = false;
};

/// The minimum match fraction of both directions for an edge of this kind: consecutive edges are always kept,
/// loop edges need edge_min_match_frac and relocalisation edges reloc_min_match_frac (§5, §6), or
/// tracking.min_match_frac under reloc_accept_tracked (a candidate is then judged as tracking judges a frame).
inline double edge_threshold(const SystemConfig& cfg, EdgeKind kind) {
  switch (kind) {
    case EdgeKind::consecutive: return 0;
    case EdgeKind::loop: return cfg.edge_min_match_frac;
    case EdgeKind::reloc: return cfg.reloc_accept_tracked ? cfg.tracking.min_match_frac : cfg.reloc_min_match_frac;
  }
  return 0;
}

/// Matches keyframe pairs through Policy with its own workspace (one builder per thread).
template <class Policy>
class EdgeBuilder {
 public:
  EdgeBuilder(const Policy& policy, const SystemConfig& cfg) : policy_(policy), cfg_(cfg) {}

  /// Both directions of every request, matched together (device predictions: one batched launch), in order.
  template <class Pair>
  std::vector<EdgePair> build_edge_pairs(const std::vector<EdgeRequest<Pair>>& requests) {
    std::vector<const Pair*> preds;
    std::vector<std::pair<int, int>> ij;
    for (const auto& r : requests) {
      RAYSLAM_CHECK(r.ij && r.ji, "build_edge_pairs: edge (" << r.i << ", " << r.j << ") lacks a pair prediction");
      preds.push_back(r.ij);
      ij.emplace_back(r.i, r.j);
      preds.push_back(r.ji);
      ij.emplace_back(r.j, r.i);
    }
    std::vector<DirectedEdge> e = match_pairs(policy_, cfg_, preds, ij, ws_);
    std::vector<EdgePair> out(requests.size());
    for (std::size_t k = 0; k < requests.size(); ++k) {
      const auto& r = requests[k];
      DirectedEdge& a = e[2 * k];
      DirectedEdge& b = e[2 * k + 1];
      out[k].info = {r.i, r.j, r.kind, a.frac, b.frac};
      out[k].accepted = r.kind == EdgeKind::consecutive || std::min(a.frac, b.frac) >= edge_threshold(cfg_, r.kind);
      out[k].ij = std::move(a.edge);
      out[k].ji = std::move(b.edge);
    }
    return out;
  }

  /// One pair: build_edge_pairs({request}).
  template <class Pair>
  EdgePair build_edge_pair(int i, int j, EdgeKind kind, const Pair& ij, const Pair& ji) {
    return std::move(build_edge_pairs(std::vector<EdgeRequest<Pair>>{{i, j, kind, &ij, &ji}}).front());
  }

 private:
  const Policy& policy_;
  const SystemConfig& cfg_;
  match::MatchWorkspace ws_;
};

}  // namespace slam
}  // namespace rayslam
