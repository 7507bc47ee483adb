#pragma once
// Input checks shared by every public entry point.
#include <limits>
#include <string>
#include <utility>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"

namespace eadreg {

namespace detail {
inline invalid_argument too_few_points_error(const std::string& what, Eigen::Index min_points, Eigen::Index found) {
  return invalid_argument(what + ": expected at least " + std::to_string(min_points) + " points, found " +
                          std::to_string(found));
}
inline invalid_argument non_finite_point_error(const std::string& what, Eigen::Index i) {
  return invalid_argument(what + ": point " + std::to_string(i) + " has a NaN or infinite coordinate");
}
}  // namespace detail

/// Throws invalid_argument naming `what` when the cloud has fewer than
/// `min_points` columns or any non-finite coordinate.
template <typename Derived>
void require_finite_cloud(const Eigen::MatrixBase<Derived>& points, Eigen::Index min_points,
                          const std::string& what) {
  if (points.cols() < min_points) throw detail::too_few_points_error(what, min_points, points.cols());
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    if (!points.col(i).allFinite()) throw detail::non_finite_point_error(what, i);
  }
}

/// require_finite_cloud(points, 1, what) for a 3 x N cloud, returning its
/// smallest and largest coordinate per axis found in the same walk (Eigen's
/// rowwise min and max would walk the matrix twice more, with a stride).
inline std::pair<Eigen::Array3f, Eigen::Array3f> require_finite_extent(const Points3f& points, const std::string& what) {
  if (points.cols() < 1) throw detail::too_few_points_error(what, 1, points.cols());
  Eigen::Array3f lo = Eigen::Array3f::Constant(std::numeric_limits<float>::infinity());
  Eigen::Array3f hi = -lo;
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    const Eigen::Array3f p = points.col(i).array();
    if (!p.isFinite().all()) throw detail::non_finite_point_error(what, i);
    lo = lo.min(p);
    hi = hi.max(p);
  }
  return {lo, hi};
}

}  // namespace eadreg
