#pragma once
// Voxel-grid downsampling (preprocessing, default voxel 0.3 m as HRegNet).
//
// A point p falls in the voxel floor(p / voxel_size) (per axis, computed in
// double), so the grid is aligned with the frame's origin whatever the
// cloud's extent. Voxels are numbered relative to the cloud's lowest voxel,
// which keeps large coordinates (UTM, ~1e6 m) exact; a cloud may span at most
// 2^21 voxels per axis (629 km at 0.3 m), otherwise invalid_argument.
//
// Modes:
//   first    - keep, per voxel, the input point with the lowest index (the
//              first in input order). Like HRegNet, the result is a subset of
//              the input points.
//   centroid - the mean of the voxel's points (summed in double).
// Output voxels are in order of first appearance in the input, so the result
// is deterministic and independent of hashing.
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/point_traits.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/core/validate.hpp"

namespace eadreg {

/// Which point represents a voxel.
enum class VoxelMode { first, centroid };

/// Parameters of voxel_grid().
struct VoxelGridParams {
  double voxel_size = 0.3;  // metres, > 0
  VoxelMode mode = VoxelMode::first;
};

/// Output of voxel_grid(): one entry per occupied voxel, in order of first
/// appearance in the input.
struct VoxelGridResult {
  Points3f points;                           // 3 x V: kept point (first) or centroid
  std::vector<std::uint32_t> first_indices;  // input index of each voxel's first point
  std::vector<std::uint32_t> counts;         // input points in each voxel
  std::vector<std::uint32_t> voxel_of_point; // voxel of each input point
};

/// Largest number of voxels a cloud may span along one axis (21 bits each
/// are packed into one 64-bit key).
inline constexpr std::int64_t kVoxelGridMaxVoxelsPerAxis = std::int64_t{1} << 21;

namespace detail {

// Voxel numbers by packed key: linear probing in a power-of-two table at most
// half full. Keys use 63 bits, so all ones marks an empty slot.
class VoxelKeyTable {
 public:
  explicit VoxelKeyTable(std::size_t max_keys) {
    std::size_t capacity = 16;
    int bits = 4;
    while (capacity < 2 * max_keys) capacity *= 2, ++bits;
    keys_.assign(capacity, kEmpty);
    values_.resize(capacity);
    mask_ = capacity - 1;
    shift_ = 64 - bits;
  }
  // The value stored for `key`, or `value` after storing it.
  std::uint32_t find_or_insert(std::uint64_t key, std::uint32_t value) {
    // Fibonacci hashing: the product's high bits depend on every axis.
    std::size_t slot = static_cast<std::size_t>((key * 0x9E3779B97F4A7C15ull) >> shift_);
    while (keys_[slot] != kEmpty) {
      if (keys_[slot] == key) return values_[slot];
      slot = (slot + 1) & mask_;
    }
    keys_[slot] = key;
    values_[slot] = value;
    return value;
  }

 private:
  static constexpr std::uint64_t kEmpty = ~std::uint64_t{0};
  std::vector<std::uint64_t> keys_;
  std::vector<std::uint32_t> values_;
  std::size_t mask_ = 0;
  int shift_ = 60;
};

}  // namespace detail

/// Downsamples a 3xN cloud on a voxel grid. Throws invalid_argument on an
/// empty cloud, NaN/Inf coordinates, a voxel size that is not finite and > 0,
/// or a cloud too large for the voxel size (see the header comment).
inline VoxelGridResult voxel_grid(const Points3f& points, const VoxelGridParams& params = {}) {
  const double voxel = params.voxel_size;
  if (!std::isfinite(voxel) || !(voxel > 0.0)) {
    throw invalid_argument("voxel_grid: voxel_size must be finite and > 0, found " + std::to_string(voxel));
  }
  if (params.mode != VoxelMode::first && params.mode != VoxelMode::centroid) {
    throw invalid_argument("voxel_grid: unknown VoxelMode");
  }
  if (points.cols() > static_cast<Eigen::Index>(std::numeric_limits<std::uint32_t>::max())) {
    throw invalid_argument("voxel_grid: at most 2^32-1 points are supported, found " + std::to_string(points.cols()));
  }
  const auto [lo, hi] = require_finite_extent(points, "voxel_grid");

  // Lowest voxel index per axis and the span in voxels; floor is monotonic,
  // so the extreme voxels are those of the extreme coordinates.
  std::int64_t base[3];
  static const char* const axis_name[3] = {"x", "y", "z"};
  for (int a = 0; a < 3; ++a) {
    const double lo_voxel = std::floor(static_cast<double>(lo(a)) / voxel);
    const double hi_voxel = std::floor(static_cast<double>(hi(a)) / voxel);
    // 2^62 leaves headroom for the subtraction below in int64.
    constexpr double kIndexLimit = 4.611686018427387904e18;
    if (std::abs(lo_voxel) >= kIndexLimit || std::abs(hi_voxel) >= kIndexLimit) {
      throw invalid_argument(std::string("voxel_grid: coordinate / voxel_size out of the 64-bit index range along ") +
                             axis_name[a] + " (voxel_size " + std::to_string(voxel) + ")");
    }
    base[a] = static_cast<std::int64_t>(lo_voxel);
    const std::int64_t span = static_cast<std::int64_t>(hi_voxel) - base[a] + 1;
    if (span > kVoxelGridMaxVoxelsPerAxis) {
      throw invalid_argument(std::string("voxel_grid: the cloud spans ") + std::to_string(span) + " voxels along " +
                             axis_name[a] + " (extent " + std::to_string(static_cast<double>(hi(a)) - lo(a)) +
                             " m at voxel_size " + std::to_string(voxel) + " m); at most " +
                             std::to_string(kVoxelGridMaxVoxelsPerAxis) + " are supported");
    }
  }

  // Hashing the packed key and numbering voxels as they first appear beats
  // sorting the keys by ~4x on a KITTI scan; an open-addressing table of
  // packed keys beats std::unordered_map by ~2x more (bench/README.md).
  const auto n = static_cast<std::size_t>(points.cols());
  detail::VoxelKeyTable voxel_of_key(n);
  VoxelGridResult result;
  result.voxel_of_point.resize(n);
  std::vector<Eigen::Vector3d> sums;
  const bool centroid = params.mode == VoxelMode::centroid;
  for (std::size_t i = 0; i < n; ++i) {
    const auto col = static_cast<Eigen::Index>(i);
    std::uint64_t key = 0;
    for (int a = 0; a < 3; ++a) {
      const auto index = static_cast<std::int64_t>(std::floor(static_cast<double>(points(a, col)) / voxel)) - base[a];
      key |= static_cast<std::uint64_t>(index) << (21 * a);
    }
    const auto next = static_cast<std::uint32_t>(result.first_indices.size());
    const std::uint32_t v = voxel_of_key.find_or_insert(key, next);
    if (v == next) {
      result.first_indices.push_back(static_cast<std::uint32_t>(i));
      result.counts.push_back(0);
      if (centroid) sums.emplace_back(Eigen::Vector3d::Zero());
    }
    ++result.counts[v];
    result.voxel_of_point[i] = v;
    if (centroid) sums[v] += points.col(col).cast<double>();
  }

  const auto voxels = static_cast<Eigen::Index>(result.first_indices.size());
  result.points.resize(3, voxels);
  for (Eigen::Index v = 0; v < voxels; ++v) {
    const auto vi = static_cast<std::size_t>(v);
    if (centroid) {
      result.points.col(v) = (sums[vi] / static_cast<double>(result.counts[vi])).cast<float>();
    } else {
      result.points.col(v) = points.col(static_cast<Eigen::Index>(result.first_indices[vi]));
    }
  }
  return result;
}

/// voxel_grid() for any cloud type with cloud_traits (converted to float once).
template <typename Cloud>
VoxelGridResult voxel_grid(const Cloud& cloud, const VoxelGridParams& params = {}) {
  return voxel_grid(to_points3f(cloud), params);
}

/// Just the downsampled points.
template <typename Cloud>
Points3f voxel_downsample(const Cloud& cloud, double voxel_size = 0.3, VoxelMode mode = VoxelMode::first) {
  return voxel_grid(cloud, VoxelGridParams{voxel_size, mode}).points;
}

}  // namespace eadreg
