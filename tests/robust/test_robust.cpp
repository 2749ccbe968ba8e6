// Robust losses: ρ′ and ρ″ against central differences, ρ(0) = 0, ρ′(0), monotonicity, weight = ρ′, weighting
// modes, and IRLS with ρ′ reaching the minimum of the robust cost.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "rayslam/robust/loss.hpp"
#include "rayslam/robust/weighting.hpp"
#include "support/property.hpp"

using namespace rayslam::robust;
using rayslam_test::check_property;
using rayslam_test::Trial;

namespace {

template <template <class> class L>
void check_loss_derivatives(const std::string& name, const L<double>& ld, const L<float>& lf, double k2) {
  const double d1_0 = ld(0.0).d1;
  CHECK(ld(0.0).rho == 0.0);
  CHECK(ld.weight(0.0) == d1_0);
  check_property(name + " derivatives", 2000, [&](auto& rng, int i) {
    std::uniform_real_distribution<double> u(0.0, 1.0);
    // s from 0 to 100·k², with extra samples straddling the kinks at s = k².
    double s = (i % 4 == 0) ? k2 * (1.0 + (u(rng) - 0.5) * 1e-3) : 100.0 * k2 * u(rng) * u(rng);
    const double h = 1e-6 * std::max(1.0, s);
    if (std::abs(s - k2) < 2 * h) s = k2 + 3 * h;  // central differences need a smooth neighbourhood
    const auto v = ld(s);
    const auto vp = ld(s + h), vm = ld(s - h);
    double e = std::abs(v.d1 - (vp.rho - vm.rho) / (2 * h)) + std::abs(v.d2 - (vp.d1 - vm.d1) / (2 * h));
    e += std::abs(ld.weight(s) - v.d1);
    // ρ nondecreasing, 0 ≤ weight ≤ ρ′(0).
    e += v.d1 < 0.0 ? 1.0 : 0.0;
    e += v.d1 > d1_0 * (1 + 1e-12) ? 1.0 : 0.0;
    // float agrees with double.
    const auto vf = lf(float(s));
    e += std::abs(double(vf.rho) - ld(double(float(s))).rho) / std::max(1.0, std::abs(v.rho)) * 1e-3;
    e += std::abs(double(lf.weight(float(s))) - ld.weight(double(float(s)))) * 1e-3;
    return Trial{e, 1e-6, "rho' and rho'' vs differences, weight, bounds"};
  });
}

/// 1-D location estimate by IRLS with per-row weights ρ′(r²): x ← Σwᵢyᵢ / Σwᵢ.
template <class Loss>
double irls_location(const Loss& loss, const std::vector<double>& y, double x0) {
  double x = x0;
  for (int it = 0; it < 500; ++it) {
    double sw = 0, swy = 0;
    for (double yi : y) {
      const double w = loss.weight((yi - x) * (yi - x));
      sw += w;
      swy += w * yi;
    }
    x = swy / sw;
  }
  return x;
}

template <class Loss>
double robust_cost_at(const Loss& loss, const std::vector<double>& y, double x) {
  double c = 0;
  for (double yi : y) c += 0.5 * loss((yi - x) * (yi - x)).rho;
  return c;
}

}  // namespace

TEST_CASE("robust losses: derivatives and bounds, float and double") {
  check_loss_derivatives<NoLoss>("none", {}, {}, 1.0);
  check_loss_derivatives<Huber>("huber", {}, {}, 1.345 * 1.345);
  check_loss_derivatives<Cauchy>("cauchy", {}, {}, 2.3849 * 2.3849);
  check_loss_derivatives<Tukey>("tukey", {}, {}, 4.6851 * 4.6851);
  check_loss_derivatives<GemanMcClure>("geman-mcclure", {}, {}, 1.0);
  check_loss_derivatives<StudentT>("student-t", {}, {}, 1.0);
  CHECK(Huber<double>{}.k == doctest::Approx(1.345));
  CHECK(StudentT<double>{}(0.0).d1 == doctest::Approx(6.0 / 5.0));
  CHECK(Huber<double>{}(4.0).rho == doctest::Approx(2 * 1.345 * 2 - 1.345 * 1.345));
  CHECK(Tukey<double>{}.weight(100.0) == 0.0);
}

TEST_CASE("weighting: per scalar row vs per block") {
  const Huber<double> h;
  const Eigen::Vector4d r(0.5, -3.0, 1.0, 10.0);
  const Eigen::Vector4d wr = irls_weights(h, r, Weighting::per_row);
  CHECK(wr[0] == 1.0);
  CHECK(wr[1] == doctest::Approx(1.345 / 3.0));
  CHECK(wr[3] == doctest::Approx(0.1345));
  const Eigen::Vector4d wb = irls_weights(h, r, Weighting::per_block);
  CHECK(wb[0] == doctest::Approx(1.345 / r.norm()));
  CHECK((wb.array() == wb[0]).all());
  CHECK(robust_cost(NoLoss<double>{}, r) == doctest::Approx(0.5 * r.squaredNorm()));
  CHECK(robust_cost(NoLoss<double>{}, r, Weighting::per_block) == doctest::Approx(0.5 * r.squaredNorm()));
  CHECK(robust_cost(h, r, Weighting::per_block) == doctest::Approx(0.5 * h(r.squaredNorm()).rho));
}

TEST_CASE("IRLS with the rho' weight reaches the robust minimum and resists outliers") {
  check_property("IRLS location", 200, [](auto& rng, int) {
    std::normal_distribution<double> g(0.0, 1.0);
    std::uniform_real_distribution<double> out(20.0, 60.0);
    std::vector<double> y;
    for (int i = 0; i < 80; ++i) y.push_back(3.0 + g(rng));
    for (int i = 0; i < 20; ++i) y.push_back(out(rng));  // 20 % outliers on one side
    double err = 0.0;
    const double xh = irls_location(Huber<double>{}, y, 0.0);
    const double xc = irls_location(Cauchy<double>{}, y, 3.0);
    const double xs = irls_location(StudentT<double>{}, y, 3.0);
    // Stationary points of the robust cost (derivative by central differences).
    for (double x : {xh}) err += std::abs(robust_cost_at(Huber<double>{}, y, x + 1e-5) -
                                          robust_cost_at(Huber<double>{}, y, x - 1e-5)) / 2e-5 / y.size();
    err += std::abs(robust_cost_at(Cauchy<double>{}, y, xc + 1e-5) - robust_cost_at(Cauchy<double>{}, y, xc - 1e-5)) /
           2e-5 / y.size();
    err += std::abs(robust_cost_at(StudentT<double>{}, y, xs + 1e-5) -
                    robust_cost_at(StudentT<double>{}, y, xs - 1e-5)) / 2e-5 / y.size();
    // The mean is dragged by ≈ 0.2·37 ≈ 7; the redescending ones stay near 3, Huber much closer than the mean.
    double mean = 0;
    for (double v : y) mean += v;
    mean /= y.size();
    err += std::abs(xc - 3.0) > 0.6 ? 1.0 : 0.0;
    err += std::abs(xs - 3.0) > 0.6 ? 1.0 : 0.0;
    err += std::abs(xh - 3.0) > 0.5 * std::abs(mean - 3.0) ? 1.0 : 0.0;
    return Trial{err, 1e-6, "stationarity and outlier resistance"};
  });
}
