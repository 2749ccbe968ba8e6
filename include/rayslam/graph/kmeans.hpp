#pragma once
/// \file kmeans.hpp
/// Deprecated: k-means and feature sets live in rayslam/retrieval/kmeans.hpp (namespace rayslam::retrieval). This
/// header keeps the old names in rayslam::graph for existing code.
#include "rayslam/retrieval/kmeans.hpp"

namespace rayslam {
namespace graph {
using FeatureSet [[deprecated("use rayslam::retrieval::FeatureSet")]] = retrieval::FeatureSet;
using retrieval::kmeans;
using retrieval::nearest_centre;
using retrieval::squared_distance;
}  // namespace graph
}  // namespace rayslam
