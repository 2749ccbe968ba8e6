// k-means and ASMK retrieval: self retrieval, place discrimination on the synthetic descriptor field, incremental
// codebook updates, given codebooks, thresholds and bad input.
#include <doctest/doctest.h>

#include <cmath>
#include <random>
#include <vector>

#include "rayslam/retrieval/retrieval.hpp"
#include "rayslam/slam/keyframe.hpp"
#include "rayslam/synth/predictor.hpp"

using namespace rayslam;

namespace {
/// Features of a synthetic view: descriptor field samples of the scene seen from `T`.
retrieval::FeatureSet view_features(const synth::Predictor& P, const lie::SE3d& T, std::uint64_t id) {
  return slam::descriptor_features(P.predict_mono(T, id), 8, 300);
}
synth::Predictor predictor() {
  std::vector<Eigen::Vector3d> c = {Eigen::Vector3d(-1, 0, 0), Eigen::Vector3d(1, 0, 0)};
  return synth::Predictor(synth::Scene::around(c, 5, 1.5), synth::ImagingModel::pinhole(128, 96, 100),
                          synth::NoiseModel::standard(), 5);
}
lie::SE3d look(double yaw, double x) { return lie::SE3d(lie::SO3d::exp(Eigen::Vector3d(0, yaw, 0)), Eigen::Vector3d(x, 0, 0)); }
}  // namespace

TEST_CASE("kmeans: deterministic for a seed, separates well-separated clusters, k clipped to n") {
  retrieval::FeatureSet f;
  f.dim = 2;
  std::mt19937_64 rng(1);
  std::normal_distribution<float> g(0.f, 0.05f);
  const float centres[3][2] = {{0, 0}, {5, 0}, {0, 5}};
  for (int i = 0; i < 300; ++i) {
    f.data.push_back(centres[i % 3][0] + g(rng));
    f.data.push_back(centres[i % 3][1] + g(rng));
  }
  const auto a = retrieval::kmeans(f, 3, 50, 7), b = retrieval::kmeans(f, 3, 50, 7);
  CHECK(a == b);
  for (const auto& c : centres) {
    float d2;
    retrieval::nearest_centre(c, a, 2, &d2);
    CHECK(d2 < 0.01f);
  }
  retrieval::FeatureSet one;
  one.dim = 2;
  one.data = {1.f, 2.f};
  CHECK(retrieval::kmeans(one, 8, 10, 1).size() == 2);
  CHECK_THROWS_AS(retrieval::kmeans(retrieval::FeatureSet{2, {}}, 3, 10, 1), Error);
}

TEST_CASE("ASMK: a view retrieves itself first, an overlapping view outranks an unrelated one") {
  const auto P = predictor();
  retrieval::AsmkRetrieval db;
  CHECK(db.query(view_features(P, look(0, -1), 1), 3, 5e-3).empty());  // empty database
  const std::vector<lie::SE3d> places = {look(0, -1), look(M_PI / 2, 0), look(M_PI, 1), look(-M_PI / 2, 0.5)};
  for (int k = 0; k < int(places.size()); ++k) db.insert(k, view_features(P, places[std::size_t(k)], 100 + k));
  CHECK(db.size() == 4);
  CHECK(db.words() > 0);
  for (int k = 0; k < int(places.size()); ++k) {
    const auto r = db.query(view_features(P, places[std::size_t(k)], 200 + k), 3, 5e-3);  // new noise, same view
    REQUIRE(!r.empty());
    CHECK(r[0].id == k);
    CHECK(r.size() <= 3);
    for (std::size_t i = 1; i < r.size(); ++i) CHECK(r[i].score <= r[i - 1].score);
  }
  // A nearby view (10° and 10 cm away from place 0) ranks place 0 first.
  const auto near = db.query(view_features(P, look(0.17, -0.9), 300), 4, 0.0);
  REQUIRE(!near.empty());
  CHECK(near[0].id == 0);
  // Thresholds: a score floor above every score returns nothing; k = 0 returns nothing.
  CHECK(db.query(view_features(P, places[0], 400), 3, 10.0).empty());
  CHECK(db.query(view_features(P, places[0], 400), 0, 0.0).empty());
}

TEST_CASE("ASMK: results do not depend on when the codebook was re-learned (all images are re-indexed)") {
  const auto P = predictor();
  retrieval::AsmkParams prm;
  prm.max_training_features = 100000;
  retrieval::AsmkRetrieval a(prm);
  std::vector<retrieval::FeatureSet> f;
  for (int k = 0; k < 6; ++k) f.push_back(view_features(P, look(0.5 * k, -1 + 0.3 * k), 10 + k));
  for (int k = 0; k < 6; ++k) a.insert(k, f[std::size_t(k)]);
  CHECK(a.trained_on() >= f[0].size());
  // Re-insert everything in one go into a fresh database trained on the same total: same scores.
  retrieval::AsmkRetrieval b(prm);
  for (int k = 0; k < 6; ++k) b.insert(k, f[std::size_t(k)]);
  const auto q = view_features(P, look(1.0, -0.4), 99);
  const auto ra = a.query(q, 6, 0.0), rb = b.query(q, 6, 0.0);
  REQUIRE(ra.size() == rb.size());
  for (std::size_t i = 0; i < ra.size(); ++i) {
    CHECK(ra[i].id == rb[i].id);
    CHECK(ra[i].score == rb[i].score);
  }
}

TEST_CASE("ASMK with a given codebook, bad input is an error and leaves the database unchanged") {
  std::vector<float> book;
  std::mt19937_64 rng(3);
  std::normal_distribution<float> g;
  for (int i = 0; i < 16 * 4; ++i) book.push_back(g(rng));
  retrieval::AsmkRetrieval db(book, 4);
  CHECK(db.words() == 16);
  retrieval::FeatureSet f{4, {}};
  for (int i = 0; i < 40; ++i) f.data.push_back(g(rng));
  db.insert(0, f);
  const auto r = db.query(f, 1, 0.0);
  REQUIRE(r.size() == 1);
  CHECK(r[0].score > 0.2);  // multiple assignment on the query side spreads it over more words
  retrieval::AsmkParams single;
  single.query_assignments = 1;
  retrieval::AsmkRetrieval db1(book, 4, single);
  db1.insert(0, f);
  CHECK(db1.query(f, 1, 0.0)[0].score == doctest::Approx(1.0));  // S(X, X) = 1 with single assignment
  CHECK_THROWS_AS(db.insert(0, f), Error);  // duplicate id
  retrieval::FeatureSet wrong{3, {1, 2, 3}};
  CHECK_THROWS_AS(db.insert(1, wrong), Error);
  retrieval::FeatureSet nan{4, {1, 2, std::nanf(""), 4}};
  CHECK_THROWS_AS(db.insert(2, nan), Error);
  CHECK_THROWS_AS(db.query(nan, 3, 0.0), Error);
  retrieval::FeatureSet ragged{4, {1, 2, 3}};
  CHECK_THROWS_AS(db.insert(3, ragged), Error);
  CHECK(db.size() == 1);
  CHECK_THROWS_AS(retrieval::AsmkRetrieval(std::vector<float>{1, 2, 3}, 2), Error);
  retrieval::FeatureSet empty{4, {}};
  db.insert(5, empty);  // an image without features is stored and never retrieved
  CHECK(db.size() == 2);
  CHECK(db.query(f, 5, 0.0).size() == 1);
}

TEST_CASE("ASMK: erase removes an image, the others score exactly as in a database that never held it") {
  const auto P = predictor();
  std::vector<retrieval::FeatureSet> f;
  for (int k = 0; k < 5; ++k) f.push_back(view_features(P, look(0.6 * k, -1 + 0.4 * k), 10 + k));
  const std::vector<float> book = retrieval::kmeans(f[0], 32, 25, 1);  // one fixed codebook for both databases
  retrieval::AsmkRetrieval a(book, f[0].dim), b(book, f[0].dim);
  for (int k = 0; k < 5; ++k) a.insert(k, f[std::size_t(k)]);
  CHECK_FALSE(a.erase(7));  // not stored
  CHECK(a.erase(2));
  CHECK_FALSE(a.erase(2));
  CHECK(a.size() == 4);
  for (int k : {0, 1, 3, 4}) b.insert(k, f[std::size_t(k)]);
  REQUIRE(a.words() == b.words());
  for (int k = 0; k < 5; ++k) {
    const auto q = view_features(P, look(0.6 * k, -1 + 0.4 * k), 50 + k);
    const auto ra = a.query(q, 5, 0.0), rb = b.query(q, 5, 0.0);
    REQUIRE(ra.size() == rb.size());
    for (std::size_t i = 0; i < ra.size(); ++i) {
      CHECK(ra[i].id != 2);
      CHECK(ra[i].id == rb[i].id);
      CHECK(ra[i].score == rb[i].score);
    }
  }
  a.insert(2, f[2]);  // the id can be stored again
  CHECK(a.query(view_features(P, look(1.2, -0.2), 77), 1, 0.0)[0].id == 2);
  // Erasing everything leaves an empty, usable database.
  for (int k = 0; k < 5; ++k) CHECK(a.erase(k));
  CHECK(a.size() == 0);
  CHECK(a.query(f[0], 3, 0.0).empty());
}
