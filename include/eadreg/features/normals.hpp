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
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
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

/// Gathers the neighbourhood of `query` into idx/d2 (squared distances),
/// nearest first. Returns the count.
inline std::size_t gather_neighbourhood(const KdTree3f& tree, const Eigen::Vector3f& query,
                                        const Neighbourhood& neighbourhood, std::vector<std::uint32_t>& idx,
                                        std::vector<float>& d2) {
  const float r2 = neighbourhood.radius * neighbourhood.radius;
  if (neighbourhood.max_neighbours > 0) {
    const std::size_t k = std::min<std::size_t>(neighbourhood.max_neighbours, static_cast<std::size_t>(tree.size()));
    idx.resize(k);
    d2.resize(k);
    std::size_t found = tree.knn(query, k, idx.data(), d2.data());
    while (found > 0 && !(d2[found - 1] < r2)) --found;  // same strict test as the radius search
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

inline Eigen::Vector3f towards_viewpoint(const Eigen::Vector3f& at, const Eigen::Vector3f& viewpoint) {
  const Eigen::Vector3f v = viewpoint - at;
  const float n = v.norm();
  return n > 0.0f ? Eigen::Vector3f(v / n) : Eigen::Vector3f::UnitZ();
}

}  // namespace detail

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
  // Centre first, in double: at 70 m range the raw second moments would
  // cancel catastrophically in float.
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (std::size_t j = 0; j < n; ++j) mean += points.col(idx[j]).cast<double>();
  mean /= static_cast<double>(n);
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (std::size_t j = 0; j < n; ++j) {
    const Eigen::Vector3d d = points.col(idx[j]).cast<double>() - mean;
    cov.selfadjointView<Eigen::Lower>().rankUpdate(d);
  }
  cov = cov.selfadjointView<Eigen::Lower>();
  cov /= static_cast<double>(n);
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
#ifdef _OPENMP
#pragma omp parallel num_threads(threads)
#endif
  {
    std::vector<std::uint32_t> idx;
    std::vector<float> d2;
#ifdef _OPENMP
#pragma omp for schedule(static)
#endif
    for (Eigen::Index i = 0; i < queries.cols(); ++i) {
      const Eigen::Vector3f q = queries.col(i);
      const std::size_t n = detail::gather_neighbourhood(tree, q, options.neighbourhood, idx, d2);
      normals.col(i) = local_shape(tree.points(), idx.data(), n, q, options.viewpoint).normal;
    }
  }
  return normals;
}

/// Normals at every point of the tree's cloud (3xN, column i for point i).
inline Points3f estimate_normals(const KdTree3f& tree, const NormalOptions& options = {}, int threads = 1) {
  return estimate_normals_at(tree, tree.points(), options, threads);
}

}  // namespace eadreg
