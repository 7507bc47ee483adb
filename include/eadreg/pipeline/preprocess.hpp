#pragma once
// Preprocessing as in the paper (section 4.1): a voxel grid (0.3 m), then a
// seeded random subset of a fixed size (16384), padded by repetition when the
// grid leaves fewer points.
#include <cstdint>

#include "eadreg/sampling/random_subset.hpp"
#include "eadreg/sampling/voxel_grid.hpp"

namespace eadreg {

struct PreprocessResult {
  Points3f points;             ///< point_count columns (repeats when padded)
  Eigen::Index voxels = 0;     ///< distinct points the voxel grid kept
};

struct Preprocessor {
  VoxelGridParams voxel{};
  std::size_t point_count = 16384;

  PreprocessResult operator()(const Points3f& raw, std::uint64_t seed) const {
    VoxelGridResult grid = voxel_grid(raw, voxel);
    PreprocessResult out;
    out.voxels = grid.points.cols();
    out.points = random_subset(grid.points, point_count, seed).points;
    return out;
  }
};

}  // namespace eadreg
