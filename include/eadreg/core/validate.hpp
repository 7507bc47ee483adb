#pragma once
// Input checks shared by every public entry point.
#include <string>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"

namespace eadreg {

/// Throws invalid_argument naming `what` when the cloud has fewer than
/// `min_points` columns or any non-finite coordinate.
template <typename Derived>
void require_finite_cloud(const Eigen::MatrixBase<Derived>& points, Eigen::Index min_points,
                          const std::string& what) {
  if (points.cols() < min_points) {
    throw invalid_argument(what + ": expected at least " + std::to_string(min_points) +
                           " points, found " + std::to_string(points.cols()));
  }
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    if (!points.col(i).allFinite()) {
      throw invalid_argument(what + ": point " + std::to_string(i) +
                             " has a NaN or infinite coordinate");
    }
  }
}

}  // namespace eadreg
