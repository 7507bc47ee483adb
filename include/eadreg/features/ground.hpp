#pragma once
// Ground superpoints, to keep them out of coarse matching. Ground returns
// lie on the sensor's scan rings, which travel with the sensor: two scans
// taken metres apart show the same rings at the same ranges, so ground
// descriptors match best at the *identity* and outvote the true motion in
// the consistency gate. On simulated VLP-16 rural pairs this was the main
// failure (coarse answers off by the distance driven, docs/ablations.md).
// Assumes z is up in each cloud's frame (a level-mounted LiDAR).
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/features/normals.hpp"
#include "eadreg/search/kdtree.hpp"

namespace eadreg {

struct GroundMaskOptions {
  float min_normal_z = 0.97f;  ///< |n_z| at least this: a horizontal surface (within ~14 degrees)
  float band_m = 1.5f;         ///< within this height of the ground level (m); 1.0 m: VLP-16 rural recall 77.5% instead of 96.2%
  std::size_t min_horizontal = 10;  ///< fewer horizontal superpoints: no ground level, nothing masked
};

/// true for each superpoint on the ground: a horizontal surface within
/// `band_m` of the ground level, the median height of all horizontal
/// superpoints. `n` holds their unit normals (3xN, column i for superpoint i).
inline std::vector<bool> ground_superpoints(const Points3f& superpoints, const Points3f& n,
                                            const GroundMaskOptions& options = {}) {
  if (!(options.band_m >= 0.0f) || !(options.min_normal_z >= 0.0f && options.min_normal_z <= 1.0f)) {
    throw invalid_argument("ground_superpoints: band_m must be >= 0 and min_normal_z in [0, 1]");
  }
  if (n.cols() != superpoints.cols()) {
    throw invalid_argument("ground_superpoints: " + std::to_string(n.cols()) + " normals for " +
                           std::to_string(superpoints.cols()) + " superpoints");
  }
  std::vector<bool> ground(static_cast<std::size_t>(superpoints.cols()), false);
  if (superpoints.cols() == 0) return ground;
  std::vector<float> heights;
  for (Eigen::Index i = 0; i < superpoints.cols(); ++i) {
    if (std::abs(n(2, i)) >= options.min_normal_z) heights.push_back(superpoints(2, i));
  }
  if (heights.size() < options.min_horizontal) return ground;
  const auto middle = heights.begin() + static_cast<std::ptrdiff_t>(heights.size() / 2);
  std::nth_element(heights.begin(), middle, heights.end());
  const float ground_level = *middle;
  for (Eigen::Index i = 0; i < superpoints.cols(); ++i) {
    ground[static_cast<std::size_t>(i)] =
        std::abs(n(2, i)) >= options.min_normal_z && std::abs(superpoints(2, i) - ground_level) <= options.band_m;
  }
  return ground;
}

/// The same with the normals estimated at the superpoints from the dense
/// cloud of `dense_tree`.
inline std::vector<bool> ground_superpoints(const KdTree3f& dense_tree, const Points3f& superpoints,
                                            const NormalOptions& normals, const GroundMaskOptions& options = {}) {
  return ground_superpoints(superpoints, estimate_normals_at(dense_tree, superpoints, normals), options);
}

}  // namespace eadreg
