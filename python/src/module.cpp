// The extension module rayslam._rayslam: Lie groups, MASt3R-SLAM's kernels, pose graphs and trajectory errors.
// rayslam::Error (bad input found by the C++ checks) reaches Python as ValueError.
#include <cstdint>

#include "arrays.hpp"
#include "rayslam/core/error.hpp"
#if RAYSLAM_PY_CUDA
#include "rayslam/cuda_host.hpp"
#endif

namespace rayslam_py {
void bind_lie(nb::module_& m);
void bind_mast3r(nb::module_& m);
void bind_tools(nb::module_& m);
void bind_system(nb::module_& m);
}  // namespace rayslam_py

NB_MODULE(_rayslam, m) {
  namespace nb = nanobind;
  m.doc() = "rayslam's C++ engine: batched Lie groups, MASt3R-SLAM's matching and backend kernels, pose graphs, ATE";
  nb::register_exception_translator([](const std::exception_ptr& p, void*) {
    try {
      std::rethrow_exception(p);
    } catch (const rayslam::Error& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    }
  });
  m.def(
      "_data_pointer", [](const rayslam_py::In& a) { return reinterpret_cast<std::uintptr_t>(a.data()); },
      nb::arg("a"),
      "The address the C++ side reads for array a (a test hook: equal to the caller's data pointer means no copy).");
  m.def(
      "cuda_available",
      [] {
#if RAYSLAM_PY_CUDA
        return rayslam::cuda_host::device_available();
#else
        return false;
#endif
      },
      "True when this build has the CUDA path and a CUDA device can be used: CUDA tensors then run on their device.");
  rayslam_py::bind_lie(m);
  rayslam_py::bind_mast3r(m);
  rayslam_py::bind_tools(m);
  rayslam_py::bind_system(m);
}
