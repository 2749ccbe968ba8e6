#pragma once
/// \file foundation_smoke.cuh
/// One device-callable function that exercises the foundation per element — Sim3/SE3/SO3 exp, log, act and their
/// Jacobians, both camera models, a robust weight — and the __global__ kernel that maps it over a batch. The host
/// calls the same function, so the GPU and CPU numbers can be compared value by value.
#include "rayslam/rayslam.hpp"

namespace rayslam {
namespace cuda_smoke {

constexpr int kIn = 10;    ///< ξ (7, Sim3 tangent) and a point p (3)
constexpr int kOut = 175;  ///< see evaluate()

template <class T, int N>
RAYSLAM_HD inline float* put(float* o, const T& m) {
  for (int i = 0; i < N; ++i) o[i] = static_cast<float>(m.data()[i]);
  return o + N;
}

RAYSLAM_HD inline void evaluate(const float* in, float* out) {
  using lie::SE3f;
  using lie::Sim3f;
  using lie::SO3f;
  Sim3f::Tangent xi;
  for (int i = 0; i < 7; ++i) xi[i] = in[i];
  const Eigen::Vector3f p(in[7], in[8], in[9]);
  float* o = out;

  Sim3f::Jacobian Jl;
  const Sim3f T = Sim3f::exp(xi, &Jl);
  o = put<Sim3f, 8>(o, T);
  o = put<Sim3f::Jacobian, 49>(o, Jl);
  Sim3f::Jacobian Jli;
  o = put<Sim3f::Tangent, 7>(o, T.log(&Jli));
  Sim3f::ActJacobian Ja;
  o = put<Eigen::Vector3f, 3>(o, T.act(p, &Ja));
  o = put<Sim3f::ActJacobian, 21>(o, Ja);

  const SE3f E = SE3f::exp(xi.head<6>());
  o = put<SE3f, 7>(o, E);
  o = put<SE3f::Tangent, 6>(o, E.log());
  o = put<SO3f, 4>(o, SO3f::exp(xi.segment<3>(3)));

  camera::Pinhole<float> pin;
  pin.fx = 500.f;
  pin.fy = 480.f;
  pin.cx = 255.5f;
  pin.cy = 191.5f;
  pin.width = 512;
  pin.height = 384;
  const Eigen::Vector3f pc(p.x(), p.y(), 2.0f + p.z() * p.z());
  camera::Pinhole<float>::ProjectJacobian Jp;
  o = put<Eigen::Vector2f, 2>(o, pin.project(pc, &Jp));
  o = put<camera::Pinhole<float>::ProjectJacobian, 6>(o, Jp);
  camera::CentralRay<float> ray;
  camera::CentralRay<float>::ProjectJacobian Jr;
  o = put<Eigen::Vector3f, 3>(o, ray.project(pc, &Jr));
  o = put<camera::CentralRay<float>::ProjectJacobian, 9>(o, Jr);
  *o++ = robust::Huber<float>{}.weight(p.squaredNorm());
  o = put<Sim3f::Jacobian, 49>(o, Jli);
}

#ifdef __CUDACC__
__global__ void evaluate_kernel(const float* in, float* out, int n) {
  for (int i = blockIdx.x * blockDim.x + threadIdx.x; i < n; i += gridDim.x * blockDim.x) {
    evaluate(in + i * kIn, out + i * kOut);
  }
}
#endif

}  // namespace cuda_smoke
}  // namespace rayslam
