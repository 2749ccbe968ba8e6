#pragma once
/// \file runtime.cuh
/// The CUDA execution policy and what it runs on: runtime errors as rayslam::Error, an RAII device buffer (no
/// managed memory), a context that owns a stream and per-algorithm scratch memory.
///
///   rayslam::cuda::Context ctx;                 // device 0, its own non-blocking stream
///   rayslam::exec::Cuda gpu(ctx);              // the policy: pass it wherever exec::seq / exec::Par go
///   match::match_into(gpu, prm, X11, X21, …);  // host views: uploaded, matched on the GPU, downloaded
///
/// The algorithms' host-view entry points (match_into, track, fuse, optimize_dense) take the same arguments as
/// under the CPU policies; device-resident entry points (match_device, track_device, …) take views over device
/// memory and skip the copies. One context serialises the calls made through it (a mutex), so a System's front end
/// and backend thread may share it.
#include <cuda_runtime.h>

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>
#include <type_traits>
#include <typeindex>
#include <typeinfo>
#include <unordered_map>
#include <utility>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/core/image.hpp"
#include "rayslam/exec/policy.hpp"

namespace rayslam {
namespace cuda {

/// Throws rayslam::Error naming the runtime call and CUDA's message when `e` is not cudaSuccess.
inline void check(cudaError_t e, const char* call, const char* file, int line) {
  if (e == cudaSuccess) return;
  (void)cudaGetLastError();  // reset the thread's last error (non-sticky errors), so later launch checks see their own
  std::ostringstream os;
  os << "CUDA call " << call << " failed: " << cudaGetErrorName(e) << ": " << cudaGetErrorString(e);
  ::rayslam::detail::throw_error(file, line, os.str());
}

}  // namespace cuda
}  // namespace rayslam

#define RAYSLAM_CUDA_CHECK(call) ::rayslam::cuda::check((call), #call, __FILE__, __LINE__)
/// After a kernel launch: the launch error, if any, as rayslam::Error.
#define RAYSLAM_CUDA_CHECK_LAUNCH(what) ::rayslam::cuda::check(cudaGetLastError(), what, __FILE__, __LINE__)

namespace rayslam {
namespace cuda {

/// True when a CUDA device is usable (for tests and programs that skip without one).
inline bool device_available() {
  int n = 0;
  const bool ok = cudaGetDeviceCount(&n) == cudaSuccess && n > 0;
  if (!ok) (void)cudaGetLastError();  // clear the sticky "no device" error
  return ok;
}

/// Where a Buffer's memory comes from: device memory (cudaMalloc), page-locked host memory for the small results
/// that come back every iteration (cudaMallocHost), or a context's stream-ordered pool, allocated and freed in
/// order on its stream (cudaMallocFromPoolAsync / cudaFreeAsync: cheap per frame).
struct DeviceMemory {
  void* allocate(std::size_t bytes) const {
    void* p = nullptr;
    RAYSLAM_CUDA_CHECK(cudaMalloc(&p, bytes));
    return p;
  }
  void free(void* p) const noexcept { (void)cudaFree(p); }
};
struct PinnedMemory {
  void* allocate(std::size_t bytes) const {
    void* p = nullptr;
    RAYSLAM_CUDA_CHECK(cudaMallocHost(&p, bytes));
    return p;
  }
  void free(void* p) const noexcept { (void)cudaFreeHost(p); }
};
struct PooledMemory {
  cudaMemPool_t pool = nullptr;
  cudaStream_t stream = nullptr;
  void* allocate(std::size_t bytes) const {
    void* p = nullptr;
    RAYSLAM_CUDA_CHECK(cudaMallocFromPoolAsync(&p, bytes, pool, stream));
    return p;
  }
  void free(void* p) const noexcept { (void)cudaFreeAsync(p, stream); }
};

/// The one owner of CUDA memory: n elements of T from Memory, freed by the destructor (which never throws);
/// move-only. reserve() keeps the contents only when it does not grow. Copies run on the caller's stream.
template <class T, class Memory = DeviceMemory>
class Buffer {
 public:
  Buffer() = default;
  explicit Buffer(std::size_t n, Memory m = {}) : m_(m) { reserve(n); }
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;
  Buffer(Buffer&& o) noexcept : m_(o.m_), p_(o.p_), n_(o.n_) {
    o.p_ = nullptr;
    o.n_ = 0;
  }
  Buffer& operator=(Buffer&& o) noexcept {
    if (this != &o) {
      release();
      m_ = o.m_;
      p_ = o.p_;
      n_ = o.n_;
      o.p_ = nullptr;
      o.n_ = 0;
    }
    return *this;
  }
  ~Buffer() { release(); }

  /// Capacity for at least n elements (reallocates only when growing; the old contents are then lost).
  T* reserve(std::size_t n) {
    if (n > n_) {
      release();
      p_ = static_cast<T*>(m_.allocate(n * sizeof(T)));
      n_ = n;
    }
    return p_;
  }
  T* data() const { return p_; }
  std::size_t capacity() const { return n_; }
  std::size_t size() const { return n_; }

  void upload(const T* host, std::size_t n, cudaStream_t s) {
    reserve(n);
    if (n) RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(p_, host, n * sizeof(T), cudaMemcpyDefault, s));
  }
  void upload(const std::vector<T>& host, cudaStream_t s) { upload(host.data(), host.size(), s); }
  void download(T* host, std::size_t n, cudaStream_t s) const {
    RAYSLAM_CHECK(n <= n_, "Buffer: download of " << n << " elements from " << n_);
    if (n) RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(host, p_, n * sizeof(T), cudaMemcpyDefault, s));
  }

 private:
  void release() noexcept {
    if (p_) m_.free(p_);
    p_ = nullptr;
    n_ = 0;
  }
  Memory m_{};
  T* p_ = nullptr;
  std::size_t n_ = 0;
};

template <class T>
using DeviceBuffer = Buffer<T, DeviceMemory>;
template <class T>
using PinnedBuffer = Buffer<T, PinnedMemory>;

/// Device scratch memory an algorithm keeps between calls, as typed views of one byte buffer (the contents are
/// undefined after a grow). Each algorithm family declares its workspace, a struct of Scratch members, next to its
/// kernels (MatchScratch in match.cuh, TrackScratch in track.cuh, …); a Context holds one of each (workspace<W>()).
class Scratch {
 public:
  /// Room for n elements of T.
  template <class T>
  T* get(std::size_t n) {
    return reinterpret_cast<T*>(b_.reserve(n * sizeof(T) + 1));
  }

 private:
  DeviceBuffer<unsigned char> b_;
};

/// Device copies of host data kept between calls, keyed by (kind, uid) with a version (core/uid.hpp: keyframes' maps
/// and dense edges carry uids). Buffers are shared: a holder keeps its copy alive after the store lets it go.
class ResidentStore {
 public:
  using Buffer = std::shared_ptr<DeviceBuffer<unsigned char>>;

  /// The kept copy of (kind, uid) if it has `version` and `bytes`, else a new one filled by fill(device pointer)
  /// and kept (uid 0: never kept). Marks it used.
  template <class Fill>
  Buffer get(int kind, std::uint64_t uid, std::uint64_t version, std::size_t bytes, Fill&& fill) {
    if (uid != 0) {
      const auto it = entries_.find({kind, uid});
      if (it != entries_.end() && it->second.version == version && it->second.buffer->capacity() == bytes) {
        it->second.used = true;
        return it->second.buffer;
      }
    }
    Buffer b = std::make_shared<DeviceBuffer<unsigned char>>(bytes);
    fill(b->data());
    if (uid != 0) entries_[{kind, uid}] = Entry{version, b, true};
    return b;
  }
  /// Lets go of the copies not asked for since the last call (the store then holds what the latest user needed).
  void keep_only_used() {
    for (auto it = entries_.begin(); it != entries_.end();) {
      if (!it->second.used) {
        it = entries_.erase(it);
      } else {
        it->second.used = false;
        ++it;
      }
    }
  }
  void clear() { entries_.clear(); }
  std::size_t bytes() const {
    std::size_t n = 0;
    for (const auto& e : entries_) n += e.second.buffer->capacity();
    return n;
  }
  std::size_t size() const { return entries_.size(); }

 private:
  struct Entry {
    std::uint64_t version = 0;
    Buffer buffer;
    bool used = false;
  };
  std::map<std::pair<int, std::uint64_t>, Entry> entries_;
};

/// A device, a stream on it, and scratch memory reused across calls. Not copyable; policies hold a pointer.
class Context {
 public:
  /// slam::System on this context's policy runs cuda::ResidentFrontEnd (rayslam/slam/cuda/front_end.cuh, included by
  /// rayslam/cuda.cuh); slam::front_end_for refuses to compile the host front end for it instead.
  static constexpr bool has_resident_front_end = true;

  explicit Context(int device = 0) : device_(device) {
    RAYSLAM_CHECK(device_available(), "cuda::Context: no CUDA device is available");
    RAYSLAM_CUDA_CHECK(cudaSetDevice(device_));
    RAYSLAM_CUDA_CHECK(cudaStreamCreateWithFlags(&stream_, cudaStreamNonBlocking));
    cudaDeviceProp prop;
    RAYSLAM_CUDA_CHECK(cudaGetDeviceProperties(&prop, device_));
    sm_count_ = prop.multiProcessorCount;
    name_ = prop.name;
  }
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;
  ~Context() {
    if (stream_) {
      (void)cudaStreamSynchronize(stream_);
      if (pool_) (void)cudaMemPoolDestroy(pool_);
      (void)cudaStreamDestroy(stream_);
    }
  }

  cudaStream_t stream() const { return stream_; }
  int device() const { return device_; }
  int sm_count() const { return sm_count_; }
  const std::string& name() const { return name_; }
  /// Held by every entry point for the whole call: serialises the callers of one context (a System's front end and
  /// backend thread) and makes the context's device current on the calling thread.
  std::unique_lock<std::mutex> acquire() const {
    std::unique_lock<std::mutex> lock(mutex_);
    RAYSLAM_CUDA_CHECK(cudaSetDevice(device_));
    return lock;
  }
  void synchronize() const { RAYSLAM_CUDA_CHECK(cudaStreamSynchronize(stream_)); }

  /// The context's stream-ordered memory pool (created on first use; it keeps freed memory for reuse, so per-frame
  /// buffers cost no cudaMalloc/cudaFree). For PooledBuffer.
  cudaMemPool_t pool() {
    if (!pool_) {
      int supported = 0;
      RAYSLAM_CUDA_CHECK(cudaDeviceGetAttribute(&supported, cudaDevAttrMemoryPoolsSupported, device_));
      RAYSLAM_CHECK(supported, "cuda::Context: device " << device_ << " has no stream-ordered memory pools");
      cudaMemPoolProps props{};
      props.allocType = cudaMemAllocationTypePinned;
      props.location.type = cudaMemLocationTypeDevice;
      props.location.id = device_;
      RAYSLAM_CUDA_CHECK(cudaMemPoolCreate(&pool_, &props));
      cuuint64_t keep = ~cuuint64_t(0);  // never trim at synchronisation
      RAYSLAM_CUDA_CHECK(cudaMemPoolSetAttribute(pool_, cudaMemPoolAttrReleaseThreshold, &keep));
    }
    return pool_;
  }

  /// The context's workspace of type W (a struct of Scratch members), made on first use. Use under acquire().
  template <class W>
  W& workspace() {
    std::shared_ptr<void>& w = workspaces_[std::type_index(typeid(W))];
    if (!w) w = std::make_shared<W>();
    return *static_cast<W*>(w.get());
  }
  /// Device copies kept between calls (the dense backend's keyframes and edges). Use under acquire().
  ResidentStore& resident() { return resident_; }

  template <class T>
  T* pinned(std::size_t n) {
    return reinterpret_cast<T*>(pinned_.reserve(n * sizeof(T) + 1));
  }

  /// Copies a host view (any row stride) into the scratch, densely packed; returns the device view.
  template <class T, int C>
  ImageView<const T, C> upload(Scratch& s, const ImageView<const T, C>& v) {
    if (!v.data) return ImageView<const T, C>();
    const std::size_t row = std::size_t(v.width) * C;
    T* d = s.get<T>(row * std::size_t(v.height));
    RAYSLAM_CUDA_CHECK(cudaMemcpy2DAsync(d, row * sizeof(T), v.data, std::size_t(v.row_stride) * sizeof(T),
                                         row * sizeof(T), std::size_t(v.height), cudaMemcpyHostToDevice, stream_));
    return ImageView<const T, C>(d, v.width, v.height);
  }
  /// Copies n host elements into the scratch; nullptr stays nullptr.
  template <class T>
  const T* upload(Scratch& s, const T* host, std::size_t n) {
    if (!host) return nullptr;
    T* d = s.get<T>(n);
    if (n) RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(d, host, n * sizeof(T), cudaMemcpyHostToDevice, stream_));
    return d;
  }
  /// Queues the copy of n device elements to the host on the stream (complete after synchronize()).
  template <class T>
  void download(T* host, const T* device, std::size_t n) {
    if (n) RAYSLAM_CUDA_CHECK(cudaMemcpyAsync(host, device, n * sizeof(T), cudaMemcpyDeviceToHost, stream_));
  }

 private:
  int device_ = 0;
  int sm_count_ = 1;
  std::string name_;
  cudaStream_t stream_ = nullptr;
  cudaMemPool_t pool_ = nullptr;
  mutable std::mutex mutex_;
  std::unordered_map<std::type_index, std::shared_ptr<void>> workspaces_;  ///< workspace<W>(), one per W
  PinnedBuffer<unsigned char> pinned_;
  ResidentStore resident_;
};

/// n elements of T from the context's stream-ordered pool (PooledMemory): cheap to make per frame. Work on other
/// streams that touches it must be ordered with the context's stream by the caller. Must not outlive its context.
template <class T>
class PooledBuffer : public Buffer<T, PooledMemory> {
 public:
  PooledBuffer() = default;
  PooledBuffer(Context& ctx, std::size_t n)
      : Buffer<T, PooledMemory>(n, PooledMemory{n ? ctx.pool() : nullptr, ctx.stream()}) {}
};

/// The CUDA execution policy: a pointer to a context (exec::DevicePolicy).
using Policy = exec::DevicePolicy<Context>;

/// True when the context's device can read p in place: device memory of that device, or managed memory. False for
/// host memory (pageable or pinned) and another device's memory, which entry points copy instead.
inline bool device_readable(const Context& ctx, const void* p) {
  if (!p) return false;
  cudaPointerAttributes a{};
  if (cudaPointerGetAttributes(&a, p) != cudaSuccess) {
    (void)cudaGetLastError();  // not a pointer CUDA knows: host memory
    return false;
  }
  return (a.type == cudaMemoryTypeDevice && a.device == ctx.device()) || a.type == cudaMemoryTypeManaged;
}

/// The shape of every exec::Cuda entry point over host memory: under the context's lock, run(ctx) uploads its
/// inputs (Context::upload), launches its kernels and queues its downloads (Context::download) on the context's
/// stream; then one synchronisation, after which the downloads are in place. Returns what run returns.
template <class Run>
auto with_host_views(Context& ctx, Run&& run) -> decltype(run(ctx)) {
  const auto lock = ctx.acquire();
  if constexpr (std::is_void<decltype(run(ctx))>::value) {
    run(ctx);
    ctx.synchronize();
  } else {
    auto r = run(ctx);
    ctx.synchronize();
    return r;
  }
}
template <class Run>
auto with_host_views(const Policy& policy, Run&& run) -> decltype(run(std::declval<Context&>())) {
  return with_host_views(policy.context(), std::forward<Run>(run));
}

/// Launch geometry: one thread per element, 256 per block.
constexpr int kThreads = 256;
inline unsigned blocks_for(std::ptrdiff_t n, int threads = kThreads) {
  return unsigned((n + threads - 1) / threads > 0 ? (n + threads - 1) / threads : 1);
}

}  // namespace cuda

namespace exec {
using Cuda = cuda::Policy;
}  // namespace exec
}  // namespace rayslam
