#pragma once
/// \file random.hpp
/// Counter-based random numbers for the synthetic predictor: every pixel gets its own stream, keyed by (image key,
/// pixel index), so a prediction is the same under every execution policy and thread count, and pixels can be
/// generated in any order. The stream is SplitMix64 (Steele, Lea, Flood 2014: a Weyl sequence through a 64-bit
/// finaliser), seeded by hashing the pair; normal deviates come from Marsaglia and Tsang's ziggurat (J. Stat. Softw.
/// 5(8), 2000) with 128 layers — N(0, 1) from half a 64-bit draw per deviate.
#include <cmath>
#include <cstdint>

namespace rayslam {
namespace synth {

/// The SplitMix64 finaliser: a bijection of 64-bit words that mixes every input bit into every output bit.
inline std::uint64_t mix64(std::uint64_t z) {
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

/// The 128-layer ziggurat of the half-normal density f(x) = exp(−x²/2): layer i spans [0, x[i]] × [f(x[i]),
/// f(x[i+1])] (layer 0 is the base strip, of width v / f(r), holding the tail beyond r = x[1]); every layer has the
/// area v. r and v are the paper's constants for 128 layers; x[i+1] = √(−2 ln(f(x[i]) + v / x[i])), x[128] = 0.
struct NormalZiggurat {
  static constexpr double r = 3.442619855899, v = 9.91256303526217e-3;
  double x[129], f[129];
  NormalZiggurat() {
    f[1] = std::exp(-0.5 * r * r);
    x[0] = v / f[1];
    f[0] = f[1];
    x[1] = r;
    for (int i = 1; i < 127; ++i) {
      x[i + 1] = std::sqrt(-2.0 * std::log(f[i] + v / x[i]));
      f[i + 1] = std::exp(-0.5 * x[i + 1] * x[i + 1]);
    }
    x[128] = 0.0;
    f[128] = 1.0;
  }
  static const NormalZiggurat& get() {
    static const NormalZiggurat z;
    return z;
  }
};

/// One pixel's stream. uniform() is in (0, 1) with 53 random bits; normal() is N(0, 1).
class PixelRng {
 public:
  PixelRng(std::uint64_t key, std::uint64_t index) : state_(mix64(key ^ mix64(index + 0x632be59bd9b4e019ull))) {}

  std::uint64_t next() { return mix64(state_ += 0x9e3779b97f4a7c15ull); }
  double uniform() { return (double(next() >> 11) + 0.5) * 0x1.0p-53; }

  /// One N(0, 1) deviate.
  double normal() {
    for (;;) {
      double x;
      if (ziggurat(std::uint32_t(next() >> 32), &x)) return x;
    }
  }
  /// n deviates into out: two from each 64-bit draw (its halves), so about half a draw per deviate.
  void normals(double* out, int n) {
    int i = 0;
    while (i < n) {
      const std::uint64_t b = next();
      if (ziggurat(std::uint32_t(b), out + i)) ++i;
      if (i < n && ziggurat(std::uint32_t(b >> 32), out + i)) ++i;
    }
  }

 private:
  /// One ziggurat trial from 32 bits: the layer from the low 7, a signed uniform from the high 24 (a resolution of
  /// 2^-23 of the layer's width, far below any noise level it feeds). False when rejected.
  bool ziggurat(std::uint32_t b, double* out) {
    const NormalZiggurat& z = NormalZiggurat::get();
    const int i = int(b & 127u);
    const double u = (double(std::int32_t(b >> 8)) + 0.5) * 0x1.0p-23 - 1.0;  // (−1, 1)
    const double x = u * z.x[i];
    if (std::abs(x) < z.x[i + 1]) {  // inside the part of the layer that lies wholly under the curve
      *out = x;
      return true;
    }
    if (i == 0) {  // the tail beyond r, by Marsaglia's exponential rejection
      double a, e;
      do {
        a = -std::log(uniform()) / NormalZiggurat::r;
        e = -std::log(uniform());
      } while (e + e < a * a);
      *out = u < 0 ? -(NormalZiggurat::r + a) : NormalZiggurat::r + a;
      return true;
    }
    if (z.f[i] + uniform() * (z.f[i + 1] - z.f[i]) < std::exp(-0.5 * x * x)) {
      *out = x;
      return true;
    }
    return false;
  }

  std::uint64_t state_;
};

}  // namespace synth
}  // namespace rayslam
