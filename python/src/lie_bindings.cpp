// Batched Lie groups for Python: SO3 [qx qy qz qw], SE3 [t, q], Sim3 [t, q, s] rows (the lietorch layout) over
// arrays of any batch shape (up to 8 batch dimensions), float32 or float64, any strides; binary operations
// broadcast their batch dimensions as NumPy does. Each element runs lie::lie_batch_item (rayslam/lie/batch.hpp), on
// the CPU or, for CUDA arrays, in the CUDA policy's kernel.
#include <cstdint>
#include <string>
#include <vector>

#include "arrays.hpp"
#include "cuda_arrays.hpp"
#include "rayslam/lie.hpp"
#include "rayslam/lie/batch.hpp"

namespace rayslam_py {
namespace {

template <template <class> class G>
struct Info;
template <>
struct Info<rayslam::lie::SO3> {
  static constexpr int P = 4, D = 3, M = 3;
  static constexpr rayslam::lie::LieBatch::Group group = rayslam::lie::LieBatch::so3;
  static constexpr const char* name = "SO3";
  static constexpr const char* layout = "[qx, qy, qz, qw]";
};
template <>
struct Info<rayslam::lie::SE3> {
  static constexpr int P = 7, D = 6, M = 4;
  static constexpr rayslam::lie::LieBatch::Group group = rayslam::lie::LieBatch::se3;
  static constexpr const char* name = "SE3";
  static constexpr const char* layout = "[tx, ty, tz, qx, qy, qz, qw]";
};
template <>
struct Info<rayslam::lie::Sim3> {
  static constexpr int P = 8, D = 7, M = 4;
  static constexpr rayslam::lie::LieBatch::Group group = rayslam::lie::LieBatch::sim3;
  static constexpr const char* name = "Sim3";
  static constexpr const char* layout = "[tx, ty, tz, qx, qy, qz, qw, s]";
};

using rayslam::lie::LieBatch;

struct Broadcast {
  std::vector<std::size_t> shape;
  std::size_t count = 1;
};

/// The operands' batch shapes (all but the last `trailing` dims) broadcast together; ValueError when they do not.
inline Broadcast broadcast(const char* fn, const std::vector<const In*>& arrays, const std::vector<const char*>& names,
                           const std::vector<std::size_t>& trailing) {
  Broadcast b;
  std::size_t nd = 0;
  for (std::size_t k = 0; k < arrays.size(); ++k) nd = std::max(nd, arrays[k]->ndim() - trailing[k]);
  b.shape.assign(nd, 1);
  for (std::size_t k = 0; k < arrays.size(); ++k) {
    const In& a = *arrays[k];
    const std::size_t bd = a.ndim() - trailing[k];
    for (std::size_t d = 0; d < bd; ++d) {
      const std::size_t ext = a.shape(d), o = nd - bd + d;
      if (ext == b.shape[o] || ext == 1) continue;
      if (b.shape[o] == 1) {
        b.shape[o] = ext;
        continue;
      }
      std::string shapes;
      for (std::size_t j = 0; j < arrays.size(); ++j)
        shapes += std::string(j ? " and " : "") + "'" + names[j] + "' " + shape_string(*arrays[j]);
      throw nb::value_error((std::string(fn) + ": the batch dimensions of " + shapes + " do not broadcast").c_str());
    }
  }
  for (std::size_t s : b.shape) b.count *= s;
  return b;
}

/// Operand k of the batch: its memory, its batch strides over the broadcast shape (0 where it has extent 1 or lacks
/// the dimension) and the stride of its last dimension.
inline void set_operand(LieBatch& L, int k, const In& a, std::size_t trailing, const Broadcast& b) {
  LieBatch::Operand& o = L.in[k];
  o.data = a.data();
  const std::size_t bd = a.ndim() - trailing, nd = b.shape.size();
  for (std::size_t d = 0; d < bd; ++d)
    if (a.shape(d) != 1) o.batch_stride[nd - bd + d] = (long long)a.stride(d);
  o.last_stride = trailing > 0 ? (long long)a.stride(a.ndim() - 1) : 1;
}

inline void check_float_vector(const char* fn, const char* name, const In& a, int last, const char* what) {
  const auto x = arg(fn, name, a);
  x.dtype({Kind::f32, Kind::f64});
  if (a.ndim() < 1 || a.shape(a.ndim() - 1) != std::size_t(last))
    x.value_error("has shape " + shape_string(a) + ", expected (..., " + std::to_string(last) + "): " + what);
}

/// Operation `op` of group G on the operands `in` (rows of trailing[k] dims), into a new array of the broadcast batch
/// shape × out_tail: on the CPU, or on the GPU for CUDA arrays — each item through lie::lie_batch_item either way.
template <template <class> class G>
nb::object run(const char* fn, LieBatch::Op op, const std::vector<const In*>& in,
               const std::vector<const char*>& names, const std::vector<std::size_t>& trailing,
               const std::vector<std::size_t>& out_tail) {
  const Kind k = kind_of(in[0]->dtype());
  for (std::size_t j = 1; j < in.size(); ++j)
    if (kind_of(in[j]->dtype()) != k)
      throw nb::type_error((std::string(fn) + ": arguments '" + names[0] + "' (" + dtype_string(*in[0]) + ") and '" +
                            names[j] + "' (" + dtype_string(*in[j]) + ") must have the same dtype")
                               .c_str());
  std::vector<Where> ws;
  for (std::size_t j = 0; j < in.size(); ++j) ws.push_back(where(names[j], *in[j]));
  const Placement where_ = place(fn, ws);
  const Broadcast b = broadcast(fn, in, names, trailing);
  if (b.shape.size() > std::size_t(LieBatch::kMaxDims))
    throw nb::value_error((std::string(fn) + ": at most " + std::to_string(LieBatch::kMaxDims) +
                           " batch dimensions, got " + std::to_string(b.shape.size()))
                              .c_str());
  LieBatch L;
  L.group = Info<G>::group;
  L.op = op;
  L.is_double = k == Kind::f64;
  L.ndim = int(b.shape.size());
  for (std::size_t d = 0; d < b.shape.size(); ++d) L.shape[d] = (long long)b.shape[d];
  for (std::size_t j = 0; j < in.size(); ++j) set_operand(L, int(j), *in[j], trailing[j], b);
  L.count = (long long)b.count;
  std::vector<std::size_t> shape = b.shape;
  std::size_t tail = 1;
  for (std::size_t t : out_tail) {
    shape.push_back(t);
    tail *= t;
  }
  L.out_size = int(tail);
  // The output in the inputs' memory (host or device) and scalar, then every item through lie_batch_item.
  auto go = [&](auto s) -> nb::object {
    using S = decltype(s);
    if (where_.cuda) {
#if RAYSLAM_PY_CUDA
      S* d;
      nb::object out = new_device_array<S>(where_.device, shape, &d);
      L.out = d;
      const auto policy = cuda_policy(where_.device);
      nb::gil_scoped_release release;
      rayslam::cuda_host::device_synchronize(policy);  // the caller's work that made the inputs
      rayslam::cuda_host::device_lie_batch(policy, L);
      return out;
#else
      throw nb::value_error((std::string(fn) + ": this build has no CUDA path").c_str());
#endif
    }
    S* out;
    Out r = new_array<S>(shape, &out);
    L.out = out;
    {
      nb::gil_scoped_release release;  // pure C++ from here; other Python threads may run
      for (long long i = 0; i < L.count; ++i) rayslam::lie::lie_batch_item<G, S>(L, i);
    }
    return nb::cast(r);
  };
  return L.is_double ? go(double()) : go(float());
}

/// fname(a) over rows of N numbers, out_tail values per batch item.
template <template <class> class G, int N>
void def_unary(nb::module_& m, LieBatch::Op op, const std::string& fname, const char* fn, const char* argname,
               const char* what, std::vector<std::size_t> out_tail, const std::string& doc) {
  m.def(
      fname.c_str(),
      [=](const In& a) {
        check_float_vector(fn, argname, a, N, what);
        return run<G>(fn, op, {&a}, {argname}, {1}, out_tail);
      },
      nb::arg(argname), doc.c_str());
}

/// fname(a, b) over rows of N1 and N2 numbers, batch dimensions broadcast.
template <template <class> class G, int N1, int N2>
void def_binary(nb::module_& m, LieBatch::Op op, const std::string& fname, const char* fn, const char* n1,
                const char* n2, const char* what1, const char* what2, std::vector<std::size_t> out_tail,
                const std::string& doc) {
  m.def(
      fname.c_str(),
      [=](const In& a, const In& b) {
        check_float_vector(fn, n1, a, N1, what1);
        check_float_vector(fn, n2, b, N2, what2);
        return run<G>(fn, op, {&a, &b}, {n1, n2}, {1, 1}, out_tail);
      },
      nb::arg(n1), nb::arg(n2), doc.c_str());
}

template <template <class> class G>
void bind_group(nb::module_& m) {
  using I = Info<G>;
  constexpr int P = I::P, D = I::D;
  const std::string n = I::name, Ps = std::to_string(P), Ds = std::to_string(D), Ms = std::to_string(I::M);
  const std::string lower = n == "SO3" ? "so3" : (n == "SE3" ? "se3" : "sim3");
  const char* elems = "group elements";
  def_unary<G, D>(m, LieBatch::exp, lower + "_exp", "exp", "xi", "tangent vectors", {std::size_t(P)},
                  n + ".exp: the exponential map of tangent vectors xi (..., " + Ds + ") to group elements (..., " +
                      Ps + ") " + I::layout +
                      ". float32 or float64, any batch shape (up to 8 dimensions) and strides.");
  def_unary<G, P>(m, LieBatch::log, lower + "_log", "log", "T", elems, {std::size_t(D)},
                  n + ".log: the logarithm of group elements T (..., " + Ps + ") " + I::layout +
                      " to tangent vectors (..., " + Ds + ").");
  def_unary<G, P>(m, LieBatch::inverse, lower + "_inverse", "inverse", "T", elems, {std::size_t(P)},
                  n + ".inverse: T⁻¹ for every element of T (..., " + Ps + ").");
  def_unary<G, P>(m, LieBatch::adjoint, lower + "_adjoint", "adjoint", "T", elems, {std::size_t(D), std::size_t(D)},
                  n + ".adjoint: Adj(T) (..., " + Ds + ", " + Ds + "), with T·Exp(ξ)·T⁻¹ = Exp(Adj(T)·ξ).");
  def_unary<G, P>(m, LieBatch::matrix, lower + "_matrix", "matrix", "T", elems,
                  {std::size_t(I::M), std::size_t(I::M)},
                  n + ".matrix: the " + Ms + "×" + Ms + " matrix of every element of T.");
  def_binary<G, P, P>(m, LieBatch::compose, lower + "_compose", "compose", "a", "b", elems, elems, {std::size_t(P)},
                      n + ".compose: a·b element by element (batch dimensions broadcast), each (..., " + Ps + ").");
  def_binary<G, P, 3>(m, LieBatch::act, lower + "_act", "act", "T", "points", elems, "3D points", {3},
                      n + ".act: T·p for group elements T (..., " + Ps +
                          ") and points (..., 3) (batch dimensions broadcast).");
}

}  // namespace

void bind_lie(nb::module_& m) {
  bind_group<rayslam::lie::SO3>(m);
  bind_group<rayslam::lie::SE3>(m);
  bind_group<rayslam::lie::Sim3>(m);
}

}  // namespace rayslam_py
