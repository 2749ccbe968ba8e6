#pragma once
// Shared pieces of the solver property suites: random graph topologies as rapidcheck generators (so a failing case
// shrinks to fewer vertices and edges), the linear solver kinds of this build, and pose comparisons.
#include <algorithm>
#include <cstdint>
#include <ostream>
#include <numeric>
#include <random>
#include <utility>
#include <vector>

#include "rayslam/solve/linear_solver.hpp"
#include "rayslam/solve/nonlinear_solver.hpp"
#include "support/rc_property.hpp"

namespace rayslam_test {

/// A random connected topology: n vertices, a random spanning tree (parent[i] < i) plus extra edges, and a seed for
/// the numbers (poses, measurements, noise). Shrinks towards fewer vertices, fewer extra edges and seed 0.
struct Topology {
  int n = 2;
  std::vector<int> parent_pick;                 ///< raw picks for the spanning tree, reduced mod i
  std::vector<std::pair<int, int>> extra_pick;  ///< raw picks for extra edges, reduced mod n (self edges dropped)
  std::uint32_t seed = 0;

  std::vector<std::pair<int, int>> edges() const {
    std::vector<std::pair<int, int>> e;
    for (int i = 1; i < n; ++i) e.emplace_back(parent_pick[std::size_t(i - 1)] % i, i);
    for (const auto& p : extra_pick) {
      const int a = p.first % n, b = p.second % n;
      if (a != b) e.emplace_back(a, b);
    }
    return e;
  }
};

/// How rapidcheck prints a (shrunk) counterexample.
inline void showValue(const Topology& t, std::ostream& os) {
  os << "Topology{n = " << t.n << ", edges =";
  for (const auto& e : t.edges()) os << " (" << e.first << ", " << e.second << ")";
  os << ", seed = " << t.seed << "}";
}

inline rc::Gen<Topology> gen_topology(int min_n, int max_n, int max_extra) {
  return rc::gen::mapcat(rc::gen::inRange(min_n, max_n + 1), [max_extra](int n) {
    return rc::gen::map(
        rc::gen::tuple(rc::gen::container<std::vector<int>>(std::size_t(n - 1), rc::gen::inRange(0, 1 << 20)),
                       rc::gen::resize(max_extra, rc::gen::container<std::vector<std::pair<int, int>>>(rc::gen::pair(
                                                      rc::gen::inRange(0, 1 << 20), rc::gen::inRange(0, 1 << 20)))),
                       rc::gen::arbitrary<std::uint32_t>()),
        [n](const std::tuple<std::vector<int>, std::vector<std::pair<int, int>>, std::uint32_t>& t) {
          Topology top;
          top.n = n;
          top.parent_pick = std::get<0>(t);
          top.extra_pick = std::get<1>(t);
          top.seed = std::get<2>(t);
          return top;
        });
  });
}

inline std::vector<rayslam::solve::LinearSolverKind> linear_solver_kinds() {
  std::vector<rayslam::solve::LinearSolverKind> k = {rayslam::solve::LinearSolverKind::eigen_ldlt,
                                                     rayslam::solve::LinearSolverKind::dense};
#ifdef RAYSLAM_HAS_CHOLMOD
  k.push_back(rayslam::solve::LinearSolverKind::cholmod_supernodal);
  k.push_back(rayslam::solve::LinearSolverKind::cholmod_simplicial);
#endif
  return k;
}

/// The largest tangent distance ‖Log(A_0⁻¹A_i · (B_0⁻¹B_i)⁻¹)‖ between two solutions, gauge removed (relative to
/// vertex 0 of each).
template <class G>
double relative_distance(const std::vector<G>& A, const std::vector<G>& B) {
  double d = 0;
  for (std::size_t i = 0; i < A.size(); ++i)
    d = std::max(d, ((A[0].inverse() * A[i]) * (B[0].inverse() * B[i]).inverse()).log().norm());
  return d;
}

/// The largest tangent distance ‖Log(A_i·B_i⁻¹)‖.
template <class G>
double absolute_distance(const std::vector<G>& A, const std::vector<G>& B) {
  double d = 0;
  for (std::size_t i = 0; i < A.size(); ++i) d = std::max(d, (A[i] * B[i].inverse()).log().norm());
  return d;
}

/// Levenberg–Marquardt's accepted steps never raise the cost: each accepted entry of the driver's log costs at most
/// the previous one, the first at most `start`.
inline void assert_accepted_costs_non_increasing(const std::vector<rayslam::solve::IterationStats>& log, double start) {
  double prev = start;
  for (const auto& s : log) {
    if (!s.accepted) continue;
    RC_ASSERT(s.cost <= prev);
    prev = s.cost;
  }
}

/// A random permutation of 0..n−1 that keeps 0 in place (the pinned gauge vertex), from rng.
inline std::vector<int> permutation_fixing_zero(int n, std::mt19937_64& rng) {
  std::vector<int> p(static_cast<std::size_t>(n));
  std::iota(p.begin(), p.end(), 0);
  std::shuffle(p.begin() + 1, p.end(), rng);
  return p;
}

}  // namespace rayslam_test
