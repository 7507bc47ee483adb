#pragma once
// Preprocessing as in the paper (section 4.1): a voxel grid (0.3 m), then a
// seeded random subset of a fixed size (16384), padded by repetition when the
// grid leaves fewer points. The pipeline then stores the subset in the order
// of its k-d tree's leaves (spatially_ordered_tree).
#include <cstdint>
#include <memory>
#include <vector>

#include "eadreg/sampling/random_subset.hpp"
#include "eadreg/sampling/voxel_grid.hpp"
#include "eadreg/search/kdtree.hpp"

namespace eadreg {

struct PreprocessResult {
  /// point_count columns (repeats when padded), in the voxel grid's order
  Points3f points;
  Eigen::Index voxels = 0;     ///< distinct points the voxel grid kept
};

struct Preprocessor {
  VoxelGridParams voxel{};
  std::size_t point_count = 16384;

  PreprocessResult operator()(const Points3f& raw, std::uint64_t seed) const {
    VoxelGridResult grid = voxel_grid(raw, voxel);
    PreprocessResult out;
    out.voxels = grid.points.cols();
    // The random subset's points in the grid's order (a scan's order, much
    // more coherent in space than the draw's): the k-d tree built on them
    // next takes ~30% less time.
    const std::vector<std::uint32_t> drawn =
        random_subset_indices(static_cast<std::size_t>(grid.points.cols()), point_count, seed);
    std::vector<std::uint32_t> copies(static_cast<std::size_t>(grid.points.cols()), 0);
    for (const std::uint32_t i : drawn) ++copies[i];
    std::vector<std::uint32_t> in_grid_order;  // a counting sort of `drawn`
    in_grid_order.reserve(drawn.size());
    for (std::uint32_t i = 0; i < copies.size(); ++i) in_grid_order.insert(in_grid_order.end(), copies[i], i);
    out.points = grid.points(Eigen::all, in_grid_order);
    return out;
  }
};

/// The k-d tree of a preprocessed cloud with its points stored in leaf order
/// (KdTree3f::reorder_by_leaves); its points() are the pipeline's dense
/// cloud. Walks through the cloud (the refinement, its checks, the normals)
/// then query one part of a tree after another, ~25% faster than in the
/// subset's random order; an even stride through the cloud is an even
/// subsample in space (docs/pipeline.md).
inline std::unique_ptr<KdTree3f> spatially_ordered_tree(Points3f points) {
  auto tree = std::make_unique<KdTree3f>(std::move(points));
  tree->reorder_by_leaves();
  return tree;
}

}  // namespace eadreg
