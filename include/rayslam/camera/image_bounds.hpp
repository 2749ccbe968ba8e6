#pragma once
/// \file image_bounds.hpp
/// What every image camera shares: the image-border test and the validation of the intrinsics its make() runs.
#include <Eigen/Core>

#include "rayslam/core/error.hpp"
#include "rayslam/core/hd.hpp"
#include "rayslam/core/scalar.hpp"

namespace rayslam {
namespace camera {

/// Inside [border, W−1−border] × [border, H−1−border]. A negative border accepts projections up to |border| px
/// outside the image (MASt3R-SLAM uses −10).
template <class S>
RAYSLAM_HD inline bool in_image_bounds(const Eigen::Matrix<S, 2, 1>& uv, int width, int height, const S& border) {
  return uv.x() >= border && uv.y() >= border && uv.x() <= S(width - 1) - border && uv.y() <= S(height - 1) - border;
}

namespace detail {

/// make()'s checks (host): focal lengths (p[0], p[1]) finite and positive, every other parameter finite, the image
/// size positive; `Cam::param_name` names a bad parameter.
template <class Cam>
void check_intrinsics(const char* model, const typename Cam::Params& p, int width, int height) {
  RAYSLAM_CHECK(sm::isfinite(p[0]) && sm::isfinite(p[1]) && p[0] > 0 && p[1] > 0,
                model << ": focal lengths must be finite and positive, got fx=" << p[0] << " fy=" << p[1]);
  for (int k = 2; k < Cam::ParamDim; ++k)
    RAYSLAM_CHECK(sm::isfinite(p[k]), model << ": parameter " << Cam::param_name(k) << " is not finite: " << p[k]);
  RAYSLAM_CHECK(width > 0 && height > 0, model << ": image size must be positive, got " << width << "x" << height);
}

}  // namespace detail
}  // namespace camera
}  // namespace rayslam
