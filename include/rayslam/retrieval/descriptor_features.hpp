#pragma once
/// \file descriptor_features.hpp
/// The default retrieval features of an image prediction: its descriptors D at the centre of every stride×stride
/// cell, the `max_features` with the highest descriptor confidence Q (ties by pixel order), re-normalised — the
/// analogue of the encoder tokens the reference's ASMK retrieval uses (16×16 patches at 512×384).
#include <algorithm>
#include <cmath>
#include <vector>

#include "rayslam/data/prediction.hpp"
#include "rayslam/retrieval/kmeans.hpp"

namespace rayslam {
namespace retrieval {

inline FeatureSet descriptor_features(const ImagePrediction& p, int stride, int max_features) {
  struct Cand {
    float q;
    int n;
  };
  std::vector<Cand> c;
  for (int v = stride / 2; v < p.height; v += stride)
    for (int u = stride / 2; u < p.width; u += stride) {
      const int n = v * p.width + u;
      if (p.Q[std::size_t(n)] > 0 && p.C[std::size_t(n)] > 0) c.push_back({p.Q[std::size_t(n)], n});
    }
  std::stable_sort(c.begin(), c.end(), [](const Cand& a, const Cand& b) { return a.q > b.q; });
  if (int(c.size()) > max_features) c.resize(std::size_t(max_features));
  FeatureSet f;
  f.dim = ImagePrediction::desc_dim;
  for (const Cand& k : c) {
    const float* d = p.D.data() + std::size_t(ImagePrediction::desc_dim) * std::size_t(k.n);
    float s = 0;
    for (int i = 0; i < f.dim; ++i) s += d[i] * d[i];
    if (!(s > 0)) continue;
    const float inv = 1.f / std::sqrt(s);
    for (int i = 0; i < f.dim; ++i) f.data.push_back(d[i] * inv);
  }
  return f;
}

}  // namespace retrieval
}  // namespace rayslam
