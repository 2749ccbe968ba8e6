#pragma once
/// \file chordal_init.hpp
/// Chordal initialisation of an SE(3) pose graph (Carlone et al., ICRA 2015): first the rotations from the linear
/// least-squares relaxation min Σ κ‖R_b − R_a R̃_ab‖²_F with the anchor's rotation fixed, each result projected
/// onto SO(3); then the translations from min Σ τ‖t_b − t_a − R_a t̃_ab‖² with the anchor's translation fixed. Both
/// are sparse linear solves. The anchor keeps its initial value, so the gauge matches the input.
#include <vector>

#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>

#include "rayslam/core/error.hpp"
#include "rayslam/graph/pose_graph.hpp"

namespace rayslam {
namespace graph {

inline std::vector<lie::SE3d> chordal_initialization(const PoseGraph& g, int anchor = 0) {
  const int n = g.num_poses();
  RAYSLAM_CHECK(anchor >= 0 && anchor < n, "chordal_initialization: anchor " << anchor << " outside " << n << " poses");
  auto col = [&](int i) { return i < anchor ? i : i - 1; };  // unknown index, −1 for the anchor
  const int m = n - 1;
  {  // every pose must be reached from the anchor, else the linear systems are singular
    std::vector<int> parent(static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i) parent[std::size_t(i)] = i;
    auto root = [&](int i) {
      while (parent[std::size_t(i)] != i) i = parent[std::size_t(i)] = parent[std::size_t(parent[std::size_t(i)])];
      return i;
    };
    for (const auto& e : g.edges) {
      RAYSLAM_CHECK(e.a >= 0 && e.a < n && e.b >= 0 && e.b < n,
                    "chordal_initialization: edge " << e.a << "-" << e.b << " outside " << n << " poses");
      parent[std::size_t(root(e.a))] = root(e.b);
    }
    int components = 0, first_unreached = -1;
    for (int i = 0; i < n; ++i) {
      components += root(i) == i;
      if (first_unreached < 0 && root(i) != root(anchor)) first_unreached = i;
    }
    RAYSLAM_CHECK(first_unreached < 0, "chordal_initialization: the graph is disconnected (" << components
                                           << " components): pose " << first_unreached
                                           << " is not connected to the anchor pose " << anchor);
  }
  std::vector<lie::SE3d> out = g.initial;
  if (m == 0) return out;
  const Eigen::Matrix3d R0 = g.initial[std::size_t(anchor)].rotation_matrix();
  Eigen::Matrix<double, 9, 1> x0;
  for (int c = 0; c < 3; ++c) x0.segment<3>(3 * c) = R0.col(c);

  // --- rotations: r = x_b − K x_a, K = R̃ᵀ ⊗ I₃ (column-major vec) ---
  {
    std::vector<Eigen::Triplet<double>> trip;
    Eigen::VectorXd rhs = Eigen::VectorXd::Zero(9 * m);
    for (const auto& e : g.edges) {
      const Eigen::Matrix3d Rz = e.Z.rotation_matrix();
      Eigen::Matrix<double, 9, 9> K = Eigen::Matrix<double, 9, 9>::Zero();
      for (int c = 0; c < 3; ++c)
        for (int cp = 0; cp < 3; ++cp) K.block<3, 3>(3 * c, 3 * cp) = Rz(cp, c) * Eigen::Matrix3d::Identity();
      const double k = e.kappa;
      const bool fa = e.a == anchor, fb = e.b == anchor;
      auto put = [&](int i, int j, const Eigen::Matrix<double, 9, 9>& M) {
        for (int r = 0; r < 9; ++r)
          for (int c = 0; c < 9; ++c)
            if (M(r, c) != 0.0) trip.emplace_back(9 * col(i) + r, 9 * col(j) + c, M(r, c));
      };
      const Eigen::Matrix<double, 9, 9> I9 = Eigen::Matrix<double, 9, 9>::Identity();
      if (!fa) put(e.a, e.a, k * I9);  // KᵀK = I
      if (!fb) put(e.b, e.b, k * I9);
      if (!fa && !fb) {
        put(e.a, e.b, -k * K.transpose());
        put(e.b, e.a, -k * K);
      }
      if (fa && !fb) rhs.segment<9>(9 * col(e.b)) += k * K * x0;
      if (fb && !fa) rhs.segment<9>(9 * col(e.a)) += k * K.transpose() * x0;
    }
    Eigen::SparseMatrix<double> H(9 * m, 9 * m);
    H.setFromTriplets(trip.begin(), trip.end());
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(H);
    RAYSLAM_CHECK(ldlt.info() == Eigen::Success, "chordal_initialization: rotation system is singular "
                                                 "(is the graph connected?)");
    const Eigen::VectorXd x = ldlt.solve(rhs);
    for (int i = 0; i < n; ++i) {
      if (i == anchor) continue;
      Eigen::Matrix3d M;
      for (int c = 0; c < 3; ++c) M.col(c) = x.segment<3>(9 * col(i) + 3 * c);
      out[std::size_t(i)] = lie::SE3d(lie::SO3d::from_matrix(M), g.initial[std::size_t(i)].translation());
    }
  }
  // --- translations: r = t_b − t_a − R_a t̃ ---
  {
    std::vector<Eigen::Triplet<double>> trip;
    Eigen::VectorXd rhs = Eigen::VectorXd::Zero(3 * m);
    const Eigen::Vector3d t0 = g.initial[std::size_t(anchor)].translation();
    for (const auto& e : g.edges) {
      const Eigen::Vector3d d = out[std::size_t(e.a)].rotation_matrix() * e.Z.translation();
      const double w = e.tau;
      const bool fa = e.a == anchor, fb = e.b == anchor;
      for (int k = 0; k < 3; ++k) {
        if (!fa) trip.emplace_back(3 * col(e.a) + k, 3 * col(e.a) + k, w);
        if (!fb) trip.emplace_back(3 * col(e.b) + k, 3 * col(e.b) + k, w);
        if (!fa && !fb) {
          trip.emplace_back(3 * col(e.a) + k, 3 * col(e.b) + k, -w);
          trip.emplace_back(3 * col(e.b) + k, 3 * col(e.a) + k, -w);
        }
      }
      // ½w‖t_b − t_a − d‖²: gradient terms move the knowns to the right-hand side.
      if (!fb) rhs.segment<3>(3 * col(e.b)) += w * (d + (fa ? t0 : Eigen::Vector3d::Zero()));
      if (!fa) rhs.segment<3>(3 * col(e.a)) -= w * (d - (fb ? t0 : Eigen::Vector3d::Zero()));
    }
    Eigen::SparseMatrix<double> H(3 * m, 3 * m);
    H.setFromTriplets(trip.begin(), trip.end());
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(H);
    RAYSLAM_CHECK(ldlt.info() == Eigen::Success, "chordal_initialization: translation system is singular");
    const Eigen::VectorXd t = ldlt.solve(rhs);
    for (int i = 0; i < n; ++i)
      if (i != anchor) out[std::size_t(i)] = lie::SE3d(out[std::size_t(i)].so3(), t.segment<3>(3 * col(i)));
  }
  return out;
}

}  // namespace graph
}  // namespace rayslam
