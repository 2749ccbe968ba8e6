#pragma once
/// \file chordal_init.hpp
/// Chordal initialisation of an SE(3) pose graph (Carlone et al., ICRA 2015): first the rotations from the linear
/// least-squares relaxation min Σ κ‖R_b − R_a R̃_ab‖²_F with the anchor's rotation fixed, each result projected
/// onto SO(3); then the translations from min Σ τ‖t_b − t_a − R_a t̃_ab‖² with the anchor's translation fixed. Both
/// are sparse linear solves. The anchor keeps its initial value, so the gauge matches the input.
#include <algorithm>
#include <vector>

#include <Eigen/SparseCore>

#include "rayslam/core/error.hpp"
#include "rayslam/graph/pose_graph.hpp"
#include "rayslam/solve/linear_solver.hpp"

namespace rayslam {
namespace graph {

/// How the edges connect the poses: the number of components, and the first pose not connected to `anchor` (−1 when
/// every pose is). An edge naming a pose outside the graph throws rayslam::Error.
struct Connectivity {
  int components = 0;
  int first_unreached = -1;
};

inline Connectivity connectivity(const PoseGraph& g, int anchor = 0) {
  const int n = g.num_poses();
  std::vector<int> parent(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) parent[std::size_t(i)] = i;
  auto root = [&](int i) {
    while (parent[std::size_t(i)] != i) i = parent[std::size_t(i)] = parent[std::size_t(parent[std::size_t(i)])];
    return i;
  };
  for (const auto& e : g.edges) {
    RAYSLAM_CHECK(e.a >= 0 && e.a < n && e.b >= 0 && e.b < n,
                  "pose graph: edge " << e.a << "-" << e.b << " outside " << n << " poses");
    parent[std::size_t(root(e.a))] = root(e.b);
  }
  Connectivity c;
  for (int i = 0; i < n; ++i) {
    c.components += root(i) == i;
    if (c.first_unreached < 0 && anchor >= 0 && anchor < n && root(i) != root(anchor)) c.first_unreached = i;
  }
  return c;
}

inline std::vector<lie::SE3d> chordal_initialization(const PoseGraph& g, int anchor = 0) {
  const int n = g.num_poses();
  RAYSLAM_CHECK(anchor >= 0 && anchor < n, "chordal_initialization: anchor " << anchor << " outside " << n << " poses");
  auto col = [&](int i) { return i < anchor ? i : i - 1; };  // unknown index, −1 for the anchor
  const int m = n - 1;
  // Every pose must be reached from the anchor, else the linear systems are singular.
  const Connectivity conn = connectivity(g, anchor);
  RAYSLAM_CHECK(conn.first_unreached < 0, "chordal_initialization: the graph is disconnected ("
                                              << conn.components << " components): pose " << conn.first_unreached
                                              << " is not connected to the anchor pose " << anchor);
  std::vector<lie::SE3d> out = g.initial;
  if (m == 0) return out;
  // Both relaxations separate: row i of R_b − R_a R̃_ab is ρ_i(R_b) − ρ_i(R_a) R̃_ab, so the three rows of every
  // rotation share one 3m×3m system; t_b − t_a − R_a t̃_ab weights x, y and z alike (τ), so the coordinates share
  // one m×m Laplacian. Each system is factorised once (solve::LinearSolver, CHOLMOD supernodal where the build has
  // it) and solved for three right-hand sides; only the upper triangles are assembled.
  using Sparse = solve::LinearSolver::Sparse;
  auto solve3 = [](const Sparse& H, const Eigen::MatrixXd& rhs, const char* what) {
    solve::LinearSolver ls;
    ls.analyze(H);
    RAYSLAM_CHECK(ls.factorize(H), "chordal_initialization: " << what << " system is singular (is the graph connected?)");
    Eigen::MatrixXd x(rhs.rows(), 3);
    for (int c = 0; c < 3; ++c) x.col(c) = ls.solve(rhs.col(c));
    return x;
  };
  const Eigen::Matrix3d R0 = g.initial[std::size_t(anchor)].rotation_matrix();

  // --- rotations: unknown y = ρ_iᵀ per pose, residual y_b − R̃ᵀ y_a (blocks κI, κI, −κR̃, −κR̃ᵀ) ---
  {
    std::vector<Eigen::Triplet<double>> trip;
    trip.reserve(g.edges.size() * 24);
    Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(3 * m, 3);  // column i: the right-hand side of row i of R
    for (const auto& e : g.edges) {
      const Eigen::Matrix3d Rz = e.Z.rotation_matrix();
      const double k = e.kappa;
      const bool fa = e.a == anchor, fb = e.b == anchor;
      for (int r = 0; r < 3; ++r) {
        if (!fa) trip.emplace_back(3 * col(e.a) + r, 3 * col(e.a) + r, k);  // R̃R̃ᵀ = I
        if (!fb) trip.emplace_back(3 * col(e.b) + r, 3 * col(e.b) + r, k);
      }
      if (!fa && !fb) {  // H_ab = −κR̃ (upper triangle: H_ab or H_baᵀ, whichever lies above the diagonal)
        const int ia = 3 * col(e.a), ib = 3 * col(e.b);
        for (int r = 0; r < 3; ++r)
          for (int c = 0; c < 3; ++c) {
            if (ia < ib) trip.emplace_back(ia + r, ib + c, -k * Rz(r, c));
            else trip.emplace_back(ib + c, ia + r, -k * Rz(r, c));
          }
      }
      // The anchor's rows y0 = R0ᵀ's columns are known: their terms move to the right-hand side.
      if (fa && !fb) rhs.middleRows<3>(3 * col(e.b)) += k * Rz.transpose() * R0.transpose();
      if (fb && !fa) rhs.middleRows<3>(3 * col(e.a)) += k * Rz * R0.transpose();
    }
    Sparse H(3 * m, 3 * m);
    H.setFromTriplets(trip.begin(), trip.end());
    const Eigen::MatrixXd Y = solve3(H, rhs, "rotation");  // Y.middleRows<3>(3j).col(i) = row i of R_j, transposed
    for (int i = 0; i < n; ++i) {
      if (i == anchor) continue;
      const Eigen::Matrix3d M = Y.middleRows<3>(3 * col(i)).transpose();
      out[std::size_t(i)] = lie::SE3d(lie::SO3d::from_matrix(M), g.initial[std::size_t(i)].translation());
    }
  }
  // --- translations: r = t_b − t_a − R_a t̃, one Laplacian for x, y and z ---
  {
    std::vector<Eigen::Triplet<double>> trip;
    trip.reserve(g.edges.size() * 4);
    Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(m, 3);
    const Eigen::RowVector3d t0 = g.initial[std::size_t(anchor)].translation().transpose();
    for (const auto& e : g.edges) {
      const Eigen::RowVector3d d = (out[std::size_t(e.a)].rotation_matrix() * e.Z.translation()).transpose();
      const double w = e.tau;
      const bool fa = e.a == anchor, fb = e.b == anchor;
      if (!fa) trip.emplace_back(col(e.a), col(e.a), w);
      if (!fb) trip.emplace_back(col(e.b), col(e.b), w);
      if (!fa && !fb) trip.emplace_back(std::min(col(e.a), col(e.b)), std::max(col(e.a), col(e.b)), -w);
      // ½w‖t_b − t_a − d‖²: gradient terms move the knowns to the right-hand side.
      if (!fb) rhs.row(col(e.b)) += w * (d + (fa ? t0 : Eigen::RowVector3d::Zero()));
      if (!fa) rhs.row(col(e.a)) -= w * (d - (fb ? t0 : Eigen::RowVector3d::Zero()));
    }
    Sparse H(m, m);
    H.setFromTriplets(trip.begin(), trip.end());
    const Eigen::MatrixXd t = solve3(H, rhs, "translation");
    for (int i = 0; i < n; ++i)
      if (i != anchor) out[std::size_t(i)] = lie::SE3d(out[std::size_t(i)].so3(), t.row(col(i)).transpose());
  }
  return out;
}

}  // namespace graph
}  // namespace rayslam
