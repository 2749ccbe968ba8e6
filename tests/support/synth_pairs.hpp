#pragma once
/// Synthetic pairs for the front-end tests: a furnished room, a random camera i inside it and a camera j moved by
/// a bounded random motion, rendered with the MASt3R-like predictor.
#include <random>

#include "rayslam/synth/predictor.hpp"

namespace rayslam_test {

struct SynthPair {
  rayslam::lie::SE3d T_WCi, T_WCj;
  rayslam::synth::Render ri, rj;
  rayslam::synth::PairPrediction pred;
};

/// Camera j = camera i moved by up to `max_rot_deg` and `max_trans` metres.
template <class Rng>
SynthPair make_pair(const rayslam::synth::Predictor& P, Rng& rng, double max_rot_deg, double max_trans,
                    std::uint64_t id) {
  using namespace rayslam;
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  SynthPair s;
  const lie::SO3d R = lie::SO3d::exp(Eigen::Vector3d(0.3 * u(rng), 2.0 * u(rng), 0.2 * u(rng)));
  s.T_WCi = lie::SE3d(R, Eigen::Vector3d(0.3 * u(rng), 0.3 * u(rng), 0.3 * u(rng)));
  Eigen::Vector3d w(u(rng), u(rng), u(rng));
  w = w.normalized() * (max_rot_deg * M_PI / 180.0) * std::abs(u(rng));
  Eigen::Vector3d t(u(rng), u(rng), u(rng));
  t = t.normalized() * max_trans * std::abs(u(rng));
  s.T_WCj = s.T_WCi * lie::SE3d(lie::SO3d::exp(w), t);
  s.ri = P.render(s.T_WCi);
  s.rj = P.render(s.T_WCj);
  s.pred = P.predict_pair(s.T_WCi, s.ri, s.T_WCj, s.rj, id);
  return s;
}

inline rayslam::synth::Predictor make_predictor(const rayslam::synth::NoiseModel& noise, int w = 256, int h = 192,
                                                std::uint64_t seed = 3, bool fisheye = false) {
  using namespace rayslam::synth;
  const Scene sc = Scene::around({Eigen::Vector3d(-0.3, -0.3, -0.3), Eigen::Vector3d(0.3, 0.3, 0.3)}, seed, 1.5);
  const ImagingModel cam = fisheye ? ImagingModel::fisheye(w, h, 0.45 * w, 1.5) : ImagingModel::pinhole(w, h, 0.8 * w);
  return Predictor(sc, cam, noise, seed);
}

}  // namespace rayslam_test
