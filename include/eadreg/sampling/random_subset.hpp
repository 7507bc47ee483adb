#pragma once
// Random subset of exactly N points (preprocessing, N = 16384 by default in
// the pipeline), seeded with std::mt19937_64.
//
// With M >= N input points: N distinct indices drawn uniformly without
// replacement (a partial Fisher-Yates shuffle), in the random order drawn.
// With M < N (padding by repetition, as HRegNet): first all M indices in a
// random order, then N - M indices drawn uniformly with replacement.
// The pipeline stores the subset in its k-d tree's leaf order afterwards
// (spatially_ordered_tree, pipeline/preprocess.hpp), so its weighted
// farthest-point sampling starts from the first leaf's point.
//
// The draws use std::uniform_int_distribution, so a seed gives the same
// result on every run with the same standard library.
#include <cstdint>
#include <limits>
#include <numeric>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/point_traits.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/core/validate.hpp"

namespace eadreg {

/// Output of random_subset(): points.col(j) is input point indices[j].
struct SubsetResult {
  Points3f points;                     // 3 x N
  std::vector<std::uint32_t> indices;  // N indices into the input
};

/// The N indices random_subset() would pick from a cloud of `cloud_size`
/// points. Throws invalid_argument when either size is 0.
inline std::vector<std::uint32_t> random_subset_indices(std::size_t cloud_size, std::size_t n, std::uint64_t seed) {
  if (cloud_size == 0) throw invalid_argument("random_subset: the input cloud is empty");
  if (n == 0) throw invalid_argument("random_subset: the requested number of points must be > 0");
  if (cloud_size > std::numeric_limits<std::uint32_t>::max()) {
    throw invalid_argument("random_subset: at most 2^32-1 input points are supported, found " +
                           std::to_string(cloud_size));
  }
  std::mt19937_64 rng(seed);
  std::vector<std::uint32_t> order(cloud_size);
  std::iota(order.begin(), order.end(), 0u);
  const std::size_t distinct = n < cloud_size ? n : cloud_size;
  // Partial Fisher-Yates: position i receives a uniform pick from the rest.
  for (std::size_t i = 0; i < distinct && i + 1 < cloud_size; ++i) {
    std::uniform_int_distribution<std::size_t> pick(i, cloud_size - 1);
    std::swap(order[i], order[pick(rng)]);
  }
  order.resize(distinct);
  if (n > cloud_size) {
    std::uniform_int_distribution<std::uint32_t> repeat(0, static_cast<std::uint32_t>(cloud_size - 1));
    order.reserve(n);
    while (order.size() < n) order.push_back(repeat(rng));
  }
  return order;
}

/// Exactly `n` points of a 3xN cloud, chosen at random with `seed` (see the
/// header comment for the padding rule). Throws invalid_argument on an empty
/// cloud, n = 0 or NaN/Inf coordinates.
inline SubsetResult random_subset(const Points3f& points, std::size_t n, std::uint64_t seed) {
  require_finite_cloud(points, 1, "random_subset");
  SubsetResult result;
  result.indices = random_subset_indices(static_cast<std::size_t>(points.cols()), n, seed);
  result.points.resize(3, static_cast<Eigen::Index>(n));
  for (std::size_t j = 0; j < n; ++j) {
    result.points.col(static_cast<Eigen::Index>(j)) = points.col(static_cast<Eigen::Index>(result.indices[j]));
  }
  return result;
}

/// random_subset() for any cloud type with cloud_traits.
template <typename Cloud>
SubsetResult random_subset(const Cloud& cloud, std::size_t n, std::uint64_t seed) {
  return random_subset(to_points3f(cloud), n, seed);
}

}  // namespace eadreg
