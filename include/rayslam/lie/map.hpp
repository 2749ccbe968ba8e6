#pragma once
/// \file map.hpp
/// rayslam::lie::Map<G> views the parameters of group G in caller memory (e.g. a PyTorch or CUDA buffer laid out
/// as lietorch does); Map<const G> is the read-only view. Specialised in each group's header.
namespace rayslam {
namespace lie {
template <class G>
class Map;
}  // namespace lie
}  // namespace rayslam
