#pragma once
/// \file correspondence.hpp
/// The one gate that turns a dense match into a correspondence for a residual model, shared by the tracker (the
/// measurement is the keyframe pixel, the source its match in the frame) and the backend (the source is keyframe j's
/// pixel, the measurement its match in keyframe i), on every policy.
///
/// Pixel n of the anchor image and its matched pixel m = idx[n] (range-checked by the caller) give a correspondence
/// when q[n] > Q_conf, both average confidences exceed C_conf and both points are finite. The matched side is sampled
/// at the sub-pixel match p_sub[n] when given (core/image.hpp's bilinear_point; false across a depth edge), else at
/// m. The points then go through the model's prepare_source / prepare_measurement at their pixels.
#include <Eigen/Core>

#include "rayslam/core/hd.hpp"
#include "rayslam/core/image.hpp"
#include "rayslam/core/scalar.hpp"
#include "rayslam/data/dense_matches.hpp"

namespace rayslam {
namespace residual {

/// Which side of the correspondence the matched pixel m is.
enum class MatchedSide { source, measurement };

template <class Model>
RAYSLAM_HD inline bool gate_correspondence(const Model& model, float C_conf, float Q_conf, const DenseMatchesView& mt,
                                           const PointmapView<const float>& X_anchor,
                                           const ImageView<const float, 1>& C_anchor,
                                           const PointmapView<const float>& X_matched,
                                           const ImageView<const float, 1>& C_matched, int n, int m, MatchedSide side,
                                           Eigen::Vector3d& xs_out, Eigen::Vector3d& xm_out, double& um,
                                           double& vm) {
  if (!(mt.q[n] > Q_conf)) return false;
  if (!(C_matched.at(m)[0] > C_conf) || !(C_anchor.at(n)[0] > C_conf)) return false;
  Eigen::Vector3d xmatch = point_at(X_matched, m).template cast<double>();
  double u_match = m % X_matched.width, v_match = m / X_matched.width;
  if (mt.p_sub) {
    u_match = mt.p_sub[2 * n];
    v_match = mt.p_sub[2 * n + 1];
    if (!bilinear_point(X_matched, u_match, v_match, &xmatch)) return false;
  }
  const Eigen::Vector3d xanchor = point_at(X_anchor, n).template cast<double>();
  if (!sm::all_finite(xmatch) || !sm::all_finite(xanchor)) return false;
  const double u_anchor = n % X_anchor.width, v_anchor = n / X_anchor.width;
  if (side == MatchedSide::source) {
    um = u_anchor;
    vm = v_anchor;
    xs_out = model.prepare_source(xmatch, u_match, v_match);
    xm_out = model.prepare_measurement(xanchor, um, vm);
  } else {
    um = u_match;
    vm = v_match;
    xs_out = model.prepare_source(xanchor, u_anchor, v_anchor);
    xm_out = model.prepare_measurement(xmatch, um, vm);
  }
  return true;
}

}  // namespace residual
}  // namespace rayslam
