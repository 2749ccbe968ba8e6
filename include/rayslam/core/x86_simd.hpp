#pragma once
/// \file x86_simd.hpp
/// Run-time choice of the AVX2 code paths. The default build targets any x86-64; the few functions that use AVX2
/// are compiled for it through GCC/Clang's target attribute and called only when the CPU has the features (checked
/// once). RAYSLAM_X86_SIMD is 1 on the host side of an x86-64 GCC/Clang build (including nvcc's host pass), 0
/// elsewhere, where the portable code runs.
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__)) && !defined(__CUDA_ARCH__)
#define RAYSLAM_X86_SIMD 1
#include <cpuid.h>
#include <immintrin.h>
#else
#define RAYSLAM_X86_SIMD 0
#endif

namespace rayslam {
namespace cpu {

#if RAYSLAM_X86_SIMD
/// True when this CPU runs AVX2 and FMA.
inline bool has_avx2_fma() {
  static const bool ok = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return ok;
}
/// True when this CPU runs AVX2, FMA and F16C (half-precision conversions). F16C is read from CPUID leaf 1 (ECX
/// bit 29): clang does not name it in __builtin_cpu_supports; the OS's AVX state is covered by the AVX2 check.
inline bool has_avx2_fma_f16c() {
  static const bool ok = [] {
    unsigned a = 0, b = 0, c = 0, d = 0;
    return has_avx2_fma() && __get_cpuid(1, &a, &b, &c, &d) != 0 && (c & (1u << 29)) != 0;
  }();
  return ok;
}
#else
inline bool has_avx2_fma() { return false; }
inline bool has_avx2_fma_f16c() { return false; }
#endif

}  // namespace cpu
}  // namespace rayslam
