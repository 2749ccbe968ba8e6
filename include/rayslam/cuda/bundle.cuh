#pragma once
/// \file bundle.cuh
/// Bundle adjustment's evaluation under exec::Cuda (ba/bundle_evaluator.hpp's two steps on the device): one thread
/// per observation runs linearize_observation (the seq and par policies' function) and writes its blocks; then one
/// thread per scalar of U, V, W and g sums its block's observations in observation order (AssemblyLists), so every
/// sum is added in seq's order and only the summed system crosses PCIe. The cost's terms come back per observation
/// and are added on the host in seq's order. SchurSolver<Dc, exec::Cuda> forms the reduced camera system on the
/// device (SchurFormer below: the system uploaded, V⁻¹, W·V⁻¹ and S's blocks there) and factorises it on the host.
#include <cstdint>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

#include "rayslam/ba/bundle_evaluator.hpp"
#include "rayslam/ba/observation_blocks.hpp"
#include "rayslam/cuda/runtime.cuh"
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

/// V_q⁻¹ per free point (point_inverse, the host's function); *bad = 1 when one is not positive definite.
template <int Unused = 0>  // (a template: defined in every translation unit that includes it)
__global__ void schur_point_inverse(const Eigen::Matrix3d* V, int points, Eigen::Matrix3d* V_inv, int* bad) {
  const int q = blockIdx.x * blockDim.x + threadIdx.x;
  if (q < points && !solve::point_inverse(V[q], V_inv[q])) atomicExch(bad, 1);
}

/// Y_k = W_k·V_q⁻¹ per cross block k of point q, one thread per entry (i, m); each entry summed over l in order.
template <int Dc>
__global__ void schur_y(const Eigen::Matrix<double, Dc, 3>* W, const Eigen::Matrix3d* V_inv, const int* cross_point,
                        int cross, Eigen::Matrix<double, Dc, 3>* Y) {
  const long long id = blockIdx.x * (long long)blockDim.x + threadIdx.x;
  if (id >= (long long)cross * Dc * 3) return;
  const int k = int(id / (Dc * 3)), e = int(id % (Dc * 3)), i = e % Dc, m = e / Dc;
  const Eigen::Matrix3d& Vi = V_inv[cross_point[k]];
  double acc = 0;
  for (int l = 0; l < 3; ++l) acc += W[k](i, l) * Vi(l, m);
  Y[k](i, m) = acc;
}

/// Block b of S, entry (i, j): U_a (diagonal blocks) + UU_k (camera pairs) − Σ_terms Y_first·W_secondᵀ, the terms in
/// seq's order.
template <int Dc>
__global__ void schur_blocks(const Eigen::Matrix<double, Dc, Dc>* U, const Eigen::Matrix<double, Dc, Dc>* UU,
                             const Eigen::Matrix<double, Dc, 3>* W, const Eigen::Matrix<double, Dc, 3>* Y,
                             const int* block_begin, const int* block_terms, const int* block_camera,
                             const int* block_pair, const int* term_first, const int* term_second, int blocks,
                             Eigen::Matrix<double, Dc, Dc>* S) {
  const long long id = blockIdx.x * (long long)blockDim.x + threadIdx.x;
  if (id >= (long long)blocks * Dc * Dc) return;
  const int b = int(id / (Dc * Dc)), e = int(id % (Dc * Dc)), i = e % Dc, j = e / Dc;
  double acc = 0;
  if (block_camera[b] >= 0) acc += U[block_camera[b]](i, j);
  if (block_pair[b] >= 0) acc += UU[block_pair[b]](i, j);
  for (int t = block_begin[b]; t < block_begin[b + 1]; ++t) {
    const int n = block_terms[t];
    const Eigen::Matrix<double, Dc, 3>& Yf = Y[term_first[n]];
    const Eigen::Matrix<double, Dc, 3>& Ws = W[term_second[n]];
    double p = 0;
    for (int m = 0; m < 3; ++m) p += Yf(i, m) * Ws(j, m);
    acc -= p;
  }
  S[b](i, j) = acc;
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

namespace solve {

/// S's blocks and V⁻¹ on the device: the system's U, V and W (and camera pairs) uploaded, V⁻¹ per point, Y = W·V⁻¹
/// per cross block, then one thread per entry of S summing its block's terms in seq's order (SchurTerms); S and V⁻¹
/// come back for the host's factorisation and solves.
template <int Dc>
class SchurFormer<cuda::Policy, Dc> {
 public:
  using Block = Eigen::Matrix<double, Dc, Dc>;
  using Cross = Eigen::Matrix<double, Dc, 3>;
  explicit SchurFormer(const cuda::Policy& policy) : policy_(policy) {}

  void analyze(const SchurSystem<Dc>&, const SchurTerms& t) {
    cuda::with_host_views(policy_, [&](cuda::Context& ctx) {
      const cudaStream_t st = ctx.stream();
      block_begin_.upload(t.block_begin, st), block_terms_.upload(t.block_terms, st);
      block_camera_.upload(t.block_camera, st), block_pair_.upload(t.block_pair, st);
      term_first_.upload(t.term_first, st), term_second_.upload(t.term_second, st);
      cross_point_.upload(t.cross_point, st);
    });
  }

  bool form(const SchurSystem<Dc>& s, const SchurTerms& t, std::vector<Eigen::Matrix3d>& V_inv,
            std::vector<Block>& blocks) {
    const int fc = s.free_cameras(), fp = s.free_points(), nw = s.num_cross(), nb = int(t.block_camera.size());
    const int pairs = s.num_camera_pairs();
    V_inv.resize(std::size_t(fp));
    blocks.resize(std::size_t(nb));
    int bad = 0;
    cuda::with_host_views(policy_, [&](cuda::Context& ctx) {
      const cudaStream_t st = ctx.stream();
      U_.upload(&s.U(0), std::size_t(fc), st);
      V_.upload(fp ? &s.V(0) : nullptr, std::size_t(fp), st);
      W_.upload(nw ? &s.W(0) : nullptr, std::size_t(nw), st);
      std::vector<Block> uu(static_cast<std::size_t>(pairs));
      for (int k = 0; k < pairs; ++k) uu[std::size_t(k)] = s.UU(k);
      UU_.upload(uu, st);
      int* bad_d = bad_.reserve(1);
      RAYSLAM_CUDA_CHECK(cudaMemsetAsync(bad_d, 0, sizeof(int), st));
      Eigen::Matrix3d* Vi = V_inv_.reserve(std::size_t(fp) + 1);
      Cross* Y = Y_.reserve(std::size_t(nw) + 1);
      Block* S = S_.reserve(std::size_t(nb) + 1);
      if (fp > 0) {
        cuda::kernels::schur_point_inverse<><<<cuda::blocks_for(fp), cuda::kThreads, 0, st>>>(V_.data(), fp, Vi, bad_d);
        RAYSLAM_CUDA_CHECK_LAUNCH("schur_point_inverse kernel");
      }
      if (nw > 0) {
        cuda::kernels::schur_y<Dc><<<cuda::blocks_for((long long)nw * Dc * 3), cuda::kThreads, 0, st>>>(
            W_.data(), Vi, cross_point_.data(), nw, Y);
        RAYSLAM_CUDA_CHECK_LAUNCH("schur_y kernel");
      }
      if (nb > 0) {
        cuda::kernels::schur_blocks<Dc><<<cuda::blocks_for((long long)nb * Dc * Dc), cuda::kThreads, 0, st>>>(
            U_.data(), UU_.data(), W_.data(), Y, block_begin_.data(), block_terms_.data(), block_camera_.data(),
            block_pair_.data(), term_first_.data(), term_second_.data(), nb, S);
        RAYSLAM_CUDA_CHECK_LAUNCH("schur_blocks kernel");
      }
      ctx.download(&bad, bad_d, 1);
      ctx.download(V_inv.data(), Vi, std::size_t(fp));
      ctx.download(blocks.data(), S, std::size_t(nb));
      ctx.synchronize();  // uu is freed on return
    });
    return bad == 0;
  }

 private:
  cuda::Policy policy_;
  cuda::DeviceBuffer<int> block_begin_, block_terms_, block_camera_, block_pair_, term_first_, term_second_,
      cross_point_, bad_;
  cuda::DeviceBuffer<Block> U_, UU_, S_;
  cuda::DeviceBuffer<Eigen::Matrix3d> V_, V_inv_;
  cuda::DeviceBuffer<Cross> W_, Y_;
};

}  // namespace solve
}  // namespace rayslam
