#pragma once
/// The benchmarks' thread pool: one worker per hardware thread, made on first use and shared by every benchmark of
/// the binary (exec::par runs on it).
#include <algorithm>
#include <thread>

#include "rayslam/exec/policy.hpp"

namespace rayslam_bench {

inline rayslam::exec::ThreadPool& all_cores() {
  static rayslam::exec::ThreadPool p(int(std::max(1u, std::thread::hardware_concurrency())));
  return p;
}

}  // namespace rayslam_bench
