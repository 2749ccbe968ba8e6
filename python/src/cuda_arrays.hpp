#pragma once
// The CUDA path of the Python module (built when CMake found nvcc: RAYSLAM_PY_CUDA): one cuda_host context per
// device, outputs allocated on the device and returned as torch tensors that own them.
#if RAYSLAM_PY_CUDA
#include <map>
#include <memory>
#include <vector>

#include "arrays.hpp"
#include "rayslam/cuda_host.hpp"

namespace rayslam_py {

/// The context of CUDA device `device` (made on first use; callers hold the GIL).
inline rayslam::cuda_host::Context& cuda_context(int device) {
  static std::map<int, std::unique_ptr<rayslam::cuda_host::Context>> contexts;
  auto& c = contexts[device];
  if (!c) c = std::make_unique<rayslam::cuda_host::Context>(device);
  return *c;
}

inline rayslam::cuda_host::Policy cuda_policy(int device) { return rayslam::cuda_host::Policy(cuda_context(device)); }

/// A new device array on `device`, freed when the returned tensor is.
template <class T>
nb::object new_device_array(int device, std::vector<std::size_t> shape, T** data,
                            nb::dlpack::dtype dtype = nb::dtype<T>()) {
  std::size_t n = 1;
  for (std::size_t s : shape) n *= s;
  void* p = rayslam::cuda_host::device_allocate(cuda_policy(device), (n > 0 ? n : 1) * sizeof(T));
  nb::capsule owner(p, [](void* q) noexcept { rayslam::cuda_host::device_free(q); });
  *data = static_cast<T*>(p);
  return nb::cast(nb::ndarray<nb::pytorch>(p, shape.size(), shape.data(), owner, nullptr, dtype,
                                           nb::device::cuda::value, device));
}

}  // namespace rayslam_py
#endif
