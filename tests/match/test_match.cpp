// Iterative projective matching + descriptor refinement on synthetic pairs.
#include <doctest/doctest.h>

#include <cmath>
#include <random>

#include "rayslam/match/match.hpp"
#include "support/property.hpp"
#include "support/synth_pairs.hpp"

using namespace rayslam;
using rayslam_test::check_property;
using rayslam_test::Trial;

namespace {

struct Accuracy {
  int covisible = 0, lm_within = 0, final_within = 0, valid = 0, valid_and_right = 0;
};

Accuracy accuracy(const synth::Predictor& P, const rayslam_test::SynthPair& s, const match::MatchResult& m) {
  Accuracy a;
  const int W = s.pred.ii.width;
  for (int n = 0; n < W * s.pred.ii.height; ++n) {
    Eigen::Vector2d pt;
    if (!P.true_match(s.T_WCi, s.ri, s.rj, n, &pt)) continue;
    // Co-visible away from the clamped border ring.
    if (pt.x() < 1 || pt.y() < 1 || pt.x() > W - 2 || pt.y() > s.pred.ii.height - 2) continue;
    ++a.covisible;
    const Eigen::Vector2d lm(m.p[2 * n], m.p[2 * n + 1]);
    if ((lm - pt).cwiseAbs().maxCoeff() <= 0.5) ++a.lm_within;
    const Eigen::Vector2d fin(m.idx[n] % W, m.idx[n] / W);
    const bool right = (fin - pt).cwiseAbs().maxCoeff() <= 0.5 + 1e-9;
    a.final_within += right;
    a.valid += m.valid[n];
    a.valid_and_right += m.valid[n] && right;
  }
  return a;
}

}  // namespace

TEST_CASE("matching recovers the true correspondences (noise none)") {
  const auto P = rayslam_test::make_predictor(synth::NoiseModel::none());
  check_property("match noise-free", 20, [&](auto& rng, int i) {
    const auto s = rayslam_test::make_pair(P, rng, 5.0, 0.08, 100 + i);
    const auto m = match::match(exec::seq, match::MatchParams{}, s.pred.ii.points(), s.pred.ji.points(),
                                s.pred.ii.desc(), s.pred.ji.desc());
    const Accuracy a = accuracy(P, s, m);
    MESSAGE("co-visible " << a.covisible << ", LM within 0.5 px " << double(a.lm_within) / a.covisible
                          << ", final within 0.5 px " << double(a.final_within) / a.covisible);
    return Trial{1.0 - double(a.final_within) / a.covisible, 0.01, "final matches within 0.5 px"};
  });
}
