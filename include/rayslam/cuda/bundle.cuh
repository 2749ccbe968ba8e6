#pragma once
/// \file bundle.cuh
/// Bundle adjustment's evaluation under exec::Cuda (ba/bundle_evaluator.hpp's two steps on the device): one thread
/// per observation runs linearize_observation (the seq and par policies' function) and writes its blocks; then one
/// thread per scalar of U, V, W and g sums its block's observations in observation order (AssemblyLists), so every
/// sum is added in seq's order and only the summed system crosses PCIe. The cost's terms come back per observation
/// and are added on the host in seq's order. SchurSolver<Dc, exec::Cuda> forms the reduced camera system on the
/// device (cuda/schur_former.cuh) and factorises it on the host, or on the device with LinearSolverKind::dense.
#include <cstdint>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

#include "rayslam/ba/bundle_evaluator.hpp"
#include "rayslam/ba/observation_blocks.hpp"
#include "rayslam/cuda/runtime.cuh"
#include "rayslam/cuda/schur_former.cuh"
#include "rayslam/solve/schur_solver.hpp"
#include "rayslam/solve/schur_system.hpp"

namespace rayslam {
namespace cuda {

/// One observation as the kernels read it.
struct BundleObservation {
  int pose, model, sensor, point;
  double u, v, weight;
};

/// The evaluation's inputs in device memory (views of the evaluator's buffers).
template <class Cam>
struct BundleDeviceInputs {
  const BundleObservation* obs = nullptr;
  long long count = 0;
  const Eigen::Matrix3d* R = nullptr;
  const Eigen::Vector3d* t = nullptr;
  const Eigen::Matrix3d* R_CB = nullptr;  ///< nullptr: no rig
  const Eigen::Vector3d* t_CB = nullptr;
  const Cam* cameras = nullptr;
  const Eigen::Vector3d* X = nullptr;
  bool check_validity = true;
};

namespace kernels {

/// Sums one scalar of a block (`field` of each listed record) in list order: out = ((0 + f_k1) + f_k2) + …,
/// the order in which seq adds them.
template <class Record, class Field>
__device__ inline double sum_listed(const Record* records, const int* list, int begin, int end, int e, Field field) {
  double acc = 0;
  for (int i = begin; i < end; ++i) acc += field(records[list[i]])[e];
  return acc;
}

template <class Cam, class Loss, int K, class IntrinsicsA>
__global__ void bundle_observations(BundleDeviceInputs<Cam> in, Loss loss, IntrinsicsA A, double* cost,
                                    ba::ObservationBlocks<6 + K>* blocks) {
  const long long k = blockIdx.x * (long long)blockDim.x + threadIdx.x;
  if (k >= in.count) return;
  const BundleObservation o = in.obs[k];
  ba::ObservationInput<Cam> x;
  x.R = in.R + o.pose;
  x.t = in.t + o.pose;
  if (in.R_CB) x.R_CB = in.R_CB + o.sensor, x.t_CB = in.t_CB + o.sensor;
  x.cam = in.cameras + o.model;
  x.X = in.X + o.point;
  x.uv = Eigen::Vector2d(o.u, o.v);
  x.weight = o.weight;
  cost[k] = ba::linearize_observation<Cam, Loss, K>(x, loss, A, in.check_validity, blocks ? blocks + k : nullptr);
}

/// Thread (b, e): out[b·n + e] = Σ field_e over block b's listed records (list order). `Part` picks the field and
/// where its sum goes: part(record) → pointer to the field's first scalar, part.n its size.
template <class Record, class Part>
__global__ void bundle_sum(const Record* records, const int* begin, const int* list, int blocks, Part part) {
  const long long id = blockIdx.x * (long long)blockDim.x + threadIdx.x;
  if (id >= (long long)blocks * part.n) return;
  const int b = int(id / part.n), e = int(id % part.n);
  part.out(b, e) = sum_listed(records, list, begin[b], begin[b + 1], e, part);
}

}  // namespace kernels

namespace bundle_parts {
// A block field of ObservationBlocks<Dc> and where its per-block sums are written.
template <int Dc>
struct CameraHessian {
  static constexpr int n = Dc * Dc;
  double* U;
  __device__ const double* operator()(const ba::ObservationBlocks<Dc>& r) const { return r.Hcc.data(); }
  __device__ double& out(int a, int e) const { return U[(long long)a * n + e]; }
};
template <int Dc>
struct CameraGradient {
  static constexpr int n = Dc;
  double* g;
  __device__ const double* operator()(const ba::ObservationBlocks<Dc>& r) const { return r.gc.data(); }
  __device__ double& out(int a, int e) const { return g[(long long)a * Dc + e]; }
};
template <int Dc>
struct PointHessian {
  static constexpr int n = 9;
  double* V;
  __device__ const double* operator()(const ba::ObservationBlocks<Dc>& r) const { return r.Hpp.data(); }
  __device__ double& out(int q, int e) const { return V[(long long)q * 9 + e]; }
};
template <int Dc>
struct PointGradient {
  static constexpr int n = 3;
  double* g;  ///< the gradient's point part
  __device__ const double* operator()(const ba::ObservationBlocks<Dc>& r) const { return r.gp.data(); }
  __device__ double& out(int q, int e) const { return g[(long long)q * 3 + e]; }
};
template <int Dc>
struct CrossHessian {
  static constexpr int n = Dc * 3;
  double* W;
  __device__ const double* operator()(const ba::ObservationBlocks<Dc>& r) const { return r.Hcp.data(); }
  __device__ double& out(int w, int e) const { return W[(long long)w * n + e]; }
};
}  // namespace bundle_parts

}  // namespace cuda

namespace ba {

template <class Cam, class Loss, int K>
class BundleEvaluator<cuda::Policy, Cam, Loss, K> {
  static_assert(std::is_trivially_copyable<Cam>::value, "BundleProblem on exec::Cuda: the camera model is copied "
                                                        "to the device as bytes and must be trivially copyable");
  static_assert(std::is_trivially_copyable<Loss>::value, "BundleProblem on exec::Cuda: the loss is a kernel "
                                                         "argument and must be trivially copyable");

 public:
  static constexpr int Dc = 6 + K;
  using System = solve::SchurSystem<Dc>;
  using Blocks = ObservationBlocks<Dc>;

  explicit BundleEvaluator(const cuda::Policy& policy) : policy_(policy) {}

  void unbind() { bound_ = nullptr; }

  template <class IntrinsicsA>
  double evaluate(const BundleInputs<Cam>& in, const Loss& loss, const IntrinsicsA& A, System* s) {
    const std::vector<Observation>& obs = *in.obs;
    const long long n = (long long)obs.size();
    costs_.resize(obs.size());
    cuda::with_host_views(policy_, [&](cuda::Context& ctx) {
      const cudaStream_t st = ctx.stream();
      if (obs_count_ != n || obs_sensors_ != in.sensors) upload_observations(obs, in.sensors, st);
      if (s && bound_ != s) bind(obs, *s, st);
      R_.upload(*in.R, st), t_.upload(*in.t, st);
      if (in.rig()) R_CB_.upload(*in.R_CB, st), t_CB_.upload(*in.t_CB, st);
      cams_.upload(*in.cameras, st);
      X_.upload(*in.X, st);
      cuda::BundleDeviceInputs<Cam> d;
      d.obs = obs_.data(), d.count = n;
      d.R = R_.data(), d.t = t_.data();
      if (in.rig()) d.R_CB = R_CB_.data(), d.t_CB = t_CB_.data();
      d.cameras = cams_.data();
      d.X = X_.data();
      d.check_validity = in.check_validity;
      double* cost = cost_d_.reserve(std::size_t(n) + 1);
      Blocks* blocks = s ? blocks_.reserve(std::size_t(n) + 1) : nullptr;
      if (n > 0) {
        cuda::kernels::bundle_observations<Cam, Loss, K, IntrinsicsA>
            <<<cuda::blocks_for(n), cuda::kThreads, 0, st>>>(d, loss, A, cost, blocks);
        RAYSLAM_CUDA_CHECK_LAUNCH("bundle_observations kernel");
      }
      ctx.download(costs_.data(), cost, std::size_t(n));
      if (s) sum_blocks(ctx, *s);
    });
    double F = 0;
    for (double f : costs_) F += f;
    return F;
  }

 private:
  void upload_observations(const std::vector<Observation>& obs, std::size_t sensors, cudaStream_t st) {
    std::vector<cuda::BundleObservation> h(obs.size());
    for (std::size_t k = 0; k < obs.size(); ++k) {
      const Observation& o = obs[k];
      h[k] = {o.camera, int(std::size_t(o.camera) * sensors + std::size_t(o.sensor)), o.sensor, o.point, o.uv.x(),
              o.uv.y(), o.weight};
    }
    obs_.upload(h, st);
    RAYSLAM_CUDA_CHECK(cudaStreamSynchronize(st));  // h is freed on return
    obs_count_ = (long long)obs.size(), obs_sensors_ = sensors;
  }

  void bind(const std::vector<Observation>& obs, const System& s, cudaStream_t st) {
    lists_ = AssemblyLists::build(obs, s);  // kept alive until the next bind: the uploads read it asynchronously
    camera_begin_.upload(lists_.camera_begin, st), camera_obs_.upload(lists_.camera_obs, st);
    point_begin_.upload(lists_.point_begin, st), point_obs_.upload(lists_.point_obs, st);
    cross_begin_.upload(lists_.cross_begin, st), cross_obs_.upload(lists_.cross_obs, st);
    bound_ = &s;
  }

  void sum_blocks(cuda::Context& ctx, System& s) {
    const cudaStream_t st = ctx.stream();
    const int fc = s.free_cameras(), fp = s.free_points(), nw = s.num_cross();
    double* U = U_d_.reserve(std::size_t(fc) * Dc * Dc + 1);
    double* V = V_d_.reserve(std::size_t(fp) * 9 + 1);
    double* W = W_d_.reserve(std::size_t(nw) * Dc * 3 + 1);
    double* g = g_d_.reserve(std::size_t(s.dim()) + 1);
    const Blocks* r = blocks_.data();
    auto launch = [&](const int* begin, const int* list, int blocks, auto part, const char* what) {
      const long long total = (long long)blocks * part.n;
      if (total == 0) return;
      cuda::kernels::bundle_sum<<<cuda::blocks_for(total), cuda::kThreads, 0, st>>>(r, begin, list, blocks, part);
      RAYSLAM_CUDA_CHECK_LAUNCH(what);
    };
    launch(camera_begin_.data(), camera_obs_.data(), fc, cuda::bundle_parts::CameraHessian<Dc>{U}, "bundle_sum U");
    launch(camera_begin_.data(), camera_obs_.data(), fc, cuda::bundle_parts::CameraGradient<Dc>{g}, "bundle_sum g_c");
    launch(point_begin_.data(), point_obs_.data(), fp, cuda::bundle_parts::PointHessian<Dc>{V}, "bundle_sum V");
    launch(point_begin_.data(), point_obs_.data(), fp, cuda::bundle_parts::PointGradient<Dc>{g + std::size_t(fc) * Dc},
           "bundle_sum g_p");
    launch(cross_begin_.data(), cross_obs_.data(), nw, cuda::bundle_parts::CrossHessian<Dc>{W}, "bundle_sum W");
    static_assert(sizeof(typename System::CameraBlock) == sizeof(double) * Dc * Dc &&
                      sizeof(typename System::PointBlock) == sizeof(double) * 9 &&
                      sizeof(typename System::CrossBlock) == sizeof(double) * Dc * 3,
                  "SchurSystem blocks must be packed column-major doubles");
    ctx.download(s.U_blocks()->data(), U, std::size_t(fc) * Dc * Dc);
    ctx.download(s.V_blocks()->data(), V, std::size_t(fp) * 9);
    ctx.download(s.W_blocks()->data(), W, std::size_t(nw) * Dc * 3);
    ctx.download(s.g_data(), g, std::size_t(s.dim()));
  }

  cuda::Policy policy_;
  const System* bound_ = nullptr;
  long long obs_count_ = -1;
  std::size_t obs_sensors_ = 0;
  AssemblyLists lists_;
  std::vector<double> costs_;
  cuda::DeviceBuffer<cuda::BundleObservation> obs_;
  cuda::DeviceBuffer<int> camera_begin_, camera_obs_, point_begin_, point_obs_, cross_begin_, cross_obs_;
  cuda::DeviceBuffer<Eigen::Matrix3d> R_, R_CB_;
  cuda::DeviceBuffer<Eigen::Vector3d> t_, t_CB_, X_;
  cuda::DeviceBuffer<Cam> cams_;
  cuda::DeviceBuffer<double> cost_d_, U_d_, V_d_, W_d_, g_d_;
  cuda::DeviceBuffer<Blocks> blocks_;
};

}  // namespace ba

}  // namespace rayslam
