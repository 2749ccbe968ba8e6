// Distortion camera models (radial–tangential, Kannala–Brandt, double sphere) and the pinhole as image cameras:
// round trips over the whole valid image, Jacobians with respect to the point and the intrinsics against central
// differences (float and double), at the image border and at each model's validity limit, and bad input.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <random>
#include <string>

#include "rayslam/camera/camera.hpp"
#include "support/camera_numeric.hpp"
#include "support/property.hpp"

using namespace rayslam;
using namespace rayslam::camera;
using rayslam_test::check_property;
using rayslam_test::numeric_project_jacobian;
using rayslam_test::Trial;

namespace {

// Calibrations users have: EuRoC cam0 and TUM RGB-D fr1 (radial–tangential), TUM-VI cam0 (Kannala–Brandt and
// double sphere, Usenko et al. 2018), and two strongly distorted models whose validity limit lies inside the image.
RadialTangentiald euroc() {
  return RadialTangentiald::make(458.654, 457.296, 367.215, 248.375, -0.28340811, 0.07395907, 0.00019359,
                                 1.76187114e-05, 0, 752, 480);
}
RadialTangentiald tum_fr1() {
  return RadialTangentiald::make(517.306408, 516.469215, 318.643040, 255.313989, 0.262383, -0.953104, -0.005358,
                                 0.002628, 1.163314, 640, 480);
}
RadialTangentiald barrel() {  // ρ'(r) = 1 − 1.5r²: invertible up to r² = 2/3
  return RadialTangentiald::make(300, 300, 320, 240, -0.5, 0, 0.001, -0.002, 0, 640, 480);
}
KannalaBrandtd tum_vi() {
  return KannalaBrandtd::make(190.978477, 190.973307, 254.931706, 256.897442, 0.0034823894, 0.000715034845,
                              -0.00205294, 0.000202936736, 512, 512);
}
KannalaBrandtd kb_limited() {  // θd'(θ) = 1 − 0.3θ²: invertible up to θ = 1.826 rad
  return KannalaBrandtd::make(150, 150, 256, 256, -0.1, 0, 0, 0, 512, 512);
}
DoubleSphered ds_tum_vi() { return DoubleSphered::make(158.28, 158.27, 254.96, 256.90, -0.17, 0.59, 512, 512); }
DoubleSphered ds_wide() { return DoubleSphered::make(120, 120, 256, 256, 0.5, 0.7, 512, 512); }
Pinholed pinhole() { return Pinholed::make(500, 505, 319.5, 239.5, 640, 480); }

template <template <class> class M>
M<float> to_float(const M<double>& c) {
  return M<float>::make(c.params().template cast<float>(), c.width, c.height);
}

/// A valid point (double) on the ray of a random pixel of the image (or up to `margin` pixels outside it).
template <class Cam, class Rng>
bool random_point(const Cam& cam, Rng& rng, Eigen::Vector3d* X, double margin = 0) {
  std::uniform_real_distribution<double> u(-margin, cam.width - 1 + margin), v(-margin, cam.height - 1 + margin),
      range(0.3, 20.0);
  for (int attempt = 0; attempt < 100; ++attempt) {
    Status st;
    const Eigen::Vector3d b = cam.unproject(Eigen::Vector2d(u(rng), v(rng)), &st);
    if (st != Status::ok) continue;
    *X = range(rng) * b;
    if (cam.valid_point(*X)) return true;
  }
  return false;
}

template <class Cam>
Eigen::Matrix<double, 2, Cam::ParamDim> numeric_param_jacobian(const Cam& cam, const Eigen::Vector3d& X) {
  Eigen::Matrix<double, 2, Cam::ParamDim> J;
  const typename Cam::Params p = cam.params();
  for (int i = 0; i < Cam::ParamDim; ++i) {
    const double h = 1e-6 * std::max(1.0, std::abs(p[i]));
    Cam a = cam, b = cam;
    typename Cam::Params pa = p, pb = p;
    pa[i] += h;
    pb[i] -= h;
    a.set_params(pa);
    b.set_params(pb);
    // set_params moves the validity limit with the parameters; the derivative of the formula is what is checked.
    J.col(i) = (a.project(X) - b.project(X)) / (2 * h);
  }
  return J;
}

/// Every property of one image camera, in double and in float.
template <template <class> class M>
void check_image_camera(const M<double>& cam, const std::string& name, double min_valid_fraction) {
  static_assert(is_image_camera_v<M<double>> && is_image_camera_v<M<float>>, "an image camera");
  const M<float> camf = to_float(cam);

  // 1. unproject ∘ project over the whole image on a 1-px grid: every valid pixel comes back to ≤ 1e-9 px (double),
  //    and the valid pixels cover the share of the image the calibration should.
  int valid = 0, total = 0, not_unit = 0, not_valid = 0;
  double worst = 0, worst_f = 0;
  for (int v = 0; v < cam.height; ++v)
    for (int u = 0; u < cam.width; ++u) {
      ++total;
      const Eigen::Vector2d uv(u, v);
      Status st;
      const Eigen::Vector3d b = cam.unproject(uv, &st);
      if (st != Status::ok) continue;  // outside the image of the valid region (counted below)
      ++valid;
      not_unit += !(std::abs(b.norm() - 1) < 1e-12);
      not_valid += !cam.valid_point(b);
      worst = std::max(worst, (cam.project(b) - uv).norm());
      Status sf;
      const Eigen::Vector3f bf = camf.unproject(uv.cast<float>(), &sf);
      if (sf == Status::ok && camf.valid_point(bf))
        worst_f = std::max(worst_f, double((camf.project(bf) - uv.cast<float>()).norm()));
    }
  INFO(name << ": " << valid << " of " << total << " pixels valid, round trip " << worst << " px (double), "
            << worst_f << " px (float)");
  CHECK(not_unit == 0);   // every bearing of a valid pixel has unit length
  CHECK(not_valid == 0);  // and is a valid point of the model
  CHECK(double(valid) / total >= min_valid_fraction);
  CHECK(worst <= 1e-9);
  CHECK(worst_f <= 5e-3);

  // 2. project ∘ unproject on random valid points: the bearing comes back.
  check_property(name + ": unproject(project(X)) = X/|X|", 1000, [&](auto& rng, int) {
    Eigen::Vector3d X;
    if (!random_point(cam, rng, &X, 20)) return Trial{1, 0, "no valid point found"};
    Status st;
    const Eigen::Vector3d b = cam.unproject(cam.project(X), &st);
    return Trial{st == Status::ok ? (b - X.normalized()).norm() : 1.0, 1e-11, "bearing"};
  });

  // 3. Jacobians with respect to the point and the intrinsics against central differences: random valid points, the
  //    image border (±2 px) and the model's validity limit (below).
  for (double margin : {0.0, 2.0}) {
    check_property(name + ": d pi / d X and d pi / d intrinsics, margin " + std::to_string(int(margin)), 1000,
                   [&](auto& rng, int i) {
                     Eigen::Vector3d X;
                     if (!random_point(cam, rng, &X, margin)) return Trial{1, 0, "no valid point found"};
                     if (margin > 0) {  // onto the border: the point of a border pixel
                       std::uniform_real_distribution<double> t(0, 1);
                       const double w = cam.width - 1, h = cam.height - 1;
                       const Eigen::Vector2d edge[4] = {{t(rng) * w, -margin * t(rng)},
                                                        {t(rng) * w, h + margin * t(rng)},
                                                        {-margin * t(rng), t(rng) * h},
                                                        {w + margin * t(rng), t(rng) * h}};
                       Status st;
                       const Eigen::Vector3d b = cam.unproject(edge[i % 4], &st);
                       if (st != Status::ok || !cam.valid_point(b)) return Trial{0, 0, "border pixel outside"};
                       X = X.norm() * b;
                     }
                     typename M<double>::ProjectJacobian J;
                     typename M<double>::ParamJacobian Jp;
                     cam.project(X, &J, &Jp);
                     const double eX = (J - numeric_project_jacobian(cam, X)).norm() / std::max(1.0, J.norm());
                     const double eP = (Jp - numeric_param_jacobian(cam, X)).norm() / std::max(1.0, Jp.norm());
                     // float: the analytic Jacobians in float against the double central differences.
                     typename M<float>::ProjectJacobian Jf;
                     typename M<float>::ParamJacobian Jpf;
                     const Eigen::Vector3f Xf = X.cast<float>();
                     if (!camf.valid_point(Xf)) return Trial{std::max(eX, eP), 1e-6, "double"};
                     camf.project(Xf, &Jf, &Jpf);
                     const double eXf = (Jf.template cast<double>() - J).norm() / std::max(1.0, J.norm());
                     const double ePf = (Jpf.template cast<double>() - Jp).norm() / std::max(1.0, Jp.norm());
                     return Trial{std::max(std::max(eX, eP), 1e-3 * std::max(eXf, ePf)), 1e-6,
                                  "J_m_X " + std::to_string(eX) + ", J_m_params " + std::to_string(eP) +
                                      ", float " + std::to_string(eXf) + " / " + std::to_string(ePf)};
                   });
  }
}

/// Jacobians of points just inside the validity limit, given as a point generator.
template <class Cam, class Gen>
void check_at_limit(const Cam& cam, const std::string& name, Gen&& gen) {
  check_property(name + ": Jacobians and round trip just inside the validity limit", 1000, [&](auto& rng, int) {
    const Eigen::Vector3d X = gen(rng);
    if (!cam.valid_point(X)) return Trial{1, 0, "generated point is not valid"};
    typename Cam::ProjectJacobian J;
    typename Cam::ParamJacobian Jp;
    const Eigen::Vector2d m = cam.project(X, &J, &Jp);
    const double eX = (J - numeric_project_jacobian(cam, X)).norm() / std::max(1.0, J.norm());
    const double eP = (Jp - numeric_param_jacobian(cam, X)).norm() / std::max(1.0, Jp.norm());
    Status st;
    const Eigen::Vector3d b = cam.unproject(m, &st);
    const double eb = st == Status::ok ? (b - X.normalized()).norm() : 1.0;
    return Trial{std::max(std::max(eX, eP), eb * 1e-3), 1e-5,
                 "J_m_X " + std::to_string(eX) + ", J_m_params " + std::to_string(eP) + ", bearing " +
                     std::to_string(eb)};
  });
}

}  // namespace

TEST_CASE("radial-tangential camera: EuRoC and TUM RGB-D calibrations, round trips, Jacobians, float and double") {
  check_image_camera(euroc(), "EuRoC cam0", 1.0);
  check_image_camera(tum_fr1(), "TUM fr1", 1.0);
}

TEST_CASE("radial-tangential camera: a validity limit inside the image is found, respected and reported") {
  const RadialTangentiald cam = barrel();
  CHECK(cam.max_r2 == doctest::Approx(2.0 / 3.0).epsilon(1e-12));
  check_image_camera(cam, "barrel", 0.2);
  check_at_limit(cam, "barrel", [&](auto& rng) {
    std::uniform_real_distribution<double> phi(-M_PI, M_PI), z(0.5, 5), f(0.99, 0.999);
    const double r = std::sqrt(cam.max_r2 * f(rng)), a = phi(rng), d = z(rng);
    return Eigen::Vector3d(r * std::cos(a) * d, r * std::sin(a) * d, d);
  });
  // Beyond the limit: invalid points; a corner pixel, outside the image of the valid region, has no inverse.
  CHECK_FALSE(cam.valid_point(Eigen::Vector3d(1.0, 0, 1)));
  Status st = Status::ok;
  cam.unproject(Eigen::Vector2d(0, 0), &st);
  CHECK(st != Status::ok);
  CHECK_FALSE(cam.valid_point(Eigen::Vector3d(0, 0, -1)));  // behind the camera
}

TEST_CASE("Kannala-Brandt camera: TUM-VI calibration beyond 90 degrees, round trips, Jacobians, float and double") {
  const KannalaBrandtd cam = tum_vi();
  CHECK(cam.max_theta == doctest::Approx(M_PI));  // invertible over the whole sphere
  check_image_camera(cam, "TUM-VI equidistant", 1.0);
  // The image corners lie beyond 90° from the axis: behind the camera's plane (z < 0) and still valid.
  Status st;
  const Eigen::Vector3d corner = cam.unproject(Eigen::Vector2d(0, 0), &st);
  CHECK(st == Status::ok);
  CHECK(corner.z() < 0);
  // On the axis: the principal point, the pinhole Jacobian.
  KannalaBrandtd::ProjectJacobian J;
  const Eigen::Vector3d axis(0, 0, 2);
  CHECK((cam.project(axis, &J) - Eigen::Vector2d(cam.cx, cam.cy)).norm() < 1e-12);
  CHECK((J - numeric_project_jacobian(cam, axis)).norm() < 1e-6 * J.norm());
  const Eigen::Vector3d b = cam.unproject(Eigen::Vector2d(cam.cx, cam.cy), &st);
  CHECK(st == Status::ok);
  CHECK((b - Eigen::Vector3d(0, 0, 1)).norm() < 1e-15);
}

TEST_CASE("Kannala-Brandt camera: a validity limit below 180 degrees is found, respected and reported") {
  const KannalaBrandtd cam = kb_limited();
  CHECK(cam.max_theta == doctest::Approx(std::sqrt(1 / 0.3)).epsilon(1e-12));
  check_image_camera(cam, "limited equidistant", 0.35);  // the circle θd < θd(max_theta): 40 %
  check_at_limit(cam, "limited equidistant", [&](auto& rng) {
    std::uniform_real_distribution<double> phi(-M_PI, M_PI), f(0.99, 0.999), range(0.5, 5);
    const double th = cam.max_theta * f(rng), a = phi(rng), d = range(rng);
    return Eigen::Vector3d(std::sin(th) * std::cos(a) * d, std::sin(th) * std::sin(a) * d, std::cos(th) * d);
  });
  const double th = cam.max_theta * 1.01;
  CHECK_FALSE(cam.valid_point(Eigen::Vector3d(std::sin(th), 0, std::cos(th))));
  Status st = Status::ok;
  cam.unproject(Eigen::Vector2d(0, 0), &st);  // the corner: θd beyond θd(max_theta)
  CHECK(st == Status::invalid_input);
  CHECK_THROWS_AS(KannalaBrandtd::make(150, 150, 256, 256, -100, 0, 0, 0, 512, 512), Error);  // invertible < 0.1 rad
}

TEST_CASE("double-sphere camera: TUM-VI and a wide model, round trips, Jacobians, the validity limit") {
  check_image_camera(ds_tum_vi(), "TUM-VI double sphere", 1.0);
  const DoubleSphered cam = ds_wide();
  check_image_camera(cam, "wide double sphere", 0.4);  // the validity limit cuts a circle of about 42 %
  check_at_limit(cam, "wide double sphere", [&](auto& rng) {
    // z = −w2·‖X‖·f: the bearing's angle from the axis just inside the limit.
    std::uniform_real_distribution<double> phi(-M_PI, M_PI), f(0.99, 0.999), range(0.5, 5);
    const double cz = -cam.w2() * f(rng), s = std::sqrt(1 - cz * cz), a = phi(rng), d = range(rng);
    return Eigen::Vector3d(s * std::cos(a) * d, s * std::sin(a) * d, cz * d);
  });
  const double cz = -cam.w2() * 1.01, s = std::sqrt(1 - cz * cz);
  CHECK_FALSE(cam.valid_point(Eigen::Vector3d(s, 0, cz)));
  Status st = Status::ok;
  cam.unproject(Eigen::Vector2d(-1e4, 0), &st);  // r² > 1/(2α − 1): no bearing
  CHECK(st == Status::invalid_input);
  CHECK_THROWS_AS(DoubleSphered::make(120, 120, 256, 256, 1.5, 0.5, 512, 512), Error);
  CHECK_THROWS_AS(DoubleSphered::make(120, 120, 256, 256, 0.5, 1.0, 512, 512), Error);
}

TEST_CASE("pinhole as an image camera: round trips and intrinsic Jacobians") { check_image_camera(pinhole(), "pinhole", 1.0); }

TEST_CASE("image cameras: non-finite input gives invalid points and statuses, bad parameters an Error") {
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  const auto check_bad = [&](const auto& cam, const std::string& name) {
    INFO(name);
    CHECK_FALSE(cam.valid_point(Eigen::Vector3d(nan, 0, 1)));
    CHECK_FALSE(cam.valid_point(Eigen::Vector3d(0, inf, 1)));
    CHECK_FALSE(cam.valid_point(Eigen::Vector3d(0, 0, 0)));  // the camera centre
    for (const Eigen::Vector2d& uv : {Eigen::Vector2d(nan, 1), Eigen::Vector2d(1, inf)}) {
      Status st = Status::ok;
      cam.unproject(uv, &st);
      CHECK(st == Status::invalid_input);
    }
  };
  check_bad(euroc(), "radial-tangential");
  check_bad(tum_vi(), "Kannala-Brandt");
  check_bad(ds_tum_vi(), "double sphere");
  check_bad(pinhole(), "pinhole");
  CHECK_THROWS_AS(RadialTangentiald::make(-1, 1, 0, 0, 0, 0, 0, 0, 0, 10, 10), Error);
  CHECK_THROWS_AS(RadialTangentiald::make(1, 1, 0, 0, nan, 0, 0, 0, 0, 10, 10), Error);
  CHECK_THROWS_AS(RadialTangentiald::make(1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 10), Error);
  CHECK_THROWS_AS(KannalaBrandtd::make(1, 1, 0, 0, 0, inf, 0, 0, 10, 10), Error);
  CHECK_THROWS_AS(DoubleSphered::make(1, 1, nan, 0, 0, 0, 10, 10), Error);
}

TEST_CASE("image cameras: constrain_to_ray keeps the depth (radial-tangential) or the range (fisheyes)") {
  const RadialTangentiald rt = euroc();
  const Eigen::Vector3d X(0.3, -0.2, 2.0);
  const Eigen::Vector2d uv = rt.project(X);
  CHECK((rt.constrain_to_ray(Eigen::Vector3d(0, 0, 2.0), uv.x(), uv.y()) - X).norm() < 1e-9);
  const KannalaBrandtd kb = tum_vi();
  const Eigen::Vector3d Y(1.0, 0.5, -0.4);  // behind the image plane, in view of the fisheye
  const Eigen::Vector2d m = kb.project(Y);
  CHECK((kb.constrain_to_ray(Eigen::Vector3d(0, 0, Y.norm()), m.x(), m.y()) - Y).norm() < 1e-9);
}

TEST_CASE("validity limit: the first root of the radial map's derivative, exact for every root layout") {
  // p(s) = Π_i (1 − s/r_i) · Π_j (1 + α_j s + β_j s²) with α_j² < 4β_j: its real roots are the r_i, placed
  // anywhere (negative, beyond s_max, pairs closer than a scan of 4096 samples resolves), so the first one in
  // (0, s_max] is known exactly.
  check_property("validity limit: first root of random polynomials", 2000, [](auto& rng, int i) {
    std::uniform_real_distribution<double> u(0, 1), sign(-1, 1);
    const int degree = 1 + i % 4;  // radial–tangential's cubic, Kannala–Brandt's quartic, and below
    const double s_max = u(rng) < 0.5 ? 1e4 : M_PI * M_PI;
    double c[5] = {1, 0, 0, 0, 0};
    int n = 0;
    double first = std::numeric_limits<double>::infinity();
    auto times = [&](const double* f, int m) {  // c ← c · f, f of degree m
      double out[5] = {0, 0, 0, 0, 0};
      for (int a = 0; a <= n; ++a)
        for (int b = 0; b <= m; ++b) out[a + b] += c[a] * f[b];
      n += m;
      for (int a = 0; a <= n; ++a) c[a] = out[a];
    };
    double cluster = 0;
    while (n < degree) {
      if (degree - n >= 2 && u(rng) < 0.3) {
        const double beta = std::pow(10.0, -4 + 4 * u(rng)), alpha = 1.9 * std::sqrt(beta) * sign(rng);
        const double f[3] = {1, alpha, beta};
        times(f, 2);
      } else {
        // A root of magnitude 10^[-3, 4.5] of either sign; a third of them paired with the previous (1e-5 apart, far below a sampling step).
        double r = (sign(rng) < 0 ? -1 : 1) * std::pow(10.0, -3 + 7.5 * u(rng));
        const bool pair = cluster != 0 && u(rng) < 0.33;
        if (pair) r = cluster * (1 + 1e-5);
        cluster = pair ? 0 : r;  // pairs, not chains: three roots 1e-5 apart are below double's resolution of p
        const double f[2] = {1, -1 / r};
        times(f, 1);
        if (r > 0 && r <= s_max) first = std::min(first, r);
      }
    }
    const double got = camera::detail::first_nonpositive(c, n, s_max);
    Trial t;
    t.tolerance = 1e-9;
    t.what = "degree " + std::to_string(n) + ", first root " + std::to_string(first) + ", got " + std::to_string(got);
    if (std::isinf(first)) {
      t.error = std::isinf(got) ? 0 : 1;
    } else {
      t.error = std::abs(got - first) / first;
      if (!(camera::detail::poly_eval(c, n, got) > 0)) t.error = 1;  // the returned point is still valid
    }
    return t;
  });
  // Not finite: nothing is valid. No root in range: everything is.
  const double nan_c[3] = {1, std::numeric_limits<double>::quiet_NaN(), 0.5};
  CHECK(camera::detail::first_nonpositive(nan_c, 2, 1e4) == 0);
  const double positive[4] = {1, 0.3, 0.2, 0.1};
  CHECK(std::isinf(camera::detail::first_nonpositive(positive, 3, 1e4)));
  const double beyond[2] = {1, -1e-5};  // its root at 1e5, past s_max
  CHECK(std::isinf(camera::detail::first_nonpositive(beyond, 1, 1e4)));
}
