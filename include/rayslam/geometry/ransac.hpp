#pragma once
/// \file ransac.hpp
/// The one RANSAC: a template over an estimator (its minimal solver, its non-minimal fit and its residual), with
/// plain or MSAC scoring, adaptive stopping from the inlier ratio, an optional prior model, and LO-style local
/// optimisation (Chum et al. 2003: each new best model is refitted on its inliers until the score stops improving).
///
/// An Estimator provides
///   using Model;  static constexpr int sample_size;  static constexpr int max_models;
///   int num_data() const;
///   int fit_minimal(const int* sample, Model* models) const;          // 0..max_models models (0: degenerate sample)
///   bool fit_nonminimal(const int* idx, int n, Model* model) const;   // least squares on n ≥ sample_size data
///   double squared_residual(const Model&, int i) const;               // +∞ where the model cannot explain datum i
/// and optionally
///   bool refine(const Model& from, const int* idx, int n, Model* model) const;  // an iterative refit from `from`
/// which the local optimisation and the last fit then use instead of fit_nonminimal (LO-RANSAC's inner step: a few
/// Gauss–Newton iterations from the current best cost far less than a closed-form fit from scratch).
/// is_ransac_estimator<E> checks it. Scoring (Torr & Zisserman 2000): `plain` counts inliers (r² ≤ t²); `msac` sums
/// min(r², t²) (lower is better), which ranks models with the same inliers by how well they fit them.
/// Stopping: after k iterations with best inlier ratio w, stop once k ≥ log(1 − confidence)/log(1 − w^s), within
/// [min_iterations, max_iterations] (an iteration cap always holds: 100 % outliers end there).
/// Status: ok; too_few_matches (fewer data than a minimal sample, or fewer inliers than one in the best model);
/// degenerate (no sample gave a model); invalid_input (bad parameters: a non-finite or non-positive threshold,
/// confidence outside (0, 1)).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <random>
#include <type_traits>
#include <utility>
#include <vector>

#include "rayslam/core/status.hpp"

namespace rayslam {
namespace geometry {

enum class RansacScoring { plain, msac };

struct RansacParams {
  double threshold = 1.0;      ///< inlier threshold on the residual (not squared), in the estimator's units
  double confidence = 0.999;   ///< probability of having drawn one all-inlier sample
  int min_iterations = 0;
  int max_iterations = 10000;
  RansacScoring scoring = RansacScoring::msac;
  bool local_optimization = true;
  int lo_iterations = 4;       ///< refits per new best model
  /// Largest inlier set a local-optimisation refit uses (a random subset beyond; 0: all), as in Lebeda et al.'s
  /// LO+ (BMVC 2012): the refit only has to lead the search, the last fit uses every inlier.
  int lo_max_points = 256;
  bool final_fit = true;       ///< a last least-squares fit on every inlier (off when the caller refines anyway)
  std::uint64_t seed = 0x5eed;
};

/// Samples to draw for one all-inlier sample of size s with probability `confidence` at inlier ratio w:
/// log(1 − confidence)/log(1 − wˢ), within [0, max_iterations].
inline int ransac_samples_needed(double w, int s, double confidence, int max_iterations) {
  const double p_fail = 1 - std::pow(w, s);
  return p_fail <= 0   ? 0
         : p_fail >= 1 ? max_iterations
                       : int(std::min<double>(max_iterations, std::ceil(std::log(1 - confidence) / std::log(p_fail))));
}

template <class Model>
struct RansacResult {
  Model model{};
  Status status = Status::invalid_input;
  std::vector<std::uint8_t> inliers;  ///< per datum
  int num_inliers = 0;
  int iterations = 0;                 ///< samples drawn
  double score = std::numeric_limits<double>::infinity();  ///< lower is better (plain: −inliers)
  bool from_prior = false;            ///< the prior model (or its refit) won
};

namespace detail {
template <class E, class = void>
struct is_ransac_estimator : std::false_type {};
template <class E>
struct is_ransac_estimator<
    E, std::void_t<typename E::Model, decltype(E::sample_size), decltype(E::max_models),
                   decltype(int(std::declval<const E&>().num_data())),
                   decltype(int(std::declval<const E&>().fit_minimal(std::declval<const int*>(),
                                                                     std::declval<typename E::Model*>()))),
                   decltype(bool(std::declval<const E&>().fit_nonminimal(std::declval<const int*>(), 0,
                                                                         std::declval<typename E::Model*>()))),
                   decltype(double(std::declval<const E&>().squared_residual(
                       std::declval<const typename E::Model&>(), 0)))>> : std::true_type {};
}  // namespace detail

template <class E>
constexpr bool is_ransac_estimator_v = detail::is_ransac_estimator<E>::value;

namespace detail {
template <class E, class = void>
struct has_refine : std::false_type {};
template <class E>
struct has_refine<E, std::void_t<decltype(bool(std::declval<const E&>().refine(
                         std::declval<const typename E::Model&>(), std::declval<const int*>(), 0,
                         std::declval<typename E::Model*>())))>> : std::true_type {};

/// A least-squares refit on idx: the estimator's refine from `from` where it has one, else its non-minimal fit.
template <class E>
bool refit(const E& est, const typename E::Model& from, const int* idx, int n, typename E::Model* out) {
  if constexpr (has_refine<E>::value) return est.refine(from, idx, n, out);
  else return est.fit_nonminimal(idx, n, out);
}
}  // namespace detail

/// Robust estimation of E's model from its data; `prior` (if given) is scored first and can win.
template <class Estimator>
RansacResult<typename Estimator::Model> ransac(const Estimator& est, const RansacParams& prm,
                                               const typename Estimator::Model* prior = nullptr) {
  static_assert(is_ransac_estimator_v<Estimator>,
                "ransac: the estimator needs Model, sample_size, max_models, num_data(), fit_minimal(), "
                "fit_nonminimal() and squared_residual() (geometry/ransac.hpp)");
  using Model = typename Estimator::Model;
  constexpr int s = Estimator::sample_size;
  RansacResult<Model> res;
  const int n = est.num_data();
  if (!(std::isfinite(prm.threshold) && prm.threshold > 0) || !(prm.confidence > 0 && prm.confidence < 1) ||
      prm.max_iterations < 0 || prm.min_iterations < 0 || prm.lo_iterations < 0 || prm.lo_max_points < 0)
    return res;  // invalid_input
  res.inliers.assign(std::size_t(std::max(n, 0)), 0);
  if (n < s) {
    res.status = Status::too_few_matches;
    return res;
  }
  const double t2 = prm.threshold * prm.threshold;
  // Score (lower is better) and inlier count of a model; the inliers' indices into *idx when asked. Scoring stops
  // as soon as the partial score reaches `bound` (every term is ≥ 0): most samples lose early.
  auto score = [&](const Model& m, int* inl, double bound, std::vector<int>* idx) {
    double sc = 0;
    int c = 0;
    if (idx) idx->clear();
    for (int i = 0; i < n; ++i) {
      const double r2 = est.squared_residual(m, i);
      const bool in = r2 <= t2;  // NaN and +∞ are outliers
      c += in;
      if (in && idx) idx->push_back(i);
      sc += prm.scoring == RansacScoring::msac ? (in ? r2 : t2) : (in ? 0.0 : 1.0);
      if (sc >= bound) return std::numeric_limits<double>::infinity();
    }
    *inl = c;
    return sc;
  };
  const double no_bound = std::numeric_limits<double>::infinity();
  std::optional<Model> best;  // (Eigen models are not zero-initialised: no value until one is considered)
  double best_score = std::numeric_limits<double>::infinity();
  int best_inliers = -1;
  bool best_prior = false, any_model = false, best_refit = false;
  std::vector<int> idx, idx_r;
  std::mt19937_64 rng(prm.seed);
  // The inliers a local refit uses: all, or a random lo_max_points of them (a partial Fisher–Yates shuffle).
  auto lo_subset = [&](std::vector<int>& v) {
    const int cap = prm.lo_max_points;
    if (cap <= 0 || int(v.size()) <= std::max(cap, s)) return int(v.size());
    for (int k = 0; k < cap; ++k) {
      std::uniform_int_distribution<int> pick(k, int(v.size()) - 1);
      std::swap(v[std::size_t(k)], v[std::size_t(pick(rng))]);
    }
    return std::max(cap, s);
  };
  // Local optimisation: refit on the inliers while the support grows and the score falls.
  auto consider = [&](const Model& m, bool is_prior) {
    int c = 0;
    const double sc = score(m, &c, best_score, &idx);
    if (!(sc < best_score)) return;
    best = m, best_score = sc, best_inliers = c, best_prior = is_prior, best_refit = false;
    for (int k = 0; prm.local_optimization && k < prm.lo_iterations && best_inliers >= s; ++k) {
      Model r;
      const int used = lo_subset(idx);
      if (!detail::refit(est, *best, idx.data(), used, &r)) break;
      int cr = 0;
      const double sr = score(r, &cr, best_score, &idx_r);
      if (!(sr < best_score)) break;
      const bool grew = cr > best_inliers, same = cr == best_inliers;
      // The fit of its own support (the count unchanged): the last fit would repeat it.
      best = r, best_score = sr, best_inliers = cr, best_refit = same && used == int(idx.size());
      idx.swap(idx_r);
      if (!grew) break;  // the same support again: the refit has converged
    }
  };
  int needed = prm.max_iterations;
  // Adaptive stopping from the best inlier ratio w: log(1 − confidence)/log(1 − w^s) samples.
  auto update_needed = [&]() {
    if (best_inliers <= 0) return;
    needed = ransac_samples_needed(double(best_inliers) / n, s, prm.confidence, prm.max_iterations);
  };
  if (prior) {
    any_model = true;
    consider(*prior, true);
    update_needed();
  }
  std::vector<int> pool(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) pool[std::size_t(i)] = i;
  Model models[Estimator::max_models];
  int it = 0;
  for (; it < std::max(needed, prm.min_iterations) && it < prm.max_iterations; ++it) {
    // A sample without replacement: a partial Fisher–Yates shuffle of the index pool.
    for (int k = 0; k < s; ++k) {
      std::uniform_int_distribution<int> pick(k, n - 1);
      std::swap(pool[std::size_t(k)], pool[std::size_t(pick(rng))]);
    }
    const int m = est.fit_minimal(pool.data(), models);
    for (int k = 0; k < m; ++k) {
      any_model = true;
      consider(models[k], false);
      update_needed();
    }
  }
  res.iterations = it;
  if (!any_model) {
    res.status = Status::degenerate;
    return res;
  }
  if (!best || best_inliers < s) {
    res.status = Status::too_few_matches;
    return res;
  }
  // A last least-squares fit on every inlier (unless the local optimisation just made it), kept when it scores no
  // worse.
  if (prm.final_fit && !best_refit) {
    score(*best, &best_inliers, no_bound, &idx);
    Model r;
    int cr = 0;
    if (detail::refit(est, *best, idx.data(), int(idx.size()), &r) && score(r, &cr, no_bound, nullptr) <= best_score &&
        cr >= s)
      best = r;
  }
  res.model = *best;
  res.from_prior = best_prior;
  res.score = score(res.model, &res.num_inliers, no_bound, &idx);
  for (int i : idx) res.inliers[std::size_t(i)] = 1;
  res.status = res.num_inliers >= s ? Status::ok : Status::too_few_matches;
  return res;
}

}  // namespace geometry
}  // namespace rayslam
