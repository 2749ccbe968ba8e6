#pragma once
/// \file pose_graph_problem.hpp
/// An SE(3) or Sim(3) pose graph as a problem of the nonlinear least-squares driver (problem.hpp): one variable per
/// vertex on the model's group, one residual block per edge from a model of residual/relative_pose.hpp, and a robust
/// loss on each edge's whitened block, F = ½Σρ(‖r_e‖²) (robust::NoLoss: least squares). Each edge adds
/// w·J_aᵀJ_a, w·J_bᵀJ_b, w·J_aᵀJ_b and w·Jᵀr with the IRLS weight w = ρ′(‖r‖²) to H and g.
#include <utility>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/residual/relative_pose.hpp"
#include "rayslam/robust/loss.hpp"
#include "rayslam/solve/block_sparse.hpp"
#include "rayslam/solve/problem.hpp"

namespace rayslam {
namespace solve {

namespace detail {
template <class M, class = void>
struct is_pose_graph_model : std::false_type {};
template <class M>
struct is_pose_graph_model<
    M, void_t<typename M::Group, typename M::Graph, decltype(M::Dim),
              decltype(bool(std::declval<const M&>().evaluate(
                  std::declval<const typename std::decay_t<decltype(std::declval<const typename M::Graph&>().edges)>::value_type&>(),
                  std::declval<const typename M::Group&>(), std::declval<const typename M::Group&>(),
                  std::declval<Eigen::Matrix<double, M::Dim, 1>*>(),
                  std::declval<Eigen::Matrix<double, M::Dim, M::Group::DoF>*>(),
                  std::declval<Eigen::Matrix<double, M::Dim, M::Group::DoF>*>())))>> : std::true_type {};
}  // namespace detail

/// True when M is a pose-graph residual model: Group, Graph (with edges, initial, num_poses()), Dim and
/// evaluate(edge, A, B, r*, J_a*, J_b*) (residual/relative_pose.hpp).
template <class M>
struct is_pose_graph_model : detail::is_pose_graph_model<M> {};

template <class Model, class Loss = robust::NoLoss<double>>
class PoseGraphProblem {
  static_assert(is_pose_graph_model<Model>::value,
                "PoseGraphProblem: Model must provide Group, Graph, Dim and evaluate(edge, A, B, r*, J_a*, J_b*) "
                "(residual/relative_pose.hpp)");

 public:
  using Group = typename Model::Group;
  using Graph = typename Model::Graph;
  static constexpr int DoF = Group::DoF;
  using State = std::vector<Group>;
  using System = BlockSparseSystem<DoF>;

  /// `pinned` fixes the gauge (every listed vertex keeps its value). The graph is referenced, not copied.
  PoseGraphProblem(const Graph& g, std::vector<int> pinned, Model model = {}, Loss loss = {})
      : g_(g), pinned_(std::move(pinned)), model_(model), loss_(loss) {
    const int n = g.num_poses();
    for (int p : pinned_)
      RAYSLAM_CHECK(p >= 0 && p < n, "pose graph: pinned pose " << p << " outside " << n << " poses");
    for (const auto& e : g.edges)
      RAYSLAM_CHECK(e.a >= 0 && e.a < n && e.b >= 0 && e.b < n, "pose graph: edge vertex outside " << n << " poses");
  }

  int num_variables() const { return g_.num_poses(); }
  const Graph& graph() const { return g_; }

  void structure(System& sys) const {
    std::vector<bool> fixed(std::size_t(g_.num_poses()), false);
    for (int p : pinned_) fixed[std::size_t(p)] = true;
    std::vector<std::pair<int, int>> pairs;
    pairs.reserve(g_.edges.size());
    for (const auto& e : g_.edges) pairs.emplace_back(e.a, e.b);
    sys.set_structure(g_.num_poses(), pairs, fixed);
  }

  double cost(const State& T) const {
    check_state(T);
    double c = 0;
    Eigen::Matrix<double, Model::Dim, 1> r;
    for (const auto& e : g_.edges) {
      model_.evaluate(e, T[std::size_t(e.a)], T[std::size_t(e.b)], &r, nullptr, nullptr);
      c += 0.5 * loss_(r.squaredNorm()).rho;
    }
    return c;
  }

  double linearize(const State& T, System& sys) const {
    check_state(T);
    sys.clear();
    double c = 0;
    Eigen::Matrix<double, Model::Dim, 1> r;
    Eigen::Matrix<double, Model::Dim, DoF> Ja, Jb;
    for (std::size_t k = 0; k < g_.edges.size(); ++k) {  // edge k is structure()'s pair k
      const auto& e = g_.edges[k];
      model_.evaluate(e, T[std::size_t(e.a)], T[std::size_t(e.b)], &r, &Ja, &Jb);
      const double s = r.squaredNorm();
      c += 0.5 * loss_(s).rho;
      const double w = loss_.weight(s);
      sys.add_pair(int(k), w * Ja.transpose() * Ja, w * Jb.transpose() * Jb, w * Ja.transpose() * Jb);
      sys.add_gradient(e.a, w * Ja.transpose() * r);
      sys.add_gradient(e.b, w * Jb.transpose() * r);
    }
    return c;
  }

  void retract(State& T, const Eigen::VectorXd& dx, const System& sys) const { retract_left(T, dx, sys); }

 private:
  void check_state(const State& T) const {
    RAYSLAM_CHECK(int(T.size()) == g_.num_poses(),
                  "pose graph: " << T.size() << " poses for " << g_.num_poses() << " vertices");
  }

  const Graph& g_;
  std::vector<int> pinned_;
  Model model_;
  Loss loss_;
};

}  // namespace solve
}  // namespace rayslam
