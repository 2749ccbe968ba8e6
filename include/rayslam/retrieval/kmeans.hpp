#pragma once
/// \file kmeans.hpp
/// k-means (Lloyd) with k-means++ seeding over row-major float features, seeded and deterministic; used to learn the
/// retrieval codebook online. Squared Euclidean distances; an emptied cluster is re-seeded at the point farthest from
/// its centre.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include "rayslam/core/error.hpp"

namespace rayslam {
namespace retrieval {

/// Row-major n×dim features.
struct FeatureSet {
  int dim = 0;
  std::vector<float> data;
  int size() const { return dim > 0 ? int(data.size() / std::size_t(dim)) : 0; }
  const float* row(int i) const { return data.data() + std::size_t(i) * std::size_t(dim); }
  void check(const char* what) const {
    RAYSLAM_CHECK(dim > 0 || data.empty(), what << ": features without a dimension");
    RAYSLAM_CHECK(dim == 0 || data.size() % std::size_t(dim) == 0,
                  what << ": " << data.size() << " values are not a multiple of the dimension " << dim);
    for (float v : data) RAYSLAM_CHECK(std::isfinite(v), what << ": non-finite feature value");
  }
};

inline float squared_distance(const float* a, const float* b, int dim) {
  float s = 0;
  for (int c = 0; c < dim; ++c) {
    const float d = a[c] - b[c];
    s += d * d;
  }
  return s;
}

/// Index of the nearest of the k centres (row-major k×dim) and its squared distance.
inline int nearest_centre(const float* x, const std::vector<float>& centres, int dim, float* d2 = nullptr) {
  const int k = int(centres.size() / std::size_t(dim));
  int best = 0;
  float bd = std::numeric_limits<float>::infinity();
  for (int c = 0; c < k; ++c) {
    const float d = squared_distance(x, centres.data() + std::size_t(c) * std::size_t(dim), dim);
    if (d < bd) {
      bd = d;
      best = c;
    }
  }
  if (d2) *d2 = bd;
  return best;
}

/// k centres (row-major k×dim) from the features; k is reduced to the number of features when there are fewer.
inline std::vector<float> kmeans(const FeatureSet& f, int k, int iterations, std::uint64_t seed) {
  const int n = f.size(), dim = f.dim;
  RAYSLAM_CHECK(n > 0 && k > 0, "kmeans: need features and k > 0");
  k = std::min(k, n);
  std::mt19937_64 rng(seed);
  std::vector<float> centres;
  centres.reserve(std::size_t(k) * std::size_t(dim));
  // k-means++: the first centre uniformly, the next with probability ∝ squared distance to the nearest chosen one.
  std::vector<float> d2(std::size_t(n), std::numeric_limits<float>::infinity());
  int pick = int(std::uniform_int_distribution<int>(0, n - 1)(rng));
  for (int c = 0; c < k; ++c) {
    centres.insert(centres.end(), f.row(pick), f.row(pick) + dim);
    double total = 0;
    for (int i = 0; i < n; ++i) {
      d2[std::size_t(i)] = std::min(d2[std::size_t(i)], squared_distance(f.row(i), f.row(pick), dim));
      total += d2[std::size_t(i)];
    }
    if (c + 1 == k) break;
    if (!(total > 0)) {  // all remaining points coincide with centres: stop early
      k = c + 1;
      break;
    }
    double r = std::uniform_real_distribution<double>(0.0, total)(rng);
    pick = n - 1;
    for (int i = 0; i < n; ++i) {
      r -= d2[std::size_t(i)];
      if (r <= 0) {
        pick = i;
        break;
      }
    }
  }
  std::vector<int> assign(std::size_t(n), -1);
  std::vector<double> sum;
  std::vector<int> count;
  for (int it = 0; it < iterations; ++it) {
    bool changed = false;
    for (int i = 0; i < n; ++i) {
      const int a = nearest_centre(f.row(i), centres, dim);
      changed = changed || a != assign[std::size_t(i)];
      assign[std::size_t(i)] = a;
    }
    if (!changed && it > 0) break;
    sum.assign(std::size_t(k) * std::size_t(dim), 0.0);
    count.assign(std::size_t(k), 0);
    for (int i = 0; i < n; ++i) {
      const int a = assign[std::size_t(i)];
      ++count[std::size_t(a)];
      for (int c = 0; c < dim; ++c) sum[std::size_t(a) * std::size_t(dim) + std::size_t(c)] += f.row(i)[c];
    }
    for (int a = 0; a < k; ++a) {
      float* ca = centres.data() + std::size_t(a) * std::size_t(dim);
      if (count[std::size_t(a)] > 0) {
        for (int c = 0; c < dim; ++c) ca[c] = float(sum[std::size_t(a) * std::size_t(dim) + std::size_t(c)] / count[std::size_t(a)]);
        continue;
      }
      int far = 0;  // re-seed an empty cluster at the worst-fitting point
      float fd = -1;
      for (int i = 0; i < n; ++i) {
        const float d = squared_distance(f.row(i), centres.data() + std::size_t(assign[std::size_t(i)]) * std::size_t(dim), dim);
        if (d > fd) {
          fd = d;
          far = i;
        }
      }
      std::copy(f.row(far), f.row(far) + dim, ca);
    }
  }
  return centres;
}

}  // namespace retrieval
}  // namespace rayslam
