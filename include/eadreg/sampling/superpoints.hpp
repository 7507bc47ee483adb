#pragma once
// Multi-level superpoints by WFPS (paper §3.1), nested as in HRegNet: the
// largest level is drawn from the dense cloud, each smaller level from the
// level above it (1024 from dense, 512 from those 1024, 256 from those 512).
// σ is computed once on the dense cloud by the weight policy and reused at
// the picked points, so every level sees the same weights for a point.
// Indices always refer to the dense cloud.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <numeric>
#include <string>
#include <utility>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/core/validate.hpp"
#include "eadreg/sampling/wfps.hpp"

namespace eadreg {

/// One level of superpoints.
struct SuperpointLevel {
  std::vector<std::uint32_t> indices;  ///< into the dense cloud, in WFPS pick order
  Points3f points;                     ///< dense.col(indices[j]) for every j
};

/// Superpoint detector: `levels[i]` of the result has `sizes[i]` points.
/// Sizes are listed coarse to fine (256, 512, 1024 by default) and may come
/// in any order; sampling runs from the largest down, each level nested in
/// the next larger one.
template <class WeightPolicy = UniformWeights>
struct SuperpointDetector {
  std::vector<std::size_t> sizes{256, 512, 1024};
  Wfps<WeightPolicy> wfps{};

  /// Throws invalid_argument when a size is 0 or the dense cloud has fewer
  /// points than the largest level (no silent padding), or on NaN/Inf.
  std::vector<SuperpointLevel> operator()(const Points3f& dense) const {
    require_finite_cloud(dense, 1, "SuperpointDetector");
    if (sizes.empty()) throw invalid_argument("SuperpointDetector: no level sizes given");
    for (std::size_t s : sizes) {
      if (s == 0) throw invalid_argument("SuperpointDetector: a level size is 0");
    }
    const std::size_t largest = *std::max_element(sizes.begin(), sizes.end());
    if (largest > static_cast<std::size_t>(dense.cols())) {
      throw invalid_argument("SuperpointDetector: the largest level has " + std::to_string(largest) +
                             " superpoints but the dense cloud only " + std::to_string(dense.cols()) +
                             " points; eadreg does not pad (pad the cloud first, or ask for fewer)");
    }
    Eigen::VectorXf dense_sigma;
    if constexpr (!Wfps<WeightPolicy>::uniform) dense_sigma = wfps.sigma(dense);

    // Largest first; each level samples the previous one.
    std::vector<std::size_t> order(sizes.size());
    std::iota(order.begin(), order.end(), std::size_t{0});
    std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return sizes[a] > sizes[b]; });

    std::vector<SuperpointLevel> levels(sizes.size());
    std::vector<std::uint32_t> parent_indices(static_cast<std::size_t>(dense.cols()));
    std::iota(parent_indices.begin(), parent_indices.end(), 0u);
    Points3f parent_points = dense;
    Eigen::VectorXf parent_sigma = dense_sigma;
    for (std::size_t level : order) {
      const std::vector<std::uint32_t> local = wfps.sample_with_sigma(parent_points, parent_sigma, sizes[level]);
      SuperpointLevel& out = levels[level];
      out.indices.resize(local.size());
      out.points.resize(3, static_cast<Eigen::Index>(local.size()));
      Eigen::VectorXf sigma(Wfps<WeightPolicy>::uniform ? 0 : static_cast<Eigen::Index>(local.size()));
      for (std::size_t j = 0; j < local.size(); ++j) {
        out.indices[j] = parent_indices[local[j]];
        out.points.col(static_cast<Eigen::Index>(j)) = parent_points.col(local[j]);
        if constexpr (!Wfps<WeightPolicy>::uniform) sigma(static_cast<Eigen::Index>(j)) = parent_sigma(local[j]);
      }
      parent_indices = out.indices;
      parent_points = out.points;
      parent_sigma = std::move(sigma);
    }
    return levels;
  }
};

}  // namespace eadreg
