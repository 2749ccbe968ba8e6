// Runs support/foundation_smoke.cuh on the GPU and compares every output with the same function on the CPU.
// Exit code 77 (reported by CTest as skipped) when there is no CUDA device.
#include <cuda_runtime.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "foundation_smoke.cuh"

using namespace rayslam::cuda_smoke;

#define CUDA_OK(call)                                                                   \
  do {                                                                                  \
    cudaError_t e_ = (call);                                                            \
    if (e_ != cudaSuccess) {                                                            \
      std::fprintf(stderr, "%s failed: %s\n", #call, cudaGetErrorString(e_));           \
      return 1;                                                                         \
    }                                                                                   \
  } while (0)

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
  std::vector<float> in(n * kIn), cpu(n * kOut), gpu(n * kOut);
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

  float *din = nullptr, *dout = nullptr;
  CUDA_OK(cudaMalloc(&din, in.size() * sizeof(float)));
  CUDA_OK(cudaMalloc(&dout, gpu.size() * sizeof(float)));
  CUDA_OK(cudaMemcpy(din, in.data(), in.size() * sizeof(float), cudaMemcpyHostToDevice));
  evaluate_kernel<<<(n + 255) / 256, 256>>>(din, dout, n);
  CUDA_OK(cudaGetLastError());
  CUDA_OK(cudaDeviceSynchronize());
  CUDA_OK(cudaMemcpy(gpu.data(), dout, gpu.size() * sizeof(float), cudaMemcpyDeviceToHost));
  CUDA_OK(cudaFree(din));
  CUDA_OK(cudaFree(dout));

  // Float tolerance: |gpu − cpu| ≤ 1e-4·max(1, |cpu|) (device fma contraction and libm differ in the last bits).
  double worst = 0.0;
  int worst_i = -1, bad = 0;
  for (size_t k = 0; k < cpu.size(); ++k) {
    const double e = std::abs(double(gpu[k]) - double(cpu[k])) / std::max(1.0, std::abs(double(cpu[k])));
    if (!(e <= 1e-4) && !(std::isnan(gpu[k]) && std::isnan(cpu[k]))) ++bad;
    if (e > worst) {
      worst = e;
      worst_i = int(k);
    }
  }
  std::printf("elements: %d, outputs per element: %d, max relative difference GPU vs CPU: %.3g (at %d), "
              "mismatches: %d\n", n, kOut, worst, worst_i, bad);
  return bad == 0 ? 0 : 1;
}
