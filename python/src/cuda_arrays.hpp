#pragma once
// The CUDA path of the Python module (built when CMake found nvcc: RAYSLAM_PY_CUDA): one cuda_host context per
// device, outputs allocated on the device by torch and returned as torch tensors.
#if RAYSLAM_PY_CUDA
#include <cstdint>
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

/// torch's name of a dtype the outputs use, or nullptr.
inline const char* torch_dtype_name(nb::dlpack::dtype d) {
  if (d == nb::dtype<bool>()) return "bool";
  if (d == nb::dtype<float>()) return "float32";
  if (d == nb::dtype<double>()) return "float64";
  if (d == nb::dtype<std::int64_t>()) return "int64";
  if (d == nb::dtype<std::int32_t>()) return "int32";
  if (d == nb::dtype<std::uint8_t>()) return "uint8";
  return nullptr;
}

/// A new tensor on CUDA device `device` (callers hold the GIL). It comes from torch's caching allocator
/// (torch.empty): no cudaMalloc per call, and no cudaFree — which waits for the whole device — when the tensor is
/// freed. torch hands such memory out in the order of its current stream, so every caller allocates its outputs
/// *before* its entry synchronisation (cuda_host::device_synchronize waits for that stream's pending work, including
/// any that still used the memory) and returns after its kernels are done. Without torch (another DLPack producer)
/// the memory is cudaMalloc'ed and owned by the returned array.
template <class T>
nb::object new_device_array(int device, const std::vector<std::size_t>& shape, T** data,
                            nb::dlpack::dtype dtype = nb::dtype<T>()) {
  const char* name = torch_dtype_name(dtype);
  nb::object torch;
  if (name) {
    try {
      torch = nb::module_::import_("torch");
    } catch (const nb::python_error&) {
    }
  }
  if (torch.is_valid()) {
    nb::list dims;
    for (std::size_t s : shape) dims.append(s);
    nb::object t = torch.attr("empty")(nb::tuple(dims), nb::arg("dtype") = torch.attr(name),
                                       nb::arg("device") = torch.attr("device")("cuda", device));
    *data = reinterpret_cast<T*>(nb::cast<std::uintptr_t>(t.attr("data_ptr")()));
    return t;
  }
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
