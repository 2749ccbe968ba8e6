#pragma once
// A tracking problem for the GPU parity tests (compiled by nvcc and by the host compiler alike): the frame is
// image 1 of a synthetic pair, the keyframe a mono prediction at image 2's pose, matched on the CPU (exec::seq).
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "rayslam/match/match.hpp"
#include "rayslam/track/tracker.hpp"
#include "support/synth_pairs.hpp"

namespace rayslam_test {

/// A pair with up to 6° of rotation and 0.1 of translation, from `seed`.
inline SynthPair pair_with_motion(const rayslam::synth::Predictor& P, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  return make_pair(P, rng, 6.0, 0.1, seed);
}

struct TrackCase {
  SynthPair s;
  rayslam::synth::ImagePrediction kf;
  rayslam::match::MatchResult m;  ///< exec::seq's matches of the pair
  std::vector<float> q;           ///< √(Q_frame[idx]·Q_kf) per keyframe pixel

  rayslam::track::TrackInput in(bool sub_pixel) const {
    rayslam::track::TrackInput t;
    t.X_frame = s.pred.ii.points();
    t.C_frame = s.pred.ii.conf();
    t.X_kf = kf.points();
    t.C_kf = kf.conf();
    t.idx = m.idx.data();
    t.valid = m.valid.data();
    t.q = q.data();
    t.p_sub = sub_pixel ? m.p.data() : nullptr;
    return t;
  }
};

/// The pair from `seed`, the keyframe predicted with noise seed kf_seed.
inline TrackCase make_track_case(const rayslam::synth::Predictor& P, std::uint64_t seed, std::uint64_t kf_seed) {
  namespace rs = rayslam;
  TrackCase t;
  t.s = pair_with_motion(P, seed);
  t.kf = P.predict_mono(t.s.T_WCj, kf_seed);
  t.m = rs::match::match(rs::exec::seq, rs::match::MatchParams{}, t.s.pred.ii.points(), t.s.pred.ji.points(),
                         t.s.pred.ii.desc(), t.s.pred.ji.desc());
  t.q.resize(t.m.idx.size());
  for (std::size_t n = 0; n < t.q.size(); ++n)
    t.q[n] = std::sqrt(t.s.pred.ii.Q[std::size_t(t.m.idx[n])] * t.kf.Q[n]);
  return t;
}

}  // namespace rayslam_test
