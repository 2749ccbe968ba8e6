#pragma once
/// \file retrieval.hpp
/// Image retrieval for loop closure and relocalisation: binary ASMK (Tolias et al., aggregated selective match kernels) over caller-provided local
/// features, incremental as keyframes arrive.
///
/// ASMK: features are quantised to a codebook of visual words; per image and word c the residuals are aggregated,
/// V_c = Σ_{x→c} (x − μ_c), and binarised, b_c = sign(V_c). Two images score
///   S(X, Y) = γ(X)·γ(Y)·Σ_{c ∈ X∩Y} σ_α(u_c),  u_c = 1 − 2·hamming(b_c^X, b_c^Y)/dim,  σ_α(u) = u^α if u > τ else 0,
/// with γ(X) = (#words of X)^(−1/2) (σ_α(1) = 1 for each of X's own words), so S(X, X) = 1 under single assignment.
/// Queries use multiple assignment (each feature to its `query_assignments` nearest words), inserts one word (as the
/// reference).
///
/// The codebook is given, or learned online by k-means: it is (re)learned from all stored features whenever their
/// number has doubled since the last training, up to `max_training_features`, after which it stays fixed; every
/// stored image is then re-indexed, so results never depend on when an image arrived. Defaults: α = 3, τ = 0,
/// k = 3, min score 5e-3 (reference §6).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "rayslam/core/error.hpp"
#include "rayslam/retrieval/kmeans.hpp"

namespace rayslam {
namespace retrieval {

struct RetrievalCandidate {
  int id = -1;
  double score = 0;
};

struct AsmkParams {
  int words = 64;                       ///< codebook size when learned
  double alpha = 3.0;                   ///< selectivity exponent
  double threshold = 0.0;               ///< τ
  int query_assignments = 5;            ///< multiple assignment for queries
  int kmeans_iterations = 25;
  int max_training_features = 16384;    ///< the codebook is fixed once this many features have been trained on
  std::uint64_t seed = 0x5eed;
};

/// Incremental binary ASMK over keyframe ids (the caller's): insert, query the top k, erase (keyframe culling).
class AsmkRetrieval {
 public:
  explicit AsmkRetrieval(AsmkParams p = {}) : p_(p) {
    RAYSLAM_CHECK(p_.words > 0 && p_.query_assignments > 0 && p_.alpha > 0, "AsmkRetrieval: invalid parameters");
  }
  /// A fixed, caller-given codebook (row-major words×dim); it is never re-learned.
  AsmkRetrieval(std::vector<float> codebook, int dim, AsmkParams p = {}) : AsmkRetrieval(p) {
    RAYSLAM_CHECK(dim > 0 && !codebook.empty() && codebook.size() % std::size_t(dim) == 0,
                  "AsmkRetrieval: codebook size " << codebook.size() << " is not words × " << dim);
    centres_ = std::move(codebook);
    dim_ = dim;
    fixed_codebook_ = true;
    postings_.assign(std::size_t(words()), {});
  }

  void insert(int id, const FeatureSet& f) {
    f.check("AsmkRetrieval::insert");
    check_dim(f);
    for (const auto& im : images_) RAYSLAM_CHECK(im.id != id, "AsmkRetrieval::insert: id " << id << " already stored");
    images_.push_back({id, f, 0});
    stored_features_ += f.size();
    if (!fixed_codebook_ && stored_features_ > 0 && stored_features_ >= 2 * trained_on_ &&
        trained_on_ < p_.max_training_features)
      retrain();
    else if (!centres_.empty())
      index(int(images_.size()) - 1);
  }

  std::vector<RetrievalCandidate> query(const FeatureSet& f, int k, double min_score) const {
    f.check("AsmkRetrieval::query");
    std::vector<RetrievalCandidate> out;
    if (images_.empty() || centres_.empty() || f.size() == 0 || k <= 0) return out;
    check_dim(f);
    // Inverted index: only the images sharing a word with the query are touched.
    const auto q = aggregate(f, p_.query_assignments);
    if (q.empty()) return out;
    std::vector<double> score(images_.size(), 0.0);
    for (const Word& w : q)
      for (const Posting& post : postings_[std::size_t(w.word)]) {
        const double u = 1.0 - 2.0 * hamming(w.bits, post.bits) / dim_;
        if (u > p_.threshold) score[std::size_t(post.image)] += std::pow(u, p_.alpha);
      }
    for (std::size_t i = 0; i < images_.size(); ++i) {
      if (images_[i].num_words == 0) continue;
      const double s = score[i] / std::sqrt(double(q.size()) * double(images_[i].num_words));
      if (s > min_score) out.push_back({images_[i].id, s});
    }
    std::sort(out.begin(), out.end(), [](const RetrievalCandidate& a, const RetrievalCandidate& b) {
      return a.score > b.score || (a.score == b.score && a.id < b.id);
    });
    if (int(out.size()) > k) out.resize(std::size_t(k));
    return out;
  }

  /// Removes image `id` and its postings; later slots move down by one. The codebook stays as it is (it is
  /// re-learned only on growth), so the remaining images score exactly as before.
  bool erase(int id) {
    int slot = -1;
    for (int i = 0; i < int(images_.size()); ++i)
      if (images_[std::size_t(i)].id == id) slot = i;
    if (slot < 0) return false;
    for (auto& list : postings_) {
      list.erase(std::remove_if(list.begin(), list.end(), [&](const Posting& p) { return p.image == slot; }), list.end());
      for (auto& p : list)
        if (p.image > slot) --p.image;
    }
    stored_features_ -= images_[std::size_t(slot)].features.size();
    images_.erase(images_.begin() + slot);
    return true;
  }

  int size() const { return int(images_.size()); }
  int words() const { return dim_ > 0 ? int(centres_.size() / std::size_t(dim_)) : 0; }
  int trained_on() const { return trained_on_; }

 private:
  struct Word {
    int word;
    std::vector<std::uint64_t> bits;
  };
  struct Image {
    int id;
    FeatureSet features;  ///< kept for re-indexing after a codebook update
    int num_words;
  };
  struct Posting {
    int image;  ///< index into images_
    std::vector<std::uint64_t> bits;
  };

  static int hamming(const std::vector<std::uint64_t>& a, const std::vector<std::uint64_t>& b) {
    int h = 0;
    for (std::size_t w = 0; w < a.size(); ++w) {
      std::uint64_t x = a[w] ^ b[w];
      for (; x; x &= x - 1) ++h;  // portable popcount (dim is small)
    }
    return h;
  }

  void index(int slot) {
    auto words = aggregate(images_[std::size_t(slot)].features, 1);
    images_[std::size_t(slot)].num_words = int(words.size());
    for (auto& w : words) postings_[std::size_t(w.word)].push_back({slot, std::move(w.bits)});
  }

  void check_dim(const FeatureSet& f) const {
    if (f.size() == 0) return;
    RAYSLAM_CHECK(dim_ == 0 || f.dim == dim_, "AsmkRetrieval: features of dimension " << f.dim << ", expected " << dim_);
  }

  void retrain() {
    FeatureSet all;
    all.dim = images_.front().features.dim;
    for (const auto& im : images_) all.data.insert(all.data.end(), im.features.data.begin(), im.features.data.end());
    if (all.size() > p_.max_training_features) all.data.resize(std::size_t(p_.max_training_features) * std::size_t(all.dim));
    centres_ = kmeans(all, p_.words, p_.kmeans_iterations, p_.seed);
    dim_ = all.dim;
    trained_on_ = all.size();
    postings_.assign(std::size_t(words()), {});
    for (int i = 0; i < int(images_.size()); ++i) index(i);
  }

  /// Per word: the binarised aggregated residual of the features assigned to it (m nearest words each).
  std::vector<Word> aggregate(const FeatureSet& f, int m) const {
    const int K = words();
    m = std::min(m, K);
    std::vector<std::vector<float>> V(static_cast<std::size_t>(K));
    std::vector<std::pair<float, int>> d(static_cast<std::size_t>(K));
    for (int i = 0; i < f.size(); ++i) {
      const float* x = f.row(i);
      for (int c = 0; c < K; ++c) d[std::size_t(c)] = {squared_distance(x, centres_.data() + std::size_t(c) * std::size_t(dim_), dim_), c};
      std::partial_sort(d.begin(), d.begin() + m, d.end());
      for (int a = 0; a < m; ++a) {
        const int c = d[std::size_t(a)].second;
        auto& v = V[std::size_t(c)];
        if (v.empty()) v.assign(std::size_t(dim_), 0.f);
        const float* mu = centres_.data() + std::size_t(c) * std::size_t(dim_);
        for (int k = 0; k < dim_; ++k) v[std::size_t(k)] += x[k] - mu[k];
      }
    }
    std::vector<Word> out;
    const std::size_t nw = (std::size_t(dim_) + 63) / 64;
    for (int c = 0; c < K; ++c) {
      const auto& v = V[std::size_t(c)];
      if (v.empty()) continue;
      Word w{c, std::vector<std::uint64_t>(nw, 0)};
      for (int k = 0; k < dim_; ++k)
        if (v[std::size_t(k)] > 0) w.bits[std::size_t(k) / 64] |= std::uint64_t(1) << (k % 64);
      out.push_back(std::move(w));
    }
    return out;
  }

  AsmkParams p_;
  std::vector<float> centres_;
  int dim_ = 0;
  bool fixed_codebook_ = false;
  int stored_features_ = 0, trained_on_ = 0;
  std::vector<Image> images_;
  std::vector<std::vector<Posting>> postings_;  ///< per word
};

}  // namespace retrieval
}  // namespace rayslam
