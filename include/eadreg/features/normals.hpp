#pragma once
// Surface normals by PCA of a point's neighbourhood in the dense cloud, and
// the local shape (covariance eigenvalues) that features/uncertainty.hpp and
// the saliency weights of sampling/wfps.hpp reuse.
//
// A neighbourhood is every dense point within `radius` of the query (strictly
// closer, as nanoflann's radius search), capped to the `max_neighbours`
// nearest when the cap is non-zero: Open3D's KDTreeSearchParamHybrid, or
// KDTreeSearchParamRadius with cap 0. Normals are the eigenvector of the
// smallest covariance eigenvalue, flipped to face the viewpoint (the sensor,
// at the origin of the scan frame by default). See docs/detector.md.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Eigenvalues>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/core/validate.hpp"
#include "eadreg/search/kdtree.hpp"

namespace eadreg {

/// Which dense points count as the neighbourhood of a query.
struct Neighbourhood {
  float radius = 1.0f;               ///< metres, > 0; points strictly closer count
  std::size_t max_neighbours = 32;   ///< keep only the nearest this many; 0 = no cap
};

/// Throws invalid_argument unless the radius is finite and > 0.
inline void require_valid_neighbourhood(const Neighbourhood& neighbourhood, const std::string& what) {
  if (!(neighbourhood.radius > 0.0f) || !std::isfinite(neighbourhood.radius)) {
    throw invalid_argument(what + ": radius must be finite and > 0, found " + std::to_string(neighbourhood.radius));
  }
}

/// Shape of one neighbourhood: PCA of the neighbours' covariance.
struct LocalShape {
  Eigen::Vector3f normal = Eigen::Vector3f::UnitZ();  ///< unit, facing the viewpoint
  Eigen::Vector3f eigenvalues = Eigen::Vector3f::Zero();  ///< ascending, of the (biased) covariance
  std::size_t neighbours = 0;                         ///< points in the neighbourhood (the query's own point included)
  /// Fewer than 3 points span no plane: the normal is then the unit vector
  /// towards the viewpoint (or +z at the viewpoint) and eigenvalues are 0.
  bool degenerate() const { return neighbours < 3; }
};

namespace detail {

// Keeps the `cap` nearest of n entries (ties by lower index; cap 0 keeps
// all). The survivors keep no particular order.
inline std::size_t keep_nearest(std::vector<std::uint32_t>& idx, std::vector<float>& d2, std::size_t n, std::size_t cap) {
  if (cap > 0 && n > cap) {
    std::vector<std::pair<float, std::uint32_t>> order(n);
    for (std::size_t i = 0; i < n; ++i) order[i] = {d2[i], idx[i]};
    std::nth_element(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(cap - 1), order.end());
    for (std::size_t i = 0; i < cap; ++i) {
      d2[i] = order[i].first;
      idx[i] = order[i].second;
    }
    n = cap;
  }
  idx.resize(n);
  d2.resize(n);
  return n;
}

/// Gathers the neighbourhood of `query` through the k-d tree into idx/d2
/// (squared distances), nearest first. Returns the count.
inline std::size_t gather_neighbourhood(const KdTree3f& tree, const Eigen::Vector3f& query,
                                        const Neighbourhood& neighbourhood, std::vector<std::uint32_t>& idx,
                                        std::vector<float>& d2) {
  if (neighbourhood.max_neighbours > 0) {
    const std::size_t k = std::min<std::size_t>(neighbourhood.max_neighbours, static_cast<std::size_t>(tree.size()));
    idx.resize(k);
    d2.resize(k);
    const std::size_t found = tree.knn_within(query, k, neighbourhood.radius, idx.data(), d2.data());
    idx.resize(found);
    d2.resize(found);
    return found;
  }
  const auto within = tree.radius(query, neighbourhood.radius);
  idx.resize(within.size());
  d2.resize(within.size());
  for (std::size_t j = 0; j < within.size(); ++j) {
    idx[j] = within[j].first;
    d2[j] = within[j].second;
  }
  return within.size();
}

// Fixed-radius neighbourhoods for many queries: cubic cells (edge = the
// radius) with the points counting-sorted by cell, so a query scans the
// cells of its 3x3x3 block that reach within the radius. The cells are a
// dense grid over the bounding box when that has at most 8 cells per point
// (the usual case for a scan): the three cells along z are then adjacent,
// nine contiguous runs per query. Otherwise they are hashed, and colliding
// cells only add candidates that the distance test removes. Either way it
// returns the same set as the k-d tree's radius search (same strict test on
// the same float squared distance), in a deterministic cell order, several
// times faster for the batches of normals and FPFH.
class SpatialHash {
 public:
  SpatialHash(const Points3f& points, float cell) : cell_(cell), inv_cell_(1.0f / cell) {
    const std::size_t n = static_cast<std::size_t>(points.cols());
    std::int64_t lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
    for (std::size_t i = 0; i < n; ++i) {
      for (int a = 0; a < 3; ++a) {
        const std::int64_t c = cell_of(points(a, static_cast<Eigen::Index>(i)));
        lo[a] = i == 0 ? c : std::min(lo[a], c);
        hi[a] = i == 0 ? c : std::max(hi[a], c);
      }
    }
    double cells = 1.0;
    for (int a = 0; a < 3; ++a) cells *= static_cast<double>(hi[a] - lo[a] + 1);
    dense_ = cells <= static_cast<double>(std::max<std::size_t>(8 * n, 4096));
    std::size_t buckets;
    if (dense_) {
      for (int a = 0; a < 3; ++a) {
        origin_[a] = lo[a];
        dims_[a] = hi[a] - lo[a] + 1;
      }
      buckets = static_cast<std::size_t>(cells);
    } else {
      buckets = 64;
      while (buckets < 2 * n) buckets *= 2;
      mask_ = buckets - 1;
    }
    std::vector<std::uint32_t> bucket_of(n);
    start_.assign(buckets + 1, 0);
    for (std::size_t i = 0; i < n; ++i) {
      const auto k = static_cast<Eigen::Index>(i);
      bucket_of[i] = bucket(cell_of(points(0, k)), cell_of(points(1, k)), cell_of(points(2, k)));
      ++start_[bucket_of[i] + 1];
    }
    for (std::size_t b = 0; b < buckets; ++b) start_[b + 1] += start_[b];
    std::vector<std::uint32_t> fill(start_.begin(), start_.end() - 1);
    order_.resize(n);
    xyz_.resize(3 * n);
    for (std::size_t i = 0; i < n; ++i) order_[fill[bucket_of[i]]++] = static_cast<std::uint32_t>(i);
    for (std::size_t j = 0; j < n; ++j) {
      for (int a = 0; a < 3; ++a) xyz_[3 * j + static_cast<std::size_t>(a)] = points(a, order_[j]);
    }
  }

  float cell() const { return cell_; }

  /// Neighbourhood of `query` (radius <= cell), in cell order.
  std::size_t gather(const Eigen::Vector3f& query, const Neighbourhood& neighbourhood, std::vector<std::uint32_t>& idx,
                     std::vector<float>& d2) const {
    const float r2 = neighbourhood.radius * neighbourhood.radius;
    idx.clear();
    d2.clear();
    const std::int64_t c[3] = {cell_of(query.x()), cell_of(query.y()), cell_of(query.z())};
    // Squared distance from the query to the slab of the neighbouring cell
    // below / level / above on each axis: cells farther than the radius are
    // skipped (about a quarter of the 27). The margin keeps the test
    // conservative against rounding of the cell edges.
    const float skip2 = r2 * 1.0001f;
    float gap2[3][3];
    const double inv = static_cast<double>(inv_cell_);
    for (int a = 0; a < 3; ++a) {
      // The cell's faces as cell_of() places them, in double so that a small
      // radius far from the origin is still measured correctly.
      const double lo = static_cast<double>(c[a]) / inv, hi = static_cast<double>(c[a] + 1) / inv;
      const double below = std::max(0.0, static_cast<double>(query(a)) - lo);
      const double above = std::max(0.0, hi - static_cast<double>(query(a)));
      gap2[a][0] = static_cast<float>(below * below);
      gap2[a][1] = 0.0f;
      gap2[a][2] = static_cast<float>(above * above);
    }
    auto scan = [&](std::uint32_t from, std::uint32_t to) {
      for (std::uint32_t j = from; j < to; ++j) {
        const float ex = xyz_[3 * j] - query.x(), ey = xyz_[3 * j + 1] - query.y(), ez = xyz_[3 * j + 2] - query.z();
        const float dist = ex * ex + ey * ey + ez * ez;
        if (dist < r2) {
          idx.push_back(order_[j]);
          d2.push_back(dist);
        }
      }
    };
    if (dense_) {
      for (int dx = 0; dx < 3; ++dx) {
        const std::int64_t gx = c[0] + dx - 1 - origin_[0];
        if (gx < 0 || gx >= dims_[0]) continue;
        for (int dy = 0; dy < 3; ++dy) {
          const std::int64_t gy = c[1] + dy - 1 - origin_[1];
          if (gy < 0 || gy >= dims_[1] || gap2[0][dx] + gap2[1][dy] >= skip2) continue;
          // The z cells that pass are a contiguous run (the middle one always does).
          const int z0 = gap2[0][dx] + gap2[1][dy] + gap2[2][0] < skip2 ? 0 : 1;
          const int z1 = gap2[0][dx] + gap2[1][dy] + gap2[2][2] < skip2 ? 2 : 1;
          const std::int64_t gz0 = std::max<std::int64_t>(c[2] + z0 - 1 - origin_[2], 0);
          const std::int64_t gz1 = std::min<std::int64_t>(c[2] + z1 - 1 - origin_[2], dims_[2] - 1);
          if (gz0 > gz1) continue;
          const auto row = static_cast<std::size_t>((gx * dims_[1] + gy) * dims_[2]);
          scan(start_[row + static_cast<std::size_t>(gz0)], start_[row + static_cast<std::size_t>(gz1) + 1]);
        }
      }
    } else {
      std::uint32_t seen[27];
      int seen_count = 0;
      for (int dx = 0; dx < 3; ++dx) {
        for (int dy = 0; dy < 3; ++dy) {
          if (gap2[0][dx] + gap2[1][dy] >= skip2) continue;
          for (int dz = 0; dz < 3; ++dz) {
            if (gap2[0][dx] + gap2[1][dy] + gap2[2][dz] >= skip2) continue;
            const std::uint32_t b = hashed(c[0] + dx - 1, c[1] + dy - 1, c[2] + dz - 1);
            if (start_[b] == start_[b + 1]) continue;  // most cells around a surface are empty
            bool repeated = false;
            for (int k = 0; k < seen_count; ++k) repeated = repeated || seen[k] == b;
            if (repeated) continue;
            seen[seen_count++] = b;
            scan(start_[b], start_[b + 1]);
          }
        }
      }
    }
    return keep_nearest(idx, d2, idx.size(), neighbourhood.max_neighbours);
  }

 private:
  std::int64_t cell_of(float v) const {
    const double c = std::floor(static_cast<double>(v) * static_cast<double>(inv_cell_));
    return static_cast<std::int64_t>(std::clamp(c, -1e15, 1e15));
  }
  std::uint32_t bucket(std::int64_t x, std::int64_t y, std::int64_t z) const {
    if (dense_) {
      return static_cast<std::uint32_t>(((x - origin_[0]) * dims_[1] + (y - origin_[1])) * dims_[2] + (z - origin_[2]));
    }
    return hashed(x, y, z);
  }
  // Cell coordinates packed into 64 bits (21 per axis, wrapping) and mixed
  // (splitmix64's finaliser) so that nearby cells spread over the buckets.
  std::uint32_t hashed(std::int64_t x, std::int64_t y, std::int64_t z) const {
    constexpr std::uint64_t m = (std::uint64_t{1} << 21) - 1;
    std::uint64_t h = (static_cast<std::uint64_t>(x) & m) | (static_cast<std::uint64_t>(y) & m) << 21 |
                      (static_cast<std::uint64_t>(z) & m) << 42;
    h ^= h >> 30;
    h *= 0xbf58476d1ce4e5b9ull;
    h ^= h >> 27;
    h *= 0x94d049bb133111ebull;
    h ^= h >> 31;
    return static_cast<std::uint32_t>(h & mask_);
  }

  float cell_, inv_cell_;
  bool dense_ = false;
  std::int64_t origin_[3] = {0, 0, 0}, dims_[3] = {1, 1, 1};
  std::uint64_t mask_ = 0;
  std::vector<std::uint32_t> start_, order_;
  std::vector<float> xyz_;
};

inline Eigen::Vector3f towards_viewpoint(const Eigen::Vector3f& at, const Eigen::Vector3f& viewpoint) {
  const Eigen::Vector3f v = viewpoint - at;
  const float n = v.norm();
  return n > 0.0f ? Eigen::Vector3f(v / n) : Eigen::Vector3f::UnitZ();
}

}  // namespace detail

/// PCA of a neighbourhood of `n` points given its (biased) covariance; `at`
/// is where the normal is attached (only for its orientation).
inline LocalShape shape_from_covariance(const Eigen::Matrix3d& cov, std::size_t n, const Eigen::Vector3f& at,
                                        const Eigen::Vector3f& viewpoint = Eigen::Vector3f::Zero()) {
  LocalShape shape;
  shape.neighbours = n;
  if (n < 3) {
    shape.normal = detail::towards_viewpoint(at, viewpoint);
    return shape;
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver;
  solver.computeDirect(cov);
  Eigen::Vector3d normal = solver.eigenvectors().col(0);
  const double length = normal.norm();
  if (!(length > 0.0) || !normal.allFinite()) {
    shape.normal = detail::towards_viewpoint(at, viewpoint);
  } else {
    normal /= length;
    if (normal.dot((viewpoint - at).cast<double>()) < 0.0) normal = -normal;
    shape.normal = normal.cast<float>();
  }
  shape.eigenvalues = solver.eigenvalues().cwiseMax(0.0).cast<float>();
  return shape;
}

/// PCA of the points `idx[0..n)` of `points`; `at` is where the normal is
/// attached (used only for its orientation towards `viewpoint`).
inline LocalShape local_shape(const Points3f& points, const std::uint32_t* idx, std::size_t n,
                              const Eigen::Vector3f& at, const Eigen::Vector3f& viewpoint = Eigen::Vector3f::Zero()) {
  LocalShape shape;
  shape.neighbours = n;
  if (n < 3) {
    shape.normal = detail::towards_viewpoint(at, viewpoint);
    return shape;
  }
  // One pass of sums relative to `at`, in double: the offsets are at most a
  // radius, so nothing cancels even at 70 m range.
  const double ax = at.x(), ay = at.y(), az = at.z();
  double sx = 0, sy = 0, sz = 0, sxx = 0, sxy = 0, sxz = 0, syy = 0, syz = 0, szz = 0;
  for (std::size_t j = 0; j < n; ++j) {
    const double x = points(0, idx[j]) - ax, y = points(1, idx[j]) - ay, z = points(2, idx[j]) - az;
    sx += x;
    sy += y;
    sz += z;
    sxx += x * x;
    sxy += x * y;
    sxz += x * z;
    syy += y * y;
    syz += y * z;
    szz += z * z;
  }
  const double inv = 1.0 / static_cast<double>(n);
  const double mx = sx * inv, my = sy * inv, mz = sz * inv;
  Eigen::Matrix3d cov;
  cov(0, 0) = sxx * inv - mx * mx;
  cov(1, 1) = syy * inv - my * my;
  cov(2, 2) = szz * inv - mz * mz;
  cov(0, 1) = cov(1, 0) = sxy * inv - mx * my;
  cov(0, 2) = cov(2, 0) = sxz * inv - mx * mz;
  cov(1, 2) = cov(2, 1) = syz * inv - my * mz;
  return shape_from_covariance(cov, n, at, viewpoint);
}

/// Local shape of the dense neighbourhood around an arbitrary position.
inline LocalShape local_shape_at(const KdTree3f& tree, const Eigen::Vector3f& query, const Neighbourhood& neighbourhood,
                                 const Eigen::Vector3f& viewpoint = Eigen::Vector3f::Zero()) {
  require_valid_neighbourhood(neighbourhood, "local_shape_at");
  if (!query.allFinite()) throw invalid_argument("local_shape_at: query has a NaN or infinite coordinate");
  std::vector<std::uint32_t> idx;
  std::vector<float> d2;
  const std::size_t n = detail::gather_neighbourhood(tree, query, neighbourhood, idx, d2);
  return local_shape(tree.points(), idx.data(), n, query, viewpoint);
}

/// Options of normal estimation. The defaults suit a 0.3 m voxel grid: a 1 m
/// radius holds ~10-30 points on a surface near the sensor (docs/detector.md).
struct NormalOptions {
  Neighbourhood neighbourhood{1.0f, 32};
  Eigen::Vector3f viewpoint = Eigen::Vector3f::Zero();  ///< normals face it (the sensor, scan frame)
};

/// Normals at arbitrary positions (3xM), from the dense points of `tree`.
/// `threads` > 1 takes effect when compiled with OpenMP; the result does not
/// depend on it.
inline Points3f estimate_normals_at(const KdTree3f& tree, const Points3f& queries, const NormalOptions& options = {},
                                    int threads = 1) {
  require_valid_neighbourhood(options.neighbourhood, "estimate_normals_at");
  require_finite_cloud(queries, 0, "estimate_normals_at (queries)");
  if (!options.viewpoint.allFinite()) throw invalid_argument("estimate_normals_at: viewpoint is not finite");
  if (threads < 1) throw invalid_argument("estimate_normals_at: threads must be >= 1, found " + std::to_string(threads));
  Points3f normals(3, queries.cols());
  // With a cap, the k-d tree's k nearest (then the radius test) are cheaper
  // than every point of a wide radius (the same set); without one, the hash.
  const bool capped = options.neighbourhood.max_neighbours > 0;
  std::unique_ptr<detail::SpatialHash> hash;
  if (!capped) hash = std::make_unique<detail::SpatialHash>(tree.points(), options.neighbourhood.radius);
  // Queries in the order of 1 m cells: consecutive searches then walk the
  // same part of the tree (~15% faster on a shuffled scan). Each normal
  // depends on its query alone, so the result is the same.
  const std::vector<Eigen::Index> order = detail::spatial_order(queries, 1.0f);
#ifdef _OPENMP
#pragma omp parallel num_threads(threads)
#endif
  {
    std::vector<std::uint32_t> idx;
    std::vector<float> d2;
#ifdef _OPENMP
#pragma omp for schedule(static)
#endif
    for (Eigen::Index o = 0; o < queries.cols(); ++o) {
      const Eigen::Index i = order[static_cast<std::size_t>(o)];
      const Eigen::Vector3f q = queries.col(i);
      const std::size_t n = capped ? detail::gather_neighbourhood(tree, q, options.neighbourhood, idx, d2)
                                   : hash->gather(q, options.neighbourhood, idx, d2);
      normals.col(i) = local_shape(tree.points(), idx.data(), n, q, options.viewpoint).normal;
    }
  }
  return normals;
}

/// Normals at `queries` (3xM) from their k nearest points of `cloud`, given
/// as k x M tables of indices and squared distances, nearest first (as
/// KdTree3f::knn_batch gives them). The neighbourhood is the same as
/// estimate_normals_at() finds: the first max_neighbours entries strictly
/// within the radius, so the table must hold at least max_neighbours (> 0).
inline Points3f normals_from_knn(const Points3f& cloud, const Points3f& queries,
                                 const Eigen::Matrix<std::uint32_t, Eigen::Dynamic, Eigen::Dynamic>& knn,
                                 const Eigen::MatrixXf& squared_distances, const NormalOptions& options = {}) {
  require_valid_neighbourhood(options.neighbourhood, "normals_from_knn");
  const std::size_t cap = options.neighbourhood.max_neighbours;
  if (cap == 0 || cap > static_cast<std::size_t>(knn.rows())) {
    throw invalid_argument("normals_from_knn: tables of " + std::to_string(knn.rows()) + " neighbours cannot give the " +
                           (cap == 0 ? std::string("uncapped") : std::to_string(cap) + " nearest") + " neighbourhood");
  }
  if (knn.cols() != queries.cols() || squared_distances.rows() != knn.rows() || squared_distances.cols() != knn.cols()) {
    throw invalid_argument("normals_from_knn: " + std::to_string(queries.cols()) + " queries, tables " +
                           std::to_string(knn.rows()) + "x" + std::to_string(knn.cols()) + " and " +
                           std::to_string(squared_distances.rows()) + "x" + std::to_string(squared_distances.cols()));
  }
  if (knn.size() > 0 && knn.maxCoeff() >= static_cast<std::uint32_t>(cloud.cols())) {
    throw invalid_argument("normals_from_knn: a neighbour index is outside the cloud of " + std::to_string(cloud.cols()) + " points");
  }
  require_finite_cloud(queries, 0, "normals_from_knn (queries)");
  const float r2 = options.neighbourhood.radius * options.neighbourhood.radius;
  Points3f normals(3, queries.cols());
  for (Eigen::Index j = 0; j < queries.cols(); ++j) {
    std::size_t n = 0;
    while (n < cap && squared_distances(static_cast<Eigen::Index>(n), j) < r2) ++n;
    normals.col(j) = local_shape(cloud, knn.col(j).data(), n, queries.col(j), options.viewpoint).normal;
  }
  return normals;
}

/// Normals at every point of the tree's cloud (3xN, column i for point i).
inline Points3f estimate_normals(const KdTree3f& tree, const NormalOptions& options = {}, int threads = 1) {
  return estimate_normals_at(tree, tree.points(), options, threads);
}

}  // namespace eadreg
