#pragma once
// An even stride through a cloud's columns: the dense refinement's targets
// (pipeline/pipeline.hpp) and the samples of the symmetric alternatives
// (solver/symmetry_check.hpp).
#include "eadreg/core/types.hpp"

namespace eadreg {

/// Columns k * n / max_points for k < max_points when the cloud has more than
/// `max_points` columns (n); else the cloud itself. max_points <= 0 keeps all.
inline Points3f stride_subset(const Points3f& cloud, Eigen::Index max_points) {
  const Eigen::Index n = cloud.cols();
  if (max_points <= 0 || n <= max_points) return cloud;
  Points3f out(3, max_points);
  for (Eigen::Index k = 0; k < max_points; ++k) out.col(k) = cloud.col(k * n / max_points);
  return out;
}

}  // namespace eadreg
