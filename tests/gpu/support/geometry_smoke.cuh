#pragma once
/// \file geometry_smoke.cuh
/// One device-callable function that exercises the multi-view geometry per element — the distortion cameras
/// (project with both Jacobians, unproject with its status), two-view triangulation and P3P — and the __global__
/// kernel that maps it over a batch. The host calls the same function, so GPU and CPU can be compared value by value.
#include <cassert>

#include "rayslam/camera/double_sphere.hpp"
#include "rayslam/camera/kannala_brandt.hpp"
#include "rayslam/camera/radial_tangential.hpp"
#include "rayslam/geometry/p3p.hpp"
#include "rayslam/geometry/triangulation.hpp"
#include "rayslam/lie/se3.hpp"  // SE3f and SE3d

namespace rayslam {
namespace cuda_smoke {

constexpr int kGeomIn = 12;    ///< a point p (3), a pose's tangent (6), three offsets (3)
constexpr int kGeomOut = 92;   ///< see evaluate_geometry()

/// The cameras, made (validated) on the host and passed by value.
struct GeometryCameras {
  camera::RadialTangential<float> rt;
  camera::KannalaBrandt<float> kb;
  camera::DoubleSphere<float> ds;
};

template <class Cam>
RAYSLAM_HD inline float* camera_outputs(float* o, const Cam& cam, const Eigen::Vector3f& X) {
  typename Cam::ProjectJacobian J;
  typename Cam::ParamJacobian Jp;
  const Eigen::Vector2f uv = cam.project(X, &J, &Jp);
  for (int i = 0; i < 2; ++i) *o++ = uv[i];
  for (int i = 0; i < J.size(); ++i) *o++ = J.data()[i];
  for (int i = 0; i < 2 * 4; ++i) *o++ = Jp.data()[i];  // the pinhole part (fx fy cx cy) of ∂π/∂params
  for (int i = 0; i < 2; ++i) *o++ = Jp(i, 4);         // and the first distortion parameter's
  Status s = Status::ok;
  const Eigen::Vector3f f = cam.unproject(uv, &s);
  for (int i = 0; i < 3; ++i) *o++ = f[i];
  *o++ = float(int(s));
  return o;
}

RAYSLAM_HD inline void evaluate_geometry(const float* in, float* out, const GeometryCameras& cams) {
  const Eigen::Vector3f p(in[0], in[1], in[2]);
  lie::SE3f::Tangent xi;
  for (int i = 0; i < 6; ++i) xi[i] = in[3 + i];
  float* o = out;
  // Cameras: a point in front, within every model's field of view.
  const Eigen::Vector3f X(p.x(), p.y(), 2.0f + p.z() * p.z());
  o = camera_outputs(o, cams.rt, X);  // 22 each
  o = camera_outputs(o, cams.kb, X);
  o = camera_outputs(o, cams.ds, X);
  // Two-view midpoint: camera 1 at the origin, camera 2 at T_21 = exp(ξ).
  const lie::SE3f T_21 = lie::SE3f::exp(xi);
  const geometry::Triangulated<float> tr =
      geometry::triangulate_midpoint(lie::SE3f(), X.normalized(), T_21.inverse(), T_21.act(X).normalized());
  for (int i = 0; i < 3; ++i) *o++ = tr.X[i];
  *o++ = float(int(tr.status));
  *o++ = tr.parallax;
  // P3P on three points around X seen from T_CW = exp(ξ): the solution nearest the truth. The bearings are made in
  // double (then rounded): float bearings would differ in their last bits between host and device, which an
  // ill-conditioned triple magnifies beyond the comparison's tolerance.
  const lie::SE3d T_d = lie::SE3d::exp(xi.cast<double>());
  Eigen::Vector3f Xw[3], f[3];
  for (int k = 0; k < 3; ++k) {
    Xw[k] = X;
    Xw[k][k] += 0.5f + in[9 + k];
    f[k] = T_d.act(Xw[k].cast<double>()).normalized().cast<float>();
  }
  Eigen::Matrix3f R[4];
  Eigen::Vector3f t[4];
  const int n = geometry::p3p(f, Xw, R, t);
  int best = -1;
  float best_e = 1e30f;
  for (int k = 0; k < n; ++k) {
    const float e = (R[k] - T_21.rotation_matrix()).norm() + (t[k] - T_21.translation()).norm();
    if (e < best_e) best_e = e, best = k;
  }
  // The nearest solution's fit to its own bearings (1 − cos of each angle), not its pose: near P3P's degenerate
  // configurations the pose moves by far more than the bearings' last-bit differences between host and device,
  // while the fit stays at rounding on both.
  *o++ = float(n > 0);
  for (int k = 0; k < 3; ++k)
    *o++ = best >= 0 ? 1.f - (R[best] * Xw[k] + t[best]).normalized().dot(f[k]) : 1.f;
  for (int i = 0; i < 9; ++i) *o++ = 0.f;  // (reserved: keeps the layout)
  // (3·22 + 5 + 13 = 84; the tangent basis of X's bearing fills the rest.)
  Eigen::Vector3f u, w;
  geometry::detail::tangent_basis(X.normalized().eval(), &u, &w);
  for (int i = 0; i < 3; ++i) *o++ = u[i];
  for (int i = 0; i < 3; ++i) *o++ = w[i];
  *o++ = u.dot(w);
  *o++ = u.cross(w).dot(X.normalized());
  assert(o - out == kGeomOut);
}

#ifdef __CUDACC__
__global__ void evaluate_geometry_kernel(const float* in, float* out, int n, GeometryCameras cams) {
  for (int i = blockIdx.x * blockDim.x + threadIdx.x; i < n; i += gridDim.x * blockDim.x) {
    evaluate_geometry(in + i * kGeomIn, out + i * kGeomOut, cams);
  }
}
#endif

}  // namespace cuda_smoke
}  // namespace rayslam
