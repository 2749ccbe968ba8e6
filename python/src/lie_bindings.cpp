// Batched Lie groups for Python: SO3 [qx qy qz qw], SE3 [t, q], Sim3 [t, q, s] rows (the lietorch layout) over
// arrays of any batch shape, float32 or float64, any strides; binary operations broadcast their batch dimensions
// as NumPy does. Each element runs the C++ group's own function.
#include <cstdint>
#include <string>
#include <vector>

#include "arrays.hpp"
#include "cuda_arrays.hpp"
#include "rayslam/lie.hpp"

namespace rayslam_py {
namespace {

template <template <class> class G>
struct Info;
template <>
struct Info<rayslam::lie::SO3> {
  static constexpr int P = 4, D = 3, M = 3;
  static constexpr const char* name = "SO3";
  static constexpr const char* layout = "[qx, qy, qz, qw]";
};
template <>
struct Info<rayslam::lie::SE3> {
  static constexpr int P = 7, D = 6, M = 4;
  static constexpr const char* name = "SE3";
  static constexpr const char* layout = "[tx, ty, tz, qx, qy, qz, qw]";
};
template <>
struct Info<rayslam::lie::Sim3> {
  static constexpr int P = 8, D = 7, M = 4;
  static constexpr const char* name = "Sim3";
  static constexpr const char* layout = "[tx, ty, tz, qx, qy, qz, qw, s]";
};

/// One operand's batch dimensions (broadcast to the common batch shape: stride 0 where it has extent 1 or lacks the
/// dimension) and the stride of its last dimension.
struct Operand {
  const void* data = nullptr;
  std::vector<std::int64_t> batch_stride;
  std::int64_t last_stride = 1;
};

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

inline Operand operand(const In& a, std::size_t trailing, const Broadcast& b) {
  Operand o;
  o.data = a.data();
  const std::size_t bd = a.ndim() - trailing, nd = b.shape.size();
  o.batch_stride.assign(nd, 0);
  for (std::size_t d = 0; d < bd; ++d)
    if (a.shape(d) != 1) o.batch_stride[nd - bd + d] = a.stride(d);
  o.last_stride = trailing > 0 ? a.stride(a.ndim() - 1) : 1;
  return o;
}

/// Element offset of batch item `flat` (C order over b.shape).
inline std::int64_t offset_of(std::size_t flat, const Broadcast& b, const Operand& o) {
  std::int64_t off = 0;
  for (std::size_t d = b.shape.size(); d-- > 0;) {
    const std::size_t e = b.shape[d];
    off += std::int64_t(flat % e) * o.batch_stride[d];
    flat /= e;
  }
  return off;
}

template <class S, int N>
Eigen::Matrix<S, N, 1> load(const Operand& o, std::int64_t off) {
  const S* p = static_cast<const S*>(o.data) + off;
  Eigen::Matrix<S, N, 1> v;
  for (int c = 0; c < N; ++c) v[c] = p[std::int64_t(c) * o.last_stride];
  return v;
}

inline void check_float_vector(const char* fn, const char* name, const In& a, int last, const char* what) {
  const auto x = arg(fn, name, a);
  x.dtype({Kind::f32, Kind::f64});
  if (a.ndim() < 1 || a.shape(a.ndim() - 1) != std::size_t(last))
    x.value_error("has shape " + shape_string(a) + ", expected (..., " + std::to_string(last) + "): " + what);
}

/// Runs fn(S-typed inputs…) → output of `out_tail` trailing dims for every batch item; float32 or float64 as the
/// inputs (which must agree).
/// The operation `op` of group `group` on the GPU (the same group functions, one thread per batch item).
inline nb::object run_cuda(int device, int group, int op, bool is_double, const Broadcast& b,
                           const std::vector<Operand>& ops, const std::vector<std::size_t>& shape, std::size_t tail) {
#if RAYSLAM_PY_CUDA
  rayslam::cuda_host::LieBatch L;
  if (b.shape.size() > std::size_t(L.kMaxDims))
    throw nb::value_error("Lie groups on CUDA: at most 8 batch dimensions");
  L.group = rayslam::cuda_host::LieBatch::Group(group);
  L.op = rayslam::cuda_host::LieBatch::Op(op);
  L.is_double = is_double;
  L.ndim = int(b.shape.size());
  for (std::size_t d = 0; d < b.shape.size(); ++d) L.shape[d] = (long long)b.shape[d];
  for (std::size_t k = 0; k < ops.size(); ++k) {
    L.in[k].data = ops[k].data;
    L.in[k].last_stride = ops[k].last_stride;
    for (std::size_t d = 0; d < b.shape.size(); ++d) L.in[k].batch_stride[d] = ops[k].batch_stride[d];
  }
  L.count = (long long)b.count;
  L.out_size = int(tail);
  nb::object out;
  if (is_double) {
    double* d;
    out = new_device_array<double>(device, shape, &d);
    L.out = d;
  } else {
    float* f;
    out = new_device_array<float>(device, shape, &f);
    L.out = f;
  }
  const auto policy = cuda_policy(device);
  nb::gil_scoped_release release;
  rayslam::cuda_host::device_synchronize(policy);  // the caller's work that made the inputs
  rayslam::cuda_host::device_lie_batch(policy, L);
  return out;
#else
  (void)device, (void)group, (void)op, (void)is_double, (void)b, (void)ops, (void)shape, (void)tail;
  throw nb::value_error("Lie groups: this build has no CUDA path");
#endif
}

template <class Body32, class Body64>
nb::object run(const char* fn, int group, int op, const std::vector<const In*>& in, const std::vector<const char*>& names,
        const std::vector<std::size_t>& trailing, const std::vector<std::size_t>& out_tail, Body32&& f32,
        Body64&& f64) {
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
  std::vector<Operand> ops;
  for (std::size_t j = 0; j < in.size(); ++j) ops.push_back(operand(*in[j], trailing[j], b));
  std::vector<std::size_t> shape = b.shape;
  std::size_t tail = 1;
  for (std::size_t t : out_tail) {
    shape.push_back(t);
    tail *= t;
  }
  if (where_.cuda) return run_cuda(where_.device, group, op, k == Kind::f64, b, ops, shape, tail);
  auto go = [&](auto* out, auto&& body) {
    nb::gil_scoped_release release;  // pure C++ from here; other Python threads may run
    for (std::size_t i = 0; i < b.count; ++i) body(ops, b, i, out + i * tail);
  };
  if (k == Kind::f32) {
    float* out;
    Out r = new_array<float>(shape, &out);
    go(out, f32);
    return nb::cast(r);
  }
  double* out;
  Out r = new_array<double>(shape, &out);
  go(out, f64);
  return nb::cast(r);
}

template <class Vec>
void store(const Vec& v, typename Vec::Scalar* out) {
  for (int c = 0; c < int(v.size()); ++c) out[c] = v[c];
}
/// Row-major store of a matrix.
template <class Mat>
void store_matrix(const Mat& m, typename Mat::Scalar* out) {
  for (int r = 0; r < int(m.rows()); ++r)
    for (int c = 0; c < int(m.cols()); ++c) out[r * m.cols() + c] = m(r, c);
}

template <template <class> class G, class V>
G<typename V::Scalar> group_of(const V& params) {
  return G<typename V::Scalar>(rayslam::lie::Map<const G<typename V::Scalar>>(params.data()));
}

/// fname(a) over rows of N numbers: op(row, out) per batch item, out holding the out_tail values.
template <int N, class Op>
void def_unary(nb::module_& m, int group, int opcode, const std::string& fname, const char* fn, const char* argname,
               const char* what, std::vector<std::size_t> out_tail, const std::string& doc, Op op) {
  m.def(
      fname.c_str(),
      [=](const In& a) {
        check_float_vector(fn, argname, a, N, what);
        auto body = [&](auto s) {
          using S = decltype(s);
          return [op](const std::vector<Operand>& ops, const Broadcast& b, std::size_t i, S* out) {
            op(load<S, N>(ops[0], offset_of(i, b, ops[0])), out);
          };
        };
        return run(fn, group, opcode, {&a}, {argname}, {1}, out_tail, body(float()), body(double()));
      },
      nb::arg(argname), doc.c_str());
}

/// fname(a, b) over rows of N1 and N2 numbers, batch dimensions broadcast.
template <int N1, int N2, class Op>
void def_binary(nb::module_& m, int group, int opcode, const std::string& fname, const char* fn, const char* n1,
                const char* n2,
                const char* what1, const char* what2, std::vector<std::size_t> out_tail, const std::string& doc, Op op) {
  m.def(
      fname.c_str(),
      [=](const In& a, const In& b) {
        check_float_vector(fn, n1, a, N1, what1);
        check_float_vector(fn, n2, b, N2, what2);
        auto body = [&](auto s) {
          using S = decltype(s);
          return [op](const std::vector<Operand>& ops, const Broadcast& bc, std::size_t i, S* out) {
            op(load<S, N1>(ops[0], offset_of(i, bc, ops[0])), load<S, N2>(ops[1], offset_of(i, bc, ops[1])), out);
          };
        };
        return run(fn, group, opcode, {&a, &b}, {n1, n2}, {1, 1}, out_tail, body(float()), body(double()));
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
  const int g = n == "SO3" ? 0 : (n == "SE3" ? 1 : 2);  // cuda_host::LieBatch's numbering (ops: exp … matrix = 0 … 6)
  def_unary<D>(m, g, 0, lower + "_exp", "exp", "xi", "tangent vectors", {std::size_t(P)},
               n + ".exp: the exponential map of tangent vectors xi (..., " + Ds + ") to group elements (..., " + Ps +
                   ") " + I::layout + ". float32 or float64, any batch shape and strides.",
               [](const auto& xi, auto* out) { store(G<std::decay_t<decltype(*out)>>::exp(xi).params(), out); });
  def_unary<P>(m, g, 1, lower + "_log", "log", "T", elems, {std::size_t(D)},
               n + ".log: the logarithm of group elements T (..., " + Ps + ") " + I::layout +
                   " to tangent vectors (..., " + Ds + ").",
               [](const auto& T, auto* out) { store(group_of<G>(T).log(), out); });
  def_unary<P>(m, g, 2, lower + "_inverse", "inverse", "T", elems, {std::size_t(P)},
               n + ".inverse: T⁻¹ for every element of T (..., " + Ps + ").",
               [](const auto& T, auto* out) { store(group_of<G>(T).inverse().params(), out); });
  def_unary<P>(m, g, 5, lower + "_adjoint", "adjoint", "T", elems, {std::size_t(D), std::size_t(D)},
               n + ".adjoint: Adj(T) (..., " + Ds + ", " + Ds + "), with T·Exp(ξ)·T⁻¹ = Exp(Adj(T)·ξ).",
               [](const auto& T, auto* out) { store_matrix(group_of<G>(T).Adj(), out); });
  def_unary<P>(m, g, 6, lower + "_matrix", "matrix", "T", elems, {std::size_t(I::M), std::size_t(I::M)},
               n + ".matrix: the " + Ms + "×" + Ms + " matrix of every element of T.",
               [](const auto& T, auto* out) { store_matrix(group_of<G>(T).matrix(), out); });
  def_binary<P, P>(m, g, 3, lower + "_compose", "compose", "a", "b", elems, elems, {std::size_t(P)},
                   n + ".compose: a·b element by element (batch dimensions broadcast), each (..., " + Ps + ").",
                   [](const auto& a, const auto& b, auto* out) {
                     store((group_of<G>(a) * group_of<G>(b)).params(), out);
                   });
  def_binary<P, 3>(m, g, 4, lower + "_act", "act", "T", "points", elems, "3D points", {3},
                   n + ".act: T·p for group elements T (..., " + Ps +
                       ") and points (..., 3) (batch dimensions broadcast).",
                   [](const auto& T, const auto& p, auto* out) { store(group_of<G>(T).act(p), out); });
}

}  // namespace

void bind_lie(nb::module_& m) {
  bind_group<rayslam::lie::SO3>(m);
  bind_group<rayslam::lie::SE3>(m);
  bind_group<rayslam::lie::Sim3>(m);
}

}  // namespace rayslam_py
