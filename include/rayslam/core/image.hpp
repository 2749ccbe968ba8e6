#pragma once
/// \file image.hpp
/// Strided views over caller memory: an H×W image of C-channel pixels, row-major, pixel (u, v) at
/// data[v·row_stride + u·C] (row_stride in elements, ≥ W·C). Pointmaps are ImageView<S, 3> in the frame the API names;
/// the linear pixel index is n = u + W·v. Views never own or copy; check() validates a view at the API boundary.
#include <cstddef>
#include <limits>
#include <type_traits>

#include <Eigen/Core>

#include "rayslam/core/error.hpp"
#include "rayslam/core/hd.hpp"
#include "rayslam/core/scalar.hpp"

namespace rayslam {

/// The most pixels an image may have: 2²⁸ (16384 × 16384). Pixel indices are int and a pointmap has 3 floats a pixel
/// (3·2²⁸ < 2³¹), so every index and byte count below stays exact.
constexpr long long kMaxImagePixels = 1LL << 28;

/// Checks a width × height (multiplied in 64 bits, so no product wraps) and returns the pixel count.
inline std::size_t check_image_size(long long width, long long height, const char* what) {
  RAYSLAM_CHECK(width > 0 && height > 0, what << ": image size must be positive, got " << width << "x" << height);
  RAYSLAM_CHECK(width <= kMaxImagePixels && height <= kMaxImagePixels && width * height <= kMaxImagePixels,
                what << ": image size " << width << "x" << height << " is above the limit of " << kMaxImagePixels
                     << " pixels");
  return std::size_t(width * height);
}

template <class T, int C>
struct ImageView {
  using Element = T;
  static constexpr int channels = C;
  T* data = nullptr;
  int width = 0;
  int height = 0;
  std::ptrdiff_t row_stride = 0;  ///< elements between the starts of two rows

  ImageView() = default;
  RAYSLAM_HD ImageView(T* d, int w, int h, std::ptrdiff_t stride = -1)
      : data(d), width(w), height(h), row_stride(stride < 0 ? std::ptrdiff_t(w) * C : stride) {}
  /// A const view of a mutable one.
  template <class U, class = std::enable_if_t<std::is_same<const U, T>::value>>
  RAYSLAM_HD ImageView(const ImageView<U, C>& o) : data(o.data), width(o.width), height(o.height),
                                                   row_stride(o.row_stride) {}

  RAYSLAM_HD int size() const { return width * height; }
  RAYSLAM_HD T* at(int u, int v) const { return data + std::ptrdiff_t(v) * row_stride + std::ptrdiff_t(u) * C; }
  RAYSLAM_HD T* at(int n) const { return at(n % width, n / width); }
  RAYSLAM_HD bool contains(int u, int v) const { return u >= 0 && v >= 0 && u < width && v < height; }

  /// Throws rayslam::Error when the view is unusable: null data, a size that is not positive or above
  /// kMaxImagePixels, a stride shorter than a row.
  void check(const char* name) const {
    check_image_size(width, height, name);
    RAYSLAM_CHECK(data != nullptr, name << ": null data");
    RAYSLAM_CHECK(row_stride >= std::ptrdiff_t(width) * C,
                  name << ": row stride " << row_stride << " is shorter than a row (" << width * C << " elements)");
  }
  /// check() plus a required size.
  void check(const char* name, int w, int h) const {
    check(name);
    RAYSLAM_CHECK(width == w && height == h,
                  name << ": expected " << w << "x" << h << ", got " << width << "x" << height);
  }
};

template <class S>
using PointmapView = ImageView<S, 3>;

/// The 3-vector at pixel n of a pointmap view.
template <class T>
RAYSLAM_HD inline Eigen::Matrix<std::remove_const_t<T>, 3, 1> point_at(const ImageView<T, 3>& v, int n) {
  const T* p = v.at(n);
  return Eigen::Matrix<std::remove_const_t<T>, 3, 1>(p[0], p[1], p[2]);
}

/// Sample of a pointmap at the continuous pixel (x, y) ∈ [0, W−1]×[0, H−1] (false outside). When all four corners lie well in front
/// (z > 0.2‖X‖) the projective ray X/z and the inverse depth 1/z are interpolated bilinearly — exact for a plane seen
/// by a pinhole-like camera, where both are affine in the pixel — otherwise X itself. Returns false (and NaN) when a
/// corner is non-finite or the corners straddle a depth edge: their ranges ‖X‖ differ by more than
/// `max_rel_range_step` of the sampled range.
template <class T>
RAYSLAM_HD inline bool bilinear_point(const ImageView<T, 3>& v, double x, double y, Eigen::Vector3d* out,
                                      double max_rel_range_step = 0.05) {
  if (!(x >= 0 && y >= 0 && x <= v.width - 1 && y <= v.height - 1)) {  // outside the pixel centres: no data
    out->setConstant(std::numeric_limits<double>::quiet_NaN());
    return false;
  }
  const int x0 = int(x), y0 = int(y);
  const int x1 = x0 + 1 < v.width ? x0 + 1 : x0, y1 = y0 + 1 < v.height ? y0 + 1 : y0;
  const double ax = x - x0, ay = y - y0;
  const Eigen::Vector3d p00 = point_at(v, x0 + v.width * y0).template cast<double>();
  const Eigen::Vector3d p10 = point_at(v, x1 + v.width * y0).template cast<double>();
  const Eigen::Vector3d p01 = point_at(v, x0 + v.width * y1).template cast<double>();
  const Eigen::Vector3d p11 = point_at(v, x1 + v.width * y1).template cast<double>();
  const double w00 = (1 - ay) * (1 - ax), w10 = (1 - ay) * ax, w01 = ay * (1 - ax), w11 = ay * ax;
  const bool front = p00.z() > 0.2 * p00.norm() && p10.z() > 0.2 * p10.norm() && p01.z() > 0.2 * p01.norm() &&
                     p11.z() > 0.2 * p11.norm();
  if (front) {
    const Eigen::Vector3d ray = w00 * p00 / p00.z() + w10 * p10 / p10.z() + w01 * p01 / p01.z() + w11 * p11 / p11.z();
    const double inv_z = w00 / p00.z() + w10 / p10.z() + w01 / p01.z() + w11 / p11.z();
    *out = ray / inv_z;
  } else {
    *out = w00 * p00 + w10 * p10 + w01 * p01 + w11 * p11;
  }
  const double r00 = p00.norm(), r10 = p10.norm(), r01 = p01.norm(), r11 = p11.norm();
  const double lo = r00 < r10 ? (r00 < r01 ? (r00 < r11 ? r00 : r11) : (r01 < r11 ? r01 : r11))
                              : (r10 < r01 ? (r10 < r11 ? r10 : r11) : (r01 < r11 ? r01 : r11));
  const double hi = r00 > r10 ? (r00 > r01 ? (r00 > r11 ? r00 : r11) : (r01 > r11 ? r01 : r11))
                              : (r10 > r01 ? (r10 > r11 ? r10 : r11) : (r01 > r11 ? r01 : r11));
  const Eigen::Vector3d& o = *out;
  const bool finite = sm::isfinite(o.x()) && sm::isfinite(o.y()) && sm::isfinite(o.z());
  const bool ok = finite && hi - lo <= max_rel_range_step * sm::sqrt(o.squaredNorm());
  if (!ok) out->setConstant(std::numeric_limits<double>::quiet_NaN());
  return ok;
}

}  // namespace rayslam
