#pragma once
// Normals from the moments of a coarse voxel grid: one PCA per occupied
// voxel instead of one neighbourhood search per point (features/normals.hpp).
//
// Each voxel keeps its point count, centroid and scatter matrix. A voxel's
// neighbourhood is the `neighbour_voxels` nearest voxel centroids (itself
// included) within `radius`; their moments pooled (parallel-axis theorem) are
// exactly the covariance of all the points in those voxels, so dense voxels
// weigh as many points as they hold. Every point takes its voxel's normal,
// flipped to face the viewpoint. On a 16384-point KITTI cloud at 1 m voxels
// this is ~3.5 k PCAs instead of 16384 searches of 48 neighbours
// (docs/pipeline.md has the accuracy it keeps).
//
// A neighbourhood that is a line (one scan ring on the ground far from a
// sparse sensor) has no plane: its smallest-eigenvalue direction is
// arbitrary between the vertical and the range direction and, turned to face
// the sensor, tilts towards it. Matched against the ring of the next scan,
// which has moved with the vehicle, such tilts pitch every step the same way
// (docs/pipeline.md: 13% drift on a simulated VLP-32C). Those voxels get a
// zero normal, "no plane here", which every consumer of the refinement's
// normals skips (`min_spread_ratio`; 0, the default, keeps every normal).
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/core/validate.hpp"
#include "eadreg/features/normals.hpp"
#include "eadreg/sampling/voxel_grid.hpp"
#include "eadreg/search/kdtree.hpp"

namespace eadreg {

/// Options of estimate_voxel_normals().
struct VoxelNormalOptions {
  float voxel = 1.0f;                  ///< edge of the moment grid (m), finite and > 0
  std::size_t neighbour_voxels = 8;    ///< voxels pooled per voxel (itself included), >= 1
  float radius = 3.0f;                 ///< pooled voxels' centroids are strictly closer than this (m)
  /// A neighbourhood whose middle covariance eigenvalue is below this share
  /// of its largest is a line and gets a zero normal; 0 keeps every normal.
  float min_spread_ratio = 0.0f;
  Eigen::Vector3f viewpoint = Eigen::Vector3f::Zero();  ///< normals face it (the sensor, scan frame)
};

/// Throws invalid_argument on options estimate_voxel_normals() cannot use.
inline void require_valid(const VoxelNormalOptions& options, const std::string& what) {
  if (!(options.voxel > 0.0f) || !std::isfinite(options.voxel)) {
    throw invalid_argument(what + ": voxel must be finite and > 0, found " + std::to_string(options.voxel));
  }
  if (options.neighbour_voxels < 1) throw invalid_argument(what + ": neighbour_voxels must be >= 1");
  require_valid_neighbourhood(Neighbourhood{options.radius, 0}, what);
  if (!(options.min_spread_ratio >= 0.0f && options.min_spread_ratio <= 1.0f)) {
    throw invalid_argument(what + ": min_spread_ratio must be in [0, 1], found " + std::to_string(options.min_spread_ratio));
  }
  if (!options.viewpoint.allFinite()) throw invalid_argument(what + ": viewpoint is not finite");
}

/// A normal for every column of `cloud` (3xN): its voxel's pooled PCA, a
/// unit vector facing the viewpoint, or zero where the neighbourhood is a line.
/// `threads` > 1 takes effect when compiled with OpenMP; the result does not
/// depend on it.
inline Points3f estimate_voxel_normals(const Points3f& cloud, const VoxelNormalOptions& options = {},
                                       int threads = 1) {
  require_valid(options, "estimate_voxel_normals");
  if (threads < 1) throw invalid_argument("estimate_voxel_normals: threads must be >= 1, found " + std::to_string(threads));
  const VoxelGridResult grid = voxel_grid(cloud, VoxelGridParams{options.voxel, VoxelMode::centroid});
  const auto voxels = static_cast<std::size_t>(grid.points.cols());

  // Scatter of each voxel about its own centroid, in double.
  std::vector<Eigen::Matrix3d> scatter(voxels, Eigen::Matrix3d::Zero());
  for (Eigen::Index i = 0; i < cloud.cols(); ++i) {
    const std::uint32_t v = grid.voxel_of_point[static_cast<std::size_t>(i)];
    const Eigen::Vector3d d = (cloud.col(i) - grid.points.col(v)).cast<double>();
    scatter[v].noalias() += d * d.transpose();
  }

  const KdTree3f centroids(grid.points);
  std::vector<Eigen::Vector3f> voxel_normal(voxels);
  const std::size_t k = std::min(options.neighbour_voxels, voxels);
#ifdef _OPENMP
#pragma omp parallel num_threads(threads)
#endif
  {
    std::vector<std::uint32_t> idx(k);
    std::vector<float> d2(k);
#ifdef _OPENMP
#pragma omp for schedule(static)
#endif
    for (Eigen::Index v = 0; v < static_cast<Eigen::Index>(voxels); ++v) {
      const Eigen::Vector3f at = grid.points.col(v);
      const std::size_t found = centroids.knn_within(at, k, options.radius, idx.data(), d2.data());
      // Pooled about the query voxel's centroid (offsets of a few metres: no
      // cancellation): sum of scatters plus n_j (c_j - at)(c_j - at)^T.
      double count = 0.0;
      Eigen::Vector3d first = Eigen::Vector3d::Zero();
      Eigen::Matrix3d second = Eigen::Matrix3d::Zero();
      for (std::size_t j = 0; j < found; ++j) {
        const double n_j = grid.counts[idx[j]];
        const Eigen::Vector3d c = (grid.points.col(idx[j]) - at).cast<double>();
        count += n_j;
        first += n_j * c;
        second += scatter[idx[j]] + n_j * c * c.transpose();
      }
      const Eigen::Vector3d mean = first / count;
      const Eigen::Matrix3d cov = second / count - mean * mean.transpose();
      // Oriented per point below; here only the axis matters.
      const LocalShape shape = shape_from_covariance(cov, static_cast<std::size_t>(count), at, options.viewpoint);
      const bool line = !shape.degenerate() && shape.eigenvalues(1) < options.min_spread_ratio * shape.eigenvalues(2);
      voxel_normal[static_cast<std::size_t>(v)] = line ? Eigen::Vector3f::Zero() : shape.normal;
    }
  }

  Points3f normals(3, cloud.cols());
  for (Eigen::Index i = 0; i < cloud.cols(); ++i) {
    const Eigen::Vector3f at = cloud.col(i);
    Eigen::Vector3f n = voxel_normal[grid.voxel_of_point[static_cast<std::size_t>(i)]];
    if (n.dot(options.viewpoint - at) < 0.0f) n = -n;
    normals.col(i) = n;
  }
  return normals;
}

}  // namespace eadreg
