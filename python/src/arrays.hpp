#pragma once
// Array arguments of the Python module: nanobind ndarrays (NumPy, PyTorch and anything with DLPack) viewed in place,
// checked with messages that name the function, the argument, what was expected and what came; outputs that own
// their memory.
#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>

namespace rayslam_py {

namespace nb = nanobind;

using In = nb::ndarray<nb::ro>;  ///< any array, read in place
using InOut = nb::ndarray<>;     ///< any writable array, updated in place
using Out = nb::ndarray<nb::numpy>;

enum class Kind { f16, f32, f64, i32, i64, boolean, other };

inline Kind kind_of(nb::dlpack::dtype d) {
  using C = nb::dlpack::dtype_code;
  if (d.lanes != 1) return Kind::other;
  if (d.code == std::uint8_t(C::Float) && d.bits == 16) return Kind::f16;
  if (d.code == std::uint8_t(C::Float) && d.bits == 32) return Kind::f32;
  if (d.code == std::uint8_t(C::Float) && d.bits == 64) return Kind::f64;
  if (d.code == std::uint8_t(C::Int) && d.bits == 32) return Kind::i32;
  if (d.code == std::uint8_t(C::Int) && d.bits == 64) return Kind::i64;
  if (d.code == std::uint8_t(C::Bool) && d.bits == 8) return Kind::boolean;
  return Kind::other;
}

inline const char* name_of(Kind k) {
  switch (k) {
    case Kind::f16: return "float16";
    case Kind::f32: return "float32";
    case Kind::f64: return "float64";
    case Kind::i32: return "int32";
    case Kind::i64: return "int64";
    case Kind::boolean: return "bool";
    case Kind::other: break;
  }
  return "an unsupported dtype";
}

template <class A>
std::string dtype_string(const A& a) {
  const Kind k = kind_of(a.dtype());
  if (k != Kind::other) return name_of(k);
  std::ostringstream os;
  os << "dtype (code " << int(a.dtype().code) << ", " << int(a.dtype().bits) << " bits)";
  return os.str();
}

template <class A>
std::string shape_string(const A& a) {
  std::ostringstream os;
  os << "(";
  for (std::size_t d = 0; d < a.ndim(); ++d) os << (d ? ", " : "") << a.shape(d);
  if (a.ndim() == 1) os << ",";
  os << ")";
  return os.str();
}

/// One argument under check: fn and arg name the messages.
template <class A>
struct Arg {
  const char* fn;
  const char* name;
  const A& a;

  Kind kind() const { return kind_of(a.dtype()); }

  [[noreturn]] void value_error(const std::string& what) const {
    throw nb::value_error((std::string(fn) + ": argument '" + name + "' " + what).c_str());
  }
  [[noreturn]] void type_error(const std::string& what) const {
    throw nb::type_error((std::string(fn) + ": argument '" + name + "' " + what).c_str());
  }

  /// Host memory (kDLCPU or CUDA-pinned host memory), for arguments the host reads.
  const Arg& cpu() const {
    if (a.device_type() != nb::device::cpu::value && a.device_type() != nb::device::cuda_host::value) {
      std::ostringstream os;
      os << "is on device type " << a.device_type() << " (id " << a.device_id()
         << "), expected a CPU array (this argument is read on the host)";
      value_error(os.str());
    }
    return *this;
  }
  const Arg& dtype(std::initializer_list<Kind> allowed) const {
    for (Kind k : allowed)
      if (kind() == k) return *this;
    std::ostringstream os;
    os << "has dtype " << dtype_string(a) << ", expected ";
    std::size_t i = 0;
    for (Kind k : allowed) os << (i++ ? (i == allowed.size() ? " or " : ", ") : "") << name_of(k);
    type_error(os.str());
  }
  /// The exact shape; -1 = any extent. `pattern` spells the expected shape in the reference's names, e.g. "(N, HW, 3)".
  const Arg& shape(std::initializer_list<long long> want, const char* pattern) const {
    bool ok = a.ndim() == want.size();
    std::size_t d = 0;
    for (long long w : want) {
      if (!ok) break;
      ok = w < 0 || (long long)a.shape(d) == w;
      ++d;
    }
    if (!ok) {
      std::ostringstream os;
      os << "has shape " << shape_string(a) << ", expected " << pattern << " = (";
      d = 0;
      for (long long w : want) {
        os << (d ? ", " : "");
        if (w < 0) os << "*"; else os << w;
        ++d;
      }
      os << (want.size() == 1 ? ",)" : ")");
      value_error(os.str());
    }
    return *this;
  }
  /// The last `inner` dimensions packed (C order, unit-stride elements); leading dimensions may have any stride.
  const Arg& packed_inner(std::size_t inner) const {
    long long expect = 1;
    for (std::size_t k = 0; k < inner && k < a.ndim(); ++k) {
      const std::size_t d = a.ndim() - 1 - k;
      if (a.shape(d) > 1 && a.stride(d) != expect) {
        std::ostringstream os;
        os << "with shape " << shape_string(a) << " has strides (";
        for (std::size_t e = 0; e < a.ndim(); ++e) os << (e ? ", " : "") << a.stride(e);
        os << ") elements: its last " << inner << " dimension(s) must be contiguous (call .contiguous() / "
           << "numpy.ascontiguousarray first)";
        value_error(os.str());
      }
      expect *= (long long)a.shape(d);
    }
    return *this;
  }
  const Arg& contiguous() const { return packed_inner(a.ndim()); }
};

template <class A>
Arg<A> arg(const char* fn, const char* name, const A& a) {
  return Arg<A>{fn, name, a};
}

/// Where the arrays of one call live: host memory, or one CUDA device (builds with the CUDA path: RAYSLAM_PY_CUDA).
struct Placement {
  bool cuda = false;
  int device = 0;
};

struct Where {
  const char* name;
  int type, id;
};
template <class A>
Where where(const char* name, const A& a) {
  return {name, a.device_type(), a.device_id()};
}

inline bool host_memory(int type) { return type == nb::device::cpu::value || type == nb::device::cuda_host::value; }

inline std::string device_name(int type, int id) {
  if (host_memory(type)) return "cpu";
  if (type == nb::device::cuda::value || type == nb::device::cuda_managed::value) return "cuda:" + std::to_string(id);
  return "device type " + std::to_string(type) + " (id " + std::to_string(id) + ")";
}

/// All arguments on one device — the host, or one CUDA device where this build has the CUDA path; ValueError naming
/// the arguments otherwise.
inline Placement place(const char* fn, const std::vector<Where>& args) {
  Placement p;
  const Where& first = args.front();
  const bool cuda_type = first.type == nb::device::cuda::value || first.type == nb::device::cuda_managed::value;
  if (!host_memory(first.type)) {
#if RAYSLAM_PY_CUDA
    if (!cuda_type)
#endif
      throw nb::value_error((std::string(fn) + ": argument '" + first.name + "' is on " +
                             device_name(first.type, first.id) +
                             (cuda_type ? ": this build has no CUDA path (nvcc was not found when it was built)"
                                        : ": host memory or a CUDA device is expected"))
                                .c_str());
    p.cuda = true;
    p.device = first.id;
  }
  for (const Where& w : args) {
    const bool same = p.cuda ? (w.type == first.type && w.id == first.id) : host_memory(w.type);
    if (!same)
      throw nb::value_error((std::string(fn) + ": arguments '" + first.name + "' (" +
                             device_name(first.type, first.id) + ") and '" + w.name + "' (" +
                             device_name(w.type, w.id) + ") are on different devices")
                                .c_str());
  }
  return p;
}

/// A new array that owns its memory (freed when Python drops it), with `dtype` given explicitly for bool outputs
/// held as bytes.
template <class T>
Out new_array(std::vector<std::size_t> shape, T** data, nb::dlpack::dtype dtype = nb::dtype<T>()) {
  std::size_t n = 1;
  for (std::size_t s : shape) n *= s;
  T* p = new T[n > 0 ? n : 1]();
  nb::capsule owner(p, [](void* q) noexcept { delete[] static_cast<T*>(q); });
  *data = p;
  return Out(p, shape.size(), shape.data(), owner, nullptr, dtype);
}

/// Pointer to element (i0, i1, …) of a by its strides (in elements).
template <class T, class A>
T* element(const A& a, std::initializer_list<std::size_t> index) {
  std::ptrdiff_t off = 0;
  std::size_t d = 0;
  for (std::size_t i : index) off += std::ptrdiff_t(i) * std::ptrdiff_t(a.stride(d++));
  return static_cast<T*>(const_cast<void*>(static_cast<const void*>(a.data()))) + off;
}

}  // namespace rayslam_py
