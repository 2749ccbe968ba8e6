// Runs support/foundation_smoke.cuh (groups, cameras, a loss) and support/geometry_smoke.cuh (distortion cameras,
// triangulation, P3P) on the GPU and compares every output with the same functions on the CPU.
// Exit code 77 (reported by CTest as skipped) when there is no CUDA device.
#include <cuda_runtime.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "foundation_smoke.cuh"
#include "geometry_smoke.cuh"

using namespace rayslam::cuda_smoke;

#define CUDA_OK(call)                                                                   \
  do {                                                                                  \
    cudaError_t e_ = (call);                                                            \
    if (e_ != cudaSuccess) {                                                            \
      std::fprintf(stderr, "%s failed: %s\n", #call, cudaGetErrorString(e_));           \
      return 1;                                                                         \
    }                                                                                   \
  } while (0)

/// Runs `launch(din, dout)` on the inputs and compares the device outputs with `cpu` (same layout). Float tolerance:
/// |gpu − cpu| ≤ 1e-4·max(1, |cpu|) (device fma contraction and libm differ in the last bits). Returns 0 when all match.
template <class Launch>
int compare(const char* what, const std::vector<float>& in, const std::vector<float>& cpu, int n, Launch launch) {
  std::vector<float> gpu(cpu.size());
  float *din = nullptr, *dout = nullptr;
  CUDA_OK(cudaMalloc(&din, in.size() * sizeof(float)));
  CUDA_OK(cudaMalloc(&dout, gpu.size() * sizeof(float)));
  CUDA_OK(cudaMemcpy(din, in.data(), in.size() * sizeof(float), cudaMemcpyHostToDevice));
  launch(din, dout);
  CUDA_OK(cudaGetLastError());
  CUDA_OK(cudaDeviceSynchronize());
  CUDA_OK(cudaMemcpy(gpu.data(), dout, gpu.size() * sizeof(float), cudaMemcpyDeviceToHost));
  CUDA_OK(cudaFree(din));
  CUDA_OK(cudaFree(dout));
  double worst = 0.0;
  int worst_i = -1, bad = 0;
  for (size_t k = 0; k < cpu.size(); ++k) {
    const double e = std::abs(double(gpu[k]) - double(cpu[k])) / std::max(1.0, std::abs(double(cpu[k])));
    if (!(e <= 1e-4) && !(std::isnan(gpu[k]) && std::isnan(cpu[k])) && ++bad <= 10)
      std::printf("%s: element %d, output %d: CPU %.9g, GPU %.9g\n", what, int(k) / (int(cpu.size()) / n),
                  int(k) % (int(cpu.size()) / n), double(cpu[k]), double(gpu[k]));
    if (e > worst) {
      worst = e;
      worst_i = int(k);
    }
  }
  std::printf("%s: elements: %d, outputs per element: %d, max relative difference GPU vs CPU: %.3g (at %d), "
              "mismatches: %d\n", what, n, int(cpu.size()) / n, worst, worst_i, bad);
  return bad == 0 ? 0 : 1;
}

int main() {
  int count = 0;
  if (cudaGetDeviceCount(&count) != cudaSuccess || count == 0) {
    std::printf("SKIPPED: no CUDA device\n");
    return 77;
  }
  cudaDeviceProp prop;
  CUDA_OK(cudaGetDeviceProperties(&prop, 0));
  std::printf("device: %s (sm_%d%d)\n", prop.name, prop.major, prop.minor);

  const int n = 1 << 14;
  std::vector<float> in(n * kIn), cpu(n * kOut);
  std::mt19937_64 rng(2026);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  for (int i = 0; i < n; ++i) {
    float* x = &in[i * kIn];
    // Regimes: generic, θ = 0, θ tiny, θ near π, σ = 0.
    const int regime = i % 5;
    Eigen::Vector3f axis(u(rng), u(rng), u(rng));
    axis.normalize();
    float theta = 1.5f * (u(rng) + 1.f);
    if (regime == 1) theta = 0.f;
    if (regime == 2) theta = 1e-6f * (u(rng) + 1.f);
    if (regime == 3) theta = 3.14159f;
    for (int k = 0; k < 3; ++k) x[k] = 2.f * u(rng);
    for (int k = 0; k < 3; ++k) x[3 + k] = theta * axis[k];
    x[6] = regime == 4 ? 0.f : u(rng);
    for (int k = 0; k < 3; ++k) x[7 + k] = 2.f * u(rng);
  }
  for (int i = 0; i < n; ++i) evaluate(&in[i * kIn], &cpu[i * kOut]);

  int failed = compare("foundation", in, cpu, n, [&](const float* din, float* dout) {
    evaluate_kernel<<<(n + 255) / 256, 256>>>(din, dout, n);
  });

  // The geometry: points, poses and offsets in their working ranges; the cameras made on the host.
  GeometryCameras cams;
  cams.rt = rayslam::camera::RadialTangential<float>::make(458.654f, 457.296f, 367.215f, 248.375f, -0.28340811f,
                                                           0.07395907f, 0.00019359f, 1.76187114e-05f, 0.f, 752, 480);
  cams.kb = rayslam::camera::KannalaBrandt<float>::make(190.978f, 190.973f, 254.932f, 256.897f, 0.00348238f,
                                                        0.000715034f, -0.00205939f, 0.000202937f, 512, 512);
  cams.ds = rayslam::camera::DoubleSphere<float>::make(156.9f, 156.9f, 254.7f, 256.8f, -0.18f, 0.59f, 512, 512);
  std::vector<float> gin(n * kGeomIn), gcpu(n * kGeomOut);
  std::uniform_real_distribution<float> small(-0.3f, 0.3f);
  for (int i = 0; i < n; ++i) {
    float* x = &gin[i * kGeomIn];
    for (int k = 0; k < 3; ++k) x[k] = 0.8f * u(rng);
    for (int k = 0; k < 6; ++k) x[3 + k] = small(rng);  // T_21 = exp(ξ): up to 30°
    // A baseline of 0.2–0.5 m: the midpoint of nearly parallel rays moves far for a last-bit difference.
    Eigen::Vector3f b(x[3], x[4], x[5]);
    b = (0.2f + 0.3f * 0.5f * (u(rng) + 1.f)) * b.normalized();
    for (int k = 0; k < 3; ++k) x[3 + k] = b[k];
    for (int k = 0; k < 3; ++k) x[9 + k] = 0.5f * (u(rng) + 1.f);
  }
  for (int i = 0; i < n; ++i) evaluate_geometry(&gin[i * kGeomIn], &gcpu[i * kGeomOut], cams);
  failed |= compare("geometry", gin, gcpu, n, [&](const float* din, float* dout) {
    evaluate_geometry_kernel<<<(n + 255) / 256, 256>>>(din, dout, n, cams);
  });
  return failed;
}
