#pragma once
/// \file retrieval.hpp
/// Deprecated: retrieval lives in rayslam/retrieval/retrieval.hpp (namespace rayslam::retrieval). This header keeps
/// the old names in rayslam::graph for existing code.
#include "rayslam/graph/kmeans.hpp"
#include "rayslam/retrieval/retrieval.hpp"

namespace rayslam {
namespace graph {
using RetrievalCandidate [[deprecated("use rayslam::retrieval::RetrievalCandidate")]] = retrieval::RetrievalCandidate;
using AsmkParams [[deprecated("use rayslam::retrieval::AsmkParams")]] = retrieval::AsmkParams;
using AsmkRetrieval [[deprecated("use rayslam::retrieval::AsmkRetrieval")]] = retrieval::AsmkRetrieval;
}  // namespace graph
}  // namespace rayslam
