#pragma once
/// \file projective.hpp
/// Iterative projective matching in ray space (MASt3R-SLAM §2), per pixel and device-callable.
///
/// Image 1 is the reference. Its ray image r = X11/‖X11‖ and the gradients ∂r/∂u, ∂r/∂v from the 3×3 kernel
/// (1/32)·[[−3, 0, 3], [−10, 0, 10], [−3, 0, 3]] (∂/∂v: its transpose), reflect padding, form a 9-channel image.
/// For a target ray q = X21_n/‖X21_n‖ the pixel p of image 1 whose ray is q is found by Levenberg–Marquardt on
/// e(p) = r̂(p) − q, r̂ = normalize(bilinear r(p)), J = [∂r/∂u ∂r/∂v] (not corrected for the normalisation, as in the
/// reference), p clamped to [1, W−2]×[1, H−2], λ from lambda_init, ×0.1 on success and ×10 on failure, all max_iter
/// iterations run; converged when the accepted cost ‖e‖² is below the threshold.
/// Non-finite points give NaN rays: costs compare false, so such pixels never converge and p stays finite.
///
/// The ray image is an ImageView<float, 9> (interleaved: the CPU policies) or RayPlanes (one plane per channel:
/// the CUDA matcher, where a warp's 32 neighbouring pixels then read one contiguous run per channel). Every
/// function reads it through ray_at / ray_set, so both layouts give the same numbers.
#include <cstddef>

#include <Eigen/Core>

#include "rayslam/core/hd.hpp"
#include "rayslam/core/image.hpp"
#include "rayslam/core/scalar.hpp"

namespace rayslam {
namespace match {

struct MatchParams {
  int max_iter = 10;                 ///< LM iterations per pixel (all run)
  float lambda_init = 1e-8f;         ///< initial LM damping
  float convergence_thresh = 1e-6f;  ///< on the squared unit-ray error
  float dist_thresh = 0.1f;          ///< occlusion test ‖X11[p] − X21_n‖ < max(dist_thresh, dist_thresh_rel·‖X21_n‖)
  /// Beyond the reference (0 there): the occlusion test's tolerance grows with the point's range, as the network's
  /// depth error does. The absolute 0.1 suits rooms of a few metres; at 8 m a network's range error alone exceeds it,
  /// and the far half of a hall never matches. 0.05 keeps 0.1 up to 2 m.
  float dist_thresh_rel = 0.f;
  int radius = 3;                    ///< descriptor refinement: (2·radius+1)² candidates per dilation
  int dilation_max = 5;              ///< dilations dilation_max … 1; 0 disables refinement
  /// Keep the (rounded) projective match when refinement lands within this many pixels of it (Chebyshev): a
  /// converged LM is sub-pixel accurate, and the descriptor maximum over integer pixels is not always the nearest
  /// pixel on slanted surfaces. Refinement still corrects gross errors. 0: the refined pixel always wins, as in the
  /// reference (one of the four settings reference() changes).
  int keep_projective_within = 1;
  /// How the LM's sub-pixel p becomes the integer pixel that refinement starts from: the nearest pixel, or truncated
  /// toward zero as the reference's `p.long()` does (p ≥ 1 after the clamp, so that is the floor: matches biased by
  /// half a pixel up and left).
  enum class Rounding { nearest, truncate } rounding = Rounding::nearest;
  /// The occlusion test at the final (refined) pixel; false: at the LM's pixel before refinement, never re-checked
  /// after it, as in the reference.
  bool validate_after_refinement = true;
  /// Descriptor scores summed in the descriptors' own type, one term after another (fp16 in fp16, each product and
  /// partial sum rounded to half as c10::Half does; fp32 by fused multiply–adds, as nvcc compiles the reference), and
  /// the best score starting at numeric_limits<T>::min() — the reference's arithmetic bit for bit. false: float sums
  /// of eight interleaved partial sums from 0 (more accurate for fp16, and vectorisable).
  bool reference_arithmetic = false;
  /// Host refinement of 24-value descriptors on a CPU with AVX2, FMA and F16C (detected at run time) scores eight
  /// candidates at once, each summed as the CUDA kernel sums it (refine_avx2.hpp); false: the portable per-candidate
  /// loop on every CPU (float descriptors through Eigen's packet dot, whose summation order is the build's).
  bool simd = true;

  /// MASt3R-SLAM's matching exactly: dist_thresh_rel 0, refined pixel always kept, truncation, the occlusion test
  /// before refinement and the reference's refinement arithmetic.
  static MatchParams reference() {
    MatchParams p;
    p.dist_thresh_rel = 0.f;
    p.keep_projective_within = 0;
    p.rounding = Rounding::truncate;
    p.validate_after_refinement = false;
    p.reference_arithmetic = true;
    return p;
  }
};

namespace detail {

/// Reflect padding without repeating the edge: −1 → 1, n → n − 2.
RAYSLAM_HD inline int reflect(int i, int n) {
  if (n == 1) return 0;
  if (i < 0) i = -i;
  if (i >= n) i = 2 * n - 2 - i;
  return i < 0 ? 0 : (i >= n ? n - 1 : i);
}

RAYSLAM_HD inline float clampf(float x, float lo, float hi) { return x > lo ? (x < hi ? x : hi) : lo; }

/// The box the projective LM keeps its pixel in: [1, W − 2] × [1, H − 2], so that the bilinear sample and its
/// central differences stay inside the image; an image two pixels wide or less collapses its axis to 0 (or 1).
struct LmBounds {
  float umin, vmin, umax, vmax;
};
template <class Img>
RAYSLAM_HD inline LmBounds lm_bounds(const Img& img) {
  const float umax = float(img.width - 2), vmax = float(img.height - 2);
  const float umin = img.width > 2 ? 1.f : 0.f, vmin = img.height > 2 ? 1.f : 0.f;
  return {umin, vmin, umax > umin ? umax : umin, vmax > vmin ? vmax : vmin};
}

}  // namespace detail

/// The 9-channel ray image as 9 planes: channel c of pixel (u, v) at data[(c·height + v)·width + u].
template <class T>
struct RayPlanes {
  T* data = nullptr;
  int width = 0, height = 0;
  RayPlanes() = default;
  RAYSLAM_HD RayPlanes(T* d, int w, int h) : data(d), width(w), height(h) {}
  template <class U>
  RAYSLAM_HD RayPlanes(const RayPlanes<U>& o) : data(o.data), width(o.width), height(o.height) {}
  RAYSLAM_HD T& at(int u, int v, int c) const { return data[(std::ptrdiff_t(c) * height + v) * width + u]; }
};

/// Channel c of pixel (u, v) of either layout.
template <class T>
RAYSLAM_HD inline float ray_at(const ImageView<T, 9>& img, int u, int v, int c) {
  return img.at(u, v)[c];
}
template <class T>
RAYSLAM_HD inline float ray_at(const RayPlanes<T>& img, int u, int v, int c) {
  return img.at(u, v, c);
}
RAYSLAM_HD inline void ray_set(const ImageView<float, 9>& img, int u, int v, int c, float x) { img.at(u, v)[c] = x; }
RAYSLAM_HD inline void ray_set(const RayPlanes<float>& img, int u, int v, int c, float x) { img.at(u, v, c) = x; }

/// Unit ray of the pointmap at pixel (u, v); NaN for a non-finite or zero point.
template <class S>
RAYSLAM_HD inline Eigen::Vector3f unit_ray(const PointmapView<const S>& X, int u, int v) {
  const S* p = X.at(u, v);
  const Eigen::Vector3f x(static_cast<float>(p[0]), static_cast<float>(p[1]), static_cast<float>(p[2]));
  const float n = x.norm();
  return (n > 0.f && sm::isfinite(n)) ? Eigen::Vector3f(x / n) : Eigen::Vector3f::Constant(sm::quiet_nan<float>());
}

/// Channels 0–2 of the ray image: the unit ray of pixel (u, v) (first pass); img is ImageView<float, 9> or
/// RayPlanes<float>.
template <class S, class Img>
RAYSLAM_HD inline void ray_image_rays(const PointmapView<const S>& X, int u, int v, const Img& img) {
  const Eigen::Vector3f r = unit_ray(X, u, v);
  for (int c = 0; c < 3; ++c) ray_set(img, u, v, c, r[c]);
}

/// Channels 3–8, [∂r/∂u, ∂r/∂v], of pixel (u, v) from the rays already in channels 0–2 (second pass).
template <class Img>
RAYSLAM_HD inline void ray_image_gradients(const Img& img, int u, int v) {
  const int W = img.width, H = img.height;
  const float k[3] = {3.f / 32.f, 10.f / 32.f, 3.f / 32.f};
  float gx[3] = {0.f, 0.f, 0.f}, gy[3] = {0.f, 0.f, 0.f};
  const int up = detail::reflect(u + 1, W), um = detail::reflect(u - 1, W);
  const int vp = detail::reflect(v + 1, H), vm = detail::reflect(v - 1, H);
  for (int d = 0; d < 3; ++d) {
    const int vv = detail::reflect(v + d - 1, H), uu = detail::reflect(u + d - 1, W);
    for (int ch = 0; ch < 3; ++ch) {
      gx[ch] += k[d] * (ray_at(img, up, vv, ch) - ray_at(img, um, vv, ch));
      gy[ch] += k[d] * (ray_at(img, uu, vp, ch) - ray_at(img, uu, vm, ch));
    }
  }
  for (int ch = 0; ch < 3; ++ch) {
    ray_set(img, u, v, 3 + ch, gx[ch]);
    ray_set(img, u, v, 6 + ch, gy[ch]);
  }
}

/// Bilinear sample of the first C channels of the 9-channel image at (x, y) ∈ [0, W−1]×[0, H−1]
/// (C = 9: rays and gradients; C = 3: rays only, for trial points).
template <int C, class Img>
RAYSLAM_HD inline void sample(const Img& img, float x, float y, float* out) {
  const int x0 = int(x), y0 = int(y);
  const int x1 = x0 + 1 < img.width ? x0 + 1 : x0, y1 = y0 + 1 < img.height ? y0 + 1 : y0;
  const float ax = x - float(x0), ay = y - float(y0);
  for (int c = 0; c < C; ++c) {
    out[c] = (1.f - ay) * ((1.f - ax) * ray_at(img, x0, y0, c) + ax * ray_at(img, x1, y0, c)) +
             ay * ((1.f - ax) * ray_at(img, x0, y1, c) + ax * ray_at(img, x1, y1, c));
  }
}

/// ‖normalize(r(p)) − q‖² and, optionally, the 3×2 J and e at p.
template <class Img>
RAYSLAM_HD inline float ray_cost(const Img& img, const Eigen::Vector2f& p,
                                 const Eigen::Vector3f& q, Eigen::Matrix<float, 3, 2>* J = nullptr,
                                 Eigen::Vector3f* e = nullptr) {
  float s[9];
  if (J) {
    sample<9>(img, p.x(), p.y(), s);
  } else {
    sample<3>(img, p.x(), p.y(), s);
  }
  const Eigen::Vector3f r(s[0], s[1], s[2]);
  const Eigen::Vector3f err = r / r.norm() - q;
  if (J) {
    J->col(0) = Eigen::Vector3f(s[3], s[4], s[5]);
    J->col(1) = Eigen::Vector3f(s[6], s[7], s[8]);
  }
  if (e) *e = err;
  return err.squaredNorm();
}

/// LM iterations for K target rays q[k] from the initial pixels p[k] (updated in place), in lockstep: each lane's
/// arithmetic is that of K = 1, and the K dependency chains (sample → normalise → solve → sample) overlap on a
/// CPU core, where one alone leaves it waiting on latency. converged[k] as project_ray returns it.
template <int K, class Img>
RAYSLAM_HD inline void project_rays_lockstep(const Img& img, const Eigen::Vector3f (&q)[K], Eigen::Vector2f (&p)[K],
                                             bool (&converged)[K], const MatchParams& prm) {
  const detail::LmBounds box = detail::lm_bounds(img);
  const float umin = box.umin, vmin = box.vmin, uhi = box.umax, vhi = box.vmax;
  // The trial point is evaluated with its Jacobian, so an accepted step carries cost, J and e into the next
  // iteration and a rejected one keeps them: one 9-channel sample per iteration (channels 0–2 of a 9-channel
  // sample are the 3-channel sample's values, so the numbers are those of evaluating each point afresh).
  Eigen::Matrix<float, 3, 2> J[K];
  Eigen::Vector3f e[K];
  float cost[K], lambda[K];
  for (int k = 0; k < K; ++k) {
    converged[k] = false;
    lambda[k] = prm.lambda_init;
    p[k].x() = detail::clampf(p[k].x(), umin, uhi);
    p[k].y() = detail::clampf(p[k].y(), vmin, vhi);
    if (prm.max_iter > 0) cost[k] = ray_cost(img, p[k], q[k], &J[k], &e[k]);
  }
  for (int it = 0; it < prm.max_iter; ++it) {
    for (int k = 0; k < K; ++k) {
      // (JᵀJ + λI)δ = −Jᵀe in closed form.
      const Eigen::Matrix<float, 3, 2>& Jk = J[k];
      const float a = Jk.col(0).squaredNorm() + lambda[k], b = Jk.col(0).dot(Jk.col(1));
      const float d = Jk.col(1).squaredNorm() + lambda[k];
      const float g0 = -Jk.col(0).dot(e[k]), g1 = -Jk.col(1).dot(e[k]);
      const float det = a * d - b * b;
      Eigen::Vector2f pn((d * g0 - b * g1) / det, (a * g1 - b * g0) / det);
      pn += p[k];
      pn.x() = detail::clampf(pn.x(), umin, uhi);
      pn.y() = detail::clampf(pn.y(), vmin, vhi);
      Eigen::Matrix<float, 3, 2> Jn;
      Eigen::Vector3f en;
      const float cost_new = ray_cost(img, pn, q[k], &Jn, &en);
      if (cost_new < cost[k]) {
        p[k] = pn;
        cost[k] = cost_new, J[k] = Jn, e[k] = en;
        lambda[k] *= 0.1f;
        converged[k] = cost_new < prm.convergence_thresh;
      } else {
        lambda[k] *= 10.f;
        converged[k] = cost[k] < prm.convergence_thresh;
      }
    }
  }
}

/// LM iterations for one target ray q from the initial pixel p (updated in place). Returns `converged`.
template <class Img>
RAYSLAM_HD inline bool project_ray(const Img& img, const Eigen::Vector3f& q, Eigen::Vector2f& p,
                                   const MatchParams& prm) {
  const Eigen::Vector3f qs[1] = {q};
  Eigen::Vector2f ps[1] = {p};
  bool converged[1];
  project_rays_lockstep<1>(img, qs, ps, converged, prm);
  p = ps[0];
  return converged[0];
}

}  // namespace match
}  // namespace rayslam
