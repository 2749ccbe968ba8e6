#pragma once
/// \file predictor.hpp
/// A MASt3R-like predictor on a synthetic scene. For a pair (i, j) it returns what the network returns: X_ii (frame
/// i's pixels) and X_ji (frame j's pixels), both in frame i's coordinates, confidences C ≥ 1, 24-dim L2-normalised
/// descriptors D and descriptor confidences Q ≥ 0; for one image, the mono prediction. Seeded and deterministic.
///
/// Noise knobs (NoiseModel), each named after the network behaviour it imitates:
///  * scale_sigma — per-pair log-scale factor (MASt3R's scale inconsistency): both pointmaps are scaled by e^{σ·g};
///  * depth_sigma — relative range noise, growing with distance: σ_rel = depth_sigma·(0.5 + range/R̄), spatially
///    smooth (a low-frequency field over the image) plus an iid part depth_sigma_iid, where R̄ is the mean range of
///    the prediction's pixels (of both images for a pair): scale-invariant, as the confidence below (R̄ = 2 m when
///    far_ratio is 0);
///  * ray_sigma — ray-direction noise (rad), smooth plus ray_sigma_iid;
///  * confidence — C = 1 + 9f, Q = 4f with f = exp(−(range/R)²)·√|cos incidence|·(edge ? 0.1 : 1): low at
///    depth edges, grazing angles and far range. The far range is relative, R = far_ratio·R̄, because the network's
///    errors and confidence are: DUSt3R/MASt3R regress pointmaps normalised by their mean distance (DUSt3R eq. 2) and
///    learn the confidence on that normalised error (eq. 4), so a scene scaled up keeps its confidences (with
///    Scene::around's texture and furniture scaled with the room, a scaled scene predicts the same up to scale).
///    far_ratio 0 makes R = far_range metres;
///  * out-of-view / occluded pixels keep a prediction (as the network does) and simply have no true match;
///    pixels that image nothing (outside a fisheye's field of view) are NaN with C = Q = 0;
///  * outlier_fraction — that fraction of the pixels lies in spatially coherent blobs of hallucinated geometry (the
///    range scaled by 1.3–2.3 and the ray tilted by up to 0.05 rad, smoothly), as network failures are regions, not
///    salt-and-pepper; confidence is left as it was;
///  * descriptor_noise — iid N(0, σ²/24) added to each component of D before normalisation.
///
/// Randomness: a pair's or image's mt19937_64 (seeded from the id) draws the scale factor and the smooth fields'
/// parameters; every pixel's iid draws come from its own counter-based stream keyed by (image, pixel) (random.hpp),
/// so the prediction is the same under seq and par for any thread count, and rows or images run in parallel.
#include <cmath>
#include <algorithm>
#include <cstdint>
#include <initializer_list>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "rayslam/core/image.hpp"
#include "rayslam/data/prediction.hpp"
#include "rayslam/exec/policy.hpp"
#include "rayslam/synth/random.hpp"
#include "rayslam/synth/scene.hpp"
#include "rayslam/synth/sincos.hpp"

namespace rayslam {
namespace synth {

struct NoiseModel {
  double scale_sigma = 0, depth_sigma = 0, depth_sigma_iid = 0, ray_sigma = 0, ray_sigma_iid = 0;
  double outlier_fraction = 0, descriptor_noise = 0;
  double far_range = 8.0;  ///< metres, used when far_ratio is 0
  double far_ratio = 4.0;  ///< far range in units of the prediction's mean range (0: far_range metres)

  static NoiseModel none() { return {}; }
  static NoiseModel standard() { return {0.05, 0.01, 0.002, 0.001, 0.0005, 0.02, 0.05, 8.0, 4.0}; }
  static NoiseModel heavy() { return {0.15, 0.02, 0.005, 0.003, 0.0005, 0.10, 0.15, 8.0, 4.0}; }
  /// "none", "default" or "heavy"; throws rayslam::Error otherwise.
  static NoiseModel preset(const std::string& name) {
    if (name == "none") return none();
    if (name == "default") return standard();
    if (name == "heavy") return heavy();
    RAYSLAM_CHECK(false, "unknown noise preset '" << name << "' (none, default, heavy)");
    return {};
  }
};

/// One image's prediction, H×W, row-major, float32 (the network's layout).
using rayslam::ImagePrediction;
using rayslam::PairPrediction;

class Predictor {
 public:
  Predictor(Scene scene, ImagingModel cam, NoiseModel noise, std::uint64_t seed = 1)
      : scene_(std::move(scene)), cam_(cam), noise_(noise), seed_(seed) {
    check_image_size(cam_.width, cam_.height, "synth::Predictor");
    RAYSLAM_CHECK(std::isfinite(cam_.fx) && std::isfinite(cam_.fy) && cam_.fx > 0 && cam_.fy > 0 &&
                      std::isfinite(cam_.cx) && std::isfinite(cam_.cy),
                  "synth::Predictor: intrinsics must be finite with positive focal lengths");
  }

  const Scene& scene() const { return scene_; }
  const ImagingModel& camera() const { return cam_; }
  const NoiseModel& noise() const { return noise_; }

  Render render(const lie::SE3d& T_WC) const { return render(exec::seq, T_WC); }
  template <class Policy>
  Render render(const Policy& policy, const lie::SE3d& T_WC) const {
    return Render::of(policy, scene_, cam_, T_WC);
  }

  /// The pair prediction for cameras T_WCi, T_WCj; `pair_id` seeds this pair's noise. Under exec::par the two
  /// images run on two of the pool's threads (a one-thread pool: rows in turn); the result is the same under every
  /// policy.
  PairPrediction predict_pair(const lie::SE3d& T_WCi, const lie::SE3d& T_WCj, std::uint64_t pair_id) const {
    return predict_pair(exec::seq, T_WCi, render(T_WCi), T_WCj, render(T_WCj), pair_id);
  }
  PairPrediction predict_pair(const lie::SE3d& T_WCi, const Render& ri, const lie::SE3d& T_WCj, const Render& rj,
                              std::uint64_t pair_id) const {
    return predict_pair(exec::seq, T_WCi, ri, T_WCj, rj, pair_id);
  }
  template <class Policy>
  PairPrediction predict_pair(const Policy& policy, const lie::SE3d& T_WCi, const Render& ri, const lie::SE3d& T_WCj,
                              const Render& rj, std::uint64_t pair_id) const {
    std::mt19937_64 rng(mix(pair_id));
    std::normal_distribution<double> g(0.0, 1.0);
    PairPrediction p;
    p.scale = std::exp(noise_.scale_sigma * g(rng));
    const lie::SE3d T_iW = T_WCi.inverse();
    const double R = mean_range({&ri, &rj});
    const ImageNoise noise_i(rng), noise_j(rng);
    auto one = [&](const auto& pol, int k) {
      if (k == 0) p.ii = image(pol, ri, T_iW * T_WCi, p.scale, R, noise_i);
      else p.ji = image(pol, rj, T_iW * T_WCj, p.scale, R, noise_j);
    };
    if (policy.num_blocks(2) == 2) {  // one image per thread: the allocations and the quantile run in parallel too
      policy.blocks(2, [&](int, std::ptrdiff_t b, std::ptrdiff_t e) {
        for (std::ptrdiff_t k = b; k < e; ++k) one(exec::seq, int(k));
      });
    } else {
      one(policy, 0), one(policy, 1);
    }
    return p;
  }

  /// Mono prediction of one image (the image decoded against itself), in its own frame; `r` is its render when the
  /// caller has it.
  ImagePrediction predict_mono(const lie::SE3d& T_WC, std::uint64_t id) const {
    return predict_mono(exec::seq, render(T_WC), id);
  }
  template <class Policy>
  ImagePrediction predict_mono(const Policy& policy, const Render& r, std::uint64_t id) const {
    std::mt19937_64 rng(mix(id) ^ 0x5bd1e995ull);
    std::normal_distribution<double> g(0.0, 1.0);
    const double s = std::exp(noise_.scale_sigma * g(rng));
    return image(policy, r, lie::SE3d(), s, mean_range({&r}), ImageNoise(rng));
  }

  /// Ground truth: the continuous pixel in image i of pixel n of image j, when it is visible there (in view, not
  /// occluded: i's own ray at that pixel reaches the same surface point within 1 % of the range).
  bool true_match(const lie::SE3d& T_WCi, const Render& ri, const Render& rj, int n, Vec2* p_i) const {
    if (!rj.hit[n]) return false;
    const Vec3 X = T_WCi.inverse().act(rj.world[n]);
    Vec2 uv;
    if (!cam_.project(X, &uv)) return false;
    const int u = int(std::lround(uv.x())), v = int(std::lround(uv.y()));
    if (u < 0 || v < 0 || u >= cam_.width || v >= cam_.height) return false;
    const int k = u + cam_.width * v;
    if (!ri.hit[k] || std::abs(ri.range[k] - X.norm()) > 0.01 * X.norm()) return false;
    *p_i = uv;
    return true;
  }

 private:
  std::uint64_t mix(std::uint64_t id) const { return (seed_ * 0x9e3779b97f4a7c15ull) ^ (id + 0x632be59bd9b4e019ull); }

  /// A smooth field over the image: a few random low-frequency sinusoids, unit amplitude on average,
  /// F(x, y) = Σ_k a_k sin(2π(fu_k x + fv_k y) + φ_k) with x, y in [0, 1].
  struct SmoothField {
    double a[4], fu[4], fv[4], ph[4];
    template <class Rng>
    explicit SmoothField(Rng& rng, double max_cycles = 2.0) {
      std::uniform_real_distribution<double> u(-1.0, 1.0);
      for (int k = 0; k < 4; ++k) {
        a[k] = 0.7 * u(rng);
        fu[k] = max_cycles * u(rng);
        fv[k] = max_cycles * u(rng);
        ph[k] = M_PI * u(rng);
      }
    }
  };
  /// A SmoothField at an image's pixel centres, separated by sin(α + β) = sin α cos β + cos α sin β with
  /// α = 2π fu x + φ (per column) and β = 2π fv y (per row): 4·(W + H) sines instead of 4 per pixel.
  struct FieldTable {
    double a[4] = {0, 0, 0, 0};
    std::vector<double> su, cu, sv, cv;  // [4·u + k], [4·v + k]
    FieldTable() = default;  // a field the noise model does not use: never evaluated
    FieldTable(const SmoothField& f, int W, int H) : su(4 * std::size_t(W)), cu(su.size()), sv(4 * std::size_t(H)),
                                                     cv(sv.size()) {
      for (int k = 0; k < 4; ++k) {
        a[k] = f.a[k];
        for (int u = 0; u < W; ++u) sincos_fast(2 * M_PI * f.fu[k] * ((u + 0.5) / W) + f.ph[k], &su[4 * u + k], &cu[4 * u + k]);
        for (int v = 0; v < H; ++v) sincos_fast(2 * M_PI * f.fv[k] * ((v + 0.5) / H), &sv[4 * v + k], &cv[4 * v + k]);
      }
    }
    double operator()(int u, int v) const {
      double s = 0;
      for (int k = 0; k < 4; ++k) s += a[k] * (su[4 * u + k] * cv[4 * v + k] + cu[4 * u + k] * sv[4 * v + k]);
      return s;
    }
  };

  /// One image's noise realisation: the smooth fields' parameters and the key of its per-pixel streams.
  struct ImageNoise {
    SmoothField depth, tilt_u, tilt_v, blob, blob_depth, blob_tilt;
    std::uint64_t key;
    template <class Rng>
    explicit ImageNoise(Rng& rng)
        : depth(rng), tilt_u(rng), tilt_v(rng), blob(rng, 6.0), blob_depth(rng), blob_tilt(rng), key(rng()) {}
  };

  /// R̄, the mean range of these renders' pixels (NoiseModel: 2 m when far_ratio is 0 or nothing was hit).
  double mean_range(std::initializer_list<const Render*> renders) const {
    if (!(noise_.far_ratio > 0)) return 2.0;
    double sum = 0;
    std::size_t n = 0;
    for (const Render* r : renders)
      for (std::size_t k = 0; k < r->range.size(); ++k)
        if (r->hit[k]) sum += r->range[k], ++n;
    return n ? sum / double(n) : 2.0;
  }

  /// Prediction of one render: points via T_out_cam (render camera → output frame), confidences from the render's
  /// own geometry, noise from `nz`; `mean` is R̄.
  template <class Policy>
  ImagePrediction image(const Policy& policy, const Render& r, const lie::SE3d& T_out_cam, double scale, double mean,
                        const ImageNoise& nz) const {
    const double R = noise_.far_ratio > 0 ? noise_.far_ratio * mean : noise_.far_range;
    const int W = r.width, H = r.height, n = W * H;
    const bool ray_noise = noise_.ray_sigma > 0 || noise_.ray_sigma_iid > 0, blobs = noise_.outlier_fraction > 0;
    auto table = [&](const SmoothField& f, bool used) { return used ? FieldTable(f, W, H) : FieldTable(); };
    const bool ray_field = noise_.ray_sigma > 0;
    const FieldTable depth_f = table(nz.depth, noise_.depth_sigma > 0);
    const FieldTable tilt_u = table(nz.tilt_u, ray_field), tilt_v = table(nz.tilt_v, ray_field);
    const FieldTable blob_f = table(nz.blob, blobs), blob_depth = table(nz.blob_depth, blobs);
    const FieldTable blob_tilt = table(nz.blob_tilt, blobs);
    // Outlier blobs: the pixels where a higher-frequency field exceeds its (1 − fraction) quantile.
    double blob_thresh = std::numeric_limits<double>::infinity();
    if (blobs) {
      std::vector<double> vals(static_cast<std::size_t>(n));
      exec::for_each_index(policy, n, [&](std::ptrdiff_t k) { vals[std::size_t(k)] = blob_f(int(k % W), int(k / W)); });
      const std::size_t q = std::min(std::size_t(n) - 1, std::size_t((1.0 - noise_.outlier_fraction) * n));
      std::nth_element(vals.begin(), vals.begin() + std::ptrdiff_t(q), vals.end());
      blob_thresh = vals[q];
    }
    ImagePrediction p;
    p.width = W;
    p.height = H;
    p.X.assign(3 * std::size_t(n), std::numeric_limits<float>::quiet_NaN());
    p.C.assign(std::size_t(n), 0.f);
    p.Q.assign(std::size_t(n), 0.f);
    p.D.assign(24 * std::size_t(n), 0.f);
    const double desc_sigma = noise_.descriptor_noise / std::sqrt(24.0);
    auto pixel = [&](int uu, int v) {
      const int k = uu + W * v;
      if (!r.hit[k]) return;
      PixelRng g(nz.key, std::uint64_t(k));
      // Depth edge: a 4-neighbour's range differs by more than 5 %.
      bool edge = false;
      const int nb[4][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}};
      for (const auto& o : nb) {
        const int a = uu + o[0], b = v + o[1];
        if (a < 0 || b < 0 || a >= W || b >= H) continue;
        const int q = a + W * b;
        if (!r.hit[q] || std::abs(r.range[q] - r.range[k]) > 0.05 * r.range[k]) edge = true;
      }
      const double range = r.range[k];
      const double f = std::exp(-(range / R) * (range / R)) * std::sqrt(r.cos_incidence[k]) * (edge ? 0.1 : 1.0);
      // Noisy range and ray, in the render camera's frame.
      const double growth = 0.5 + range / mean;
      double rel = noise_.depth_sigma > 0 ? noise_.depth_sigma * growth * depth_f(uu, v) : 0.0;
      if (noise_.depth_sigma_iid > 0) rel += noise_.depth_sigma_iid * growth * g.normal();
      Vec3 d = r.ray_c[k];
      if (ray_noise) {
        const Vec3 e1 = d.unitOrthogonal(), e2 = d.cross(e1);
        double t1 = ray_field ? noise_.ray_sigma * tilt_u(uu, v) : 0.0;
        double t2 = ray_field ? noise_.ray_sigma * tilt_v(uu, v) : 0.0;
        if (noise_.ray_sigma_iid > 0) t1 += noise_.ray_sigma_iid * g.normal(), t2 += noise_.ray_sigma_iid * g.normal();
        d = (d + t1 * e1 + t2 * e2).normalized();
      }
      Vec3 X = T_out_cam.act(range * (1.0 + rel) * d);
      if (blobs && blob_f(uu, v) > blob_thresh) {  // hallucinated geometry
        const Vec3 e1 = d.unitOrthogonal();
        const Vec3 dd = (d + 0.05 * blob_tilt(uu, v) * e1).normalized();
        X = T_out_cam.act(range * (1.8 + 0.5 * blob_depth(uu, v)) * dd);
      }
      X *= scale;
      for (int c = 0; c < 3; ++c) p.X[3 * std::size_t(k) + c] = float(X[c]);
      p.C[k] = float(1.0 + 9.0 * f);
      p.Q[k] = float(4.0 * f);
      Eigen::Matrix<double, 24, 1> D = scene_.descriptors(r.world[k]);
      if (desc_sigma > 0) {
        double e[24];
        g.normals(e, 24);
        for (int c = 0; c < 24; ++c) D[c] += desc_sigma * e[c];
        D.normalize();
      }
      for (int c = 0; c < 24; ++c) p.D[24 * std::size_t(k) + c] = float(D[c]);
    };
    policy.blocks(H, [&](int, std::ptrdiff_t v0, std::ptrdiff_t v1) {
      for (int v = int(v0); v < int(v1); ++v)
        for (int uu = 0; uu < W; ++uu) pixel(uu, v);
    });
    return p;
  }

  Scene scene_;
  ImagingModel cam_;
  NoiseModel noise_;
  std::uint64_t seed_;
};

}  // namespace synth
}  // namespace rayslam
