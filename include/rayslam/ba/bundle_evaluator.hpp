#pragma once
/// \file bundle_evaluator.hpp
/// How a bundle problem (ba/bundle_problem.hpp) evaluates its cost and fills the Schur system under an execution
/// policy. Every policy runs linearize_observation (ba/observation_blocks.hpp) per observation:
///  * exec::Seq adds each observation's blocks into the system as it goes, in observation order;
///  * exec::Par sums every block of the system over its observations (AssemblyLists) in observation order on the
///    pool — each free camera's U and g_c in one task, each free point's V, g_X and W blocks in another, evaluating
///    the observation there (no per-observation storage) — the same additions in the same order, so par = seq bit
///    for bit for any thread count;
///  * exec::Cuda (cuda/bundle.cuh, through rayslam/cuda.cuh) evaluates every observation's blocks once, one device
///    thread each, then sums every scalar of the system over the same lists in the same order, and downloads the
///    summed blocks.
/// Under every policy the cost's terms are added on the host in observation order.
#include <cstddef>
#include <limits>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

#include "rayslam/ba/observation_blocks.hpp"
#include "rayslam/core/error.hpp"
#include "rayslam/exec/policy.hpp"
#include "rayslam/solve/schur_system.hpp"

namespace rayslam {
namespace ba {

struct Observation {
  int camera = 0;  ///< index into the cameras (poses)
  int point = 0;   ///< index into the points
  Eigen::Vector2d uv = Eigen::Vector2d::Zero();
  double weight = 1.0;  ///< information (1/σ²)
  int sensor = 0;       ///< the rig camera that saw it (0 without a rig)
};

/// What a problem's evaluation reads, in the problem's own storage: per pose its rotation and translation, per rig
/// sensor its extrinsics (R_CB empty: no rig), one camera model per (pose, sensor), the points.
template <class Cam>
struct BundleInputs {
  const std::vector<Observation>* obs = nullptr;
  const std::vector<Eigen::Matrix3d>* R = nullptr;
  const std::vector<Eigen::Vector3d>* t = nullptr;
  const std::vector<Eigen::Matrix3d>* R_CB = nullptr;
  const std::vector<Eigen::Vector3d>* t_CB = nullptr;
  const std::vector<Cam>* cameras = nullptr;
  std::size_t sensors = 1;
  const std::vector<Eigen::Vector3d>* X = nullptr;
  bool check_validity = true;

  bool rig() const { return R_CB && !R_CB->empty(); }
  ObservationInput<Cam> at(std::size_t k) const {
    const Observation& o = (*obs)[k];
    ObservationInput<Cam> in;
    in.R = &(*R)[std::size_t(o.camera)];
    in.t = &(*t)[std::size_t(o.camera)];
    if (rig()) in.R_CB = &(*R_CB)[std::size_t(o.sensor)], in.t_CB = &(*t_CB)[std::size_t(o.sensor)];
    in.cam = &(*cameras)[std::size_t(o.camera) * sensors + std::size_t(o.sensor)];
    in.X = &(*X)[std::size_t(o.point)];
    in.uv = o.uv;
    in.weight = o.weight;
    return in;
  }
};

/// For every block of a Schur system, the observations that add to it, ascending (compressed rows): per free
/// camera (U and its gradient), per free point (V and its gradient), per cross block W; and each observation's W
/// block (−1: camera or point pinned). Built once per structure.
struct AssemblyLists {
  std::vector<int> camera_begin, camera_obs;
  std::vector<int> point_begin, point_obs;
  std::vector<int> cross_begin, cross_obs;
  std::vector<int> observation_cross;

  template <int Dc>
  static AssemblyLists build(const std::vector<Observation>& obs, const solve::SchurSystem<Dc>& s) {
    std::vector<int> cam(obs.size()), pt(obs.size()), cross(obs.size());
    for (std::size_t k = 0; k < obs.size(); ++k) {
      cam[k] = s.camera_column(obs[k].camera);
      pt[k] = s.point_column(obs[k].point);
      cross[k] = s.cross_id(obs[k].camera, obs[k].point);
    }
    AssemblyLists l;
    solve::group_by_block(cam, s.free_cameras(), l.camera_begin, l.camera_obs);
    solve::group_by_block(pt, s.free_points(), l.point_begin, l.point_obs);
    solve::group_by_block(cross, s.num_cross(), l.cross_begin, l.cross_obs);
    l.observation_cross = std::move(cross);
    return l;
  }
};

/// Seq and par (the host policies); device policies specialise it (cuda/bundle.cuh).
template <class Policy, class Cam, class Loss, int K>
class BundleEvaluator {
  static_assert(!exec::is_device_policy<Policy>::value,
                "BundleProblem on a device policy: include rayslam/cuda.cuh for exec::Cuda (the compiled "
                "cuda_host::Policy has no bundle adjustment)");

 public:
  static constexpr int Dc = 6 + K;
  using System = solve::SchurSystem<Dc>;
  using Blocks = ObservationBlocks<Dc>;

  explicit BundleEvaluator(const Policy& policy) : policy_(policy) {}

  /// Forget the bound structure (the problem set a new one on a system).
  void unbind() { bound_ = nullptr; }

  /// The cost, and with s the system (filled for the structure s was last bound with).
  template <class IntrinsicsA>
  double evaluate(const BundleInputs<Cam>& in, const Loss& loss, const IntrinsicsA& A, System* s) {
    const std::vector<Observation>& obs = *in.obs;
    if (s && bound_ != s) bind(obs, *s);
    if constexpr (std::is_same<Policy, exec::Seq>::value) {
      if (s) s->clear();
      double F = 0;
      Blocks b;
      for (std::size_t k = 0; k < obs.size(); ++k) {
        const double f = linearize_observation<Cam, Loss, K>(in.at(k), loss, A, in.check_validity, s ? &b : nullptr);
        F += f;
        if (!(f < std::numeric_limits<double>::infinity())) return f;
        if (!s) continue;
        const Observation& o = obs[k];
        s->add_cameras(o.camera, o.camera, b.Hcc);
        s->add_point(o.point, b.Hpp);
        s->add_cross_at(cross_ids_[k], b.Hcp);
        s->add_camera_gradient(o.camera, b.gc);
        s->add_point_gradient(o.point, b.gp);
      }
      return F;
    } else {
      costs_.resize(obs.size());
      exec::for_each_index(policy_, std::ptrdiff_t(obs.size()), [&](std::ptrdiff_t k) {
        costs_[std::size_t(k)] =
            linearize_observation<Cam, Loss, K>(in.at(std::size_t(k)), loss, A, in.check_validity, nullptr);
      });
      double F = 0;
      for (double f : costs_) F += f;
      if (s && F < std::numeric_limits<double>::infinity()) assemble(in, loss, A, *s);
      return F;
    }
  }

 private:
  void bind(const std::vector<Observation>& obs, const System& s) {
    if constexpr (std::is_same<Policy, exec::Seq>::value) {
      cross_ids_.resize(obs.size());
      for (std::size_t k = 0; k < obs.size(); ++k) cross_ids_[k] = s.cross_id(obs[k].camera, obs[k].point);
    } else {
      lists_ = AssemblyLists::build(obs, s);
    }
    bound_ = &s;
  }

  template <class IntrinsicsA>
  void assemble(const BundleInputs<Cam>& in, const Loss& loss, const IntrinsicsA& A, System& s) const {
    const AssemblyLists& l = lists_;
    const int fc = s.free_cameras();
    typename System::CameraBlock* U = s.U_blocks();
    typename System::PointBlock* V = s.V_blocks();
    typename System::CrossBlock* W = s.W_blocks();
    double* g = s.g_data();
    exec::for_each_index(policy_, fc, [&](std::ptrdiff_t a) {
      typename System::CameraBlock Ua = System::CameraBlock::Zero();
      typename System::CameraVec ga = System::CameraVec::Zero();
      Blocks b;
      for (int i = l.camera_begin[std::size_t(a)]; i < l.camera_begin[std::size_t(a) + 1]; ++i) {
        linearize_observation<Cam, Loss, K>(in.at(std::size_t(l.camera_obs[std::size_t(i)])), loss, A,
                                            in.check_validity, &b, camera_parts);
        Ua += b.Hcc, ga += b.gc;
      }
      U[a] = Ua;
      Eigen::Map<typename System::CameraVec>(g + a * Dc) = ga;
    });
    exec::for_each_index(policy_, s.free_points(), [&](std::ptrdiff_t q) {
      Eigen::Matrix3d Vq = Eigen::Matrix3d::Zero();
      Eigen::Vector3d gq = Eigen::Vector3d::Zero();
      for (int w = s.cross_begin(int(q)); w < s.cross_end(int(q)); ++w) W[w].setZero();
      Blocks b;
      for (int i = l.point_begin[std::size_t(q)]; i < l.point_begin[std::size_t(q) + 1]; ++i) {
        const int k = l.point_obs[std::size_t(i)];
        linearize_observation<Cam, Loss, K>(in.at(std::size_t(k)), loss, A, in.check_validity, &b, point_parts);
        Vq += b.Hpp, gq += b.gp;
        if (l.observation_cross[std::size_t(k)] >= 0) W[l.observation_cross[std::size_t(k)]] += b.Hcp;
      }
      V[q] = Vq;
      Eigen::Map<Eigen::Vector3d>(g + fc * Dc + q * 3) = gq;
    });
  }

  Policy policy_;
  const System* bound_ = nullptr;
  std::vector<int> cross_ids_;  // seq: each observation's W block
  AssemblyLists lists_;         // par
  std::vector<double> costs_;
};

}  // namespace ba
}  // namespace rayslam
