#pragma once
/// \file policy.hpp
/// Execution policies. Algorithms take one as their first argument:
///  * exec::seq — one thread, in index order: the deterministic reference;
///  * exec::par — a pool of caller-sized threads; work is split into contiguous index blocks, so per-index outputs
///    are identical to seq's, and reductions combine per-block partials in block order (deterministic for a
///    given thread count);
///  * exec::cuda (cuda/) — a stream and device buffers.
/// The per-index work is the same RAYSLAM_HD function under every policy.
#include <algorithm>
#include <condition_variable>
#include <cstddef>
#include <functional>
#include <mutex>
#include <thread>
#include <type_traits>
#include <vector>

#include "rayslam/core/error.hpp"

namespace rayslam {
namespace exec {

struct Seq {
  int num_blocks(std::ptrdiff_t) const { return 1; }
  /// fn(block, begin, end) over [0, n) split into num_blocks(n) contiguous blocks.
  template <class Fn>
  void blocks(std::ptrdiff_t n, Fn&& fn) const {
    if (n > 0) fn(0, std::ptrdiff_t(0), n);
  }
};

/// A fixed pool of worker threads. Not copyable; share it by reference (Par holds a pointer).
class ThreadPool {
 public:
  explicit ThreadPool(int threads = int(std::max(1u, std::thread::hardware_concurrency()))) {
    RAYSLAM_CHECK(threads >= 1, "ThreadPool: need at least one thread, got " << threads);
    for (int i = 1; i < threads; ++i) workers_.emplace_back([this, i] { loop(i); });
    size_ = threads;
  }
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;
  ~ThreadPool() {
    {
      std::lock_guard<std::mutex> l(m_);
      stop_ = true;
      ++generation_;
    }
    cv_.notify_all();
    for (auto& t : workers_) t.join();
  }
  int size() const { return size_; }

  /// Runs job(k) for k in [0, size()) — k = 0 on the calling thread — and waits for all. One run at a time.
  void run(const std::function<void(int)>& job) {
    std::lock_guard<std::mutex> serial(run_m_);
    {
      std::lock_guard<std::mutex> l(m_);
      job_ = &job;
      pending_ = size_ - 1;
      ++generation_;
    }
    cv_.notify_all();
    job(0);
    std::unique_lock<std::mutex> l(m_);
    done_cv_.wait(l, [&] { return pending_ == 0; });
    job_ = nullptr;
  }

 private:
  void loop(int k) {
    std::size_t seen = 0;
    for (;;) {
      const std::function<void(int)>* job;
      {
        std::unique_lock<std::mutex> l(m_);
        cv_.wait(l, [&] { return generation_ != seen; });
        seen = generation_;
        if (stop_) return;
        job = job_;
      }
      (*job)(k);
      {
        std::lock_guard<std::mutex> l(m_);
        if (--pending_ == 0) done_cv_.notify_one();
      }
    }
  }
  std::vector<std::thread> workers_;
  std::mutex m_, run_m_;
  std::condition_variable cv_, done_cv_;
  const std::function<void(int)>* job_ = nullptr;
  std::size_t generation_ = 0;
  int pending_ = 0;
  int size_ = 1;
  bool stop_ = false;
};

struct Par {
  ThreadPool* pool = nullptr;
  explicit Par(ThreadPool& p) : pool(&p) {}
  int num_blocks(std::ptrdiff_t n) const { return int(std::max<std::ptrdiff_t>(1, std::min<std::ptrdiff_t>(pool->size(), n))); }
  template <class Fn>
  void blocks(std::ptrdiff_t n, Fn&& fn) const {
    if (n <= 0) return;
    const int nb = num_blocks(n);
    if (nb == 1) {
      fn(0, std::ptrdiff_t(0), n);
      return;
    }
    pool->run([&](int k) {
      if (k >= nb) return;
      const std::ptrdiff_t b = n * k / nb, e = n * (k + 1) / nb;
      fn(k, b, e);
    });
  }
};

inline constexpr Seq seq{};

/// True for policies whose work runs on a device (they declare `static constexpr bool is_device = true`). The
/// algorithms forward such policies to device_* overloads found by argument-dependent lookup in the policy's
/// namespace (rayslam::cuda for exec::Cuda), so the CPU headers never include device code.
template <class P, class = void>
struct is_device_policy : std::false_type {};
template <class P>
struct is_device_policy<P, std::void_t<decltype(P::is_device)>> : std::bool_constant<P::is_device> {};

/// A device policy: a pointer to the caller's context (a device, a stream on it, scratch memory). Its entry points
/// live in the context's namespace and are found by argument-dependent lookup through the template argument:
/// exec::Cuda = DevicePolicy<cuda::Context> (rayslam/cuda.cuh, nvcc callers), cuda_host::Policy =
/// DevicePolicy<cuda_host::Context> (rayslam/cuda_host.hpp, the compiled library). A default-constructed policy
/// has no context and every call through it is an error.
template <class Context>
struct DevicePolicy {
  static constexpr bool is_device = true;
  using context_type = Context;
  Context* ctx = nullptr;
  DevicePolicy() = default;
  explicit DevicePolicy(Context& c) : ctx(&c) {}
  Context& context() const {
    RAYSLAM_CHECK(ctx, "device policy: no context (construct the policy from one: exec::Cuda(ctx), cuda_host::Policy(ctx))");
    return *ctx;
  }
};

/// fn(i) for every i in [0, n).
template <class Policy, class Fn>
void for_each_index(const Policy& p, std::ptrdiff_t n, Fn&& fn) {
  p.blocks(n, [&](int, std::ptrdiff_t b, std::ptrdiff_t e) {
    for (std::ptrdiff_t i = b; i < e; ++i) fn(i);
  });
}

}  // namespace exec
}  // namespace rayslam
