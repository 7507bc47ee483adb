#pragma once
// Geometric uncertainty of a superpoint, from the shape and density of its
// dense neighbourhood; it stands in for HRegNet's learned σ until one exists.
//
//   u = floor + planarity + n0 / (n0 + n)
//
// planarity = (λ1 − λ0)/λ2 ∈ [0, 1] from the ascending covariance eigenvalues
// (1 when fewer than 3 points or all points coincide), n = points in the
// neighbourhood, n0 = `reference_count`. u is strictly positive, grows with
// planarity (a flat patch has an FPFH that every flat patch shares) and falls
// with density (more points, steadier normals and histograms). Its range is
// (floor, floor + 2]; floor = 1e-3 mirrors HRegNet's softplus(·) + 0.001.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/core/validate.hpp"
#include "eadreg/features/normals.hpp"
#include "eadreg/search/kdtree.hpp"

namespace eadreg {

/// Planarity (λ1 − λ0)/λ2 of a neighbourhood, 1 when it is degenerate.
inline float planarity(const LocalShape& shape) {
  const Eigen::Vector3f& l = shape.eigenvalues;
  if (shape.degenerate() || !(l(2) > 0.0f)) return 1.0f;
  return std::clamp((l(1) - l(0)) / l(2), 0.0f, 1.0f);
}

/// The formula above as a function object.
struct GeometricUncertainty {
  float floor = 1e-3f;           ///< > 0
  float reference_count = 10.0f; ///< n0 > 0: the count at which density adds 0.5

  /// Largest value the formula can take (used for empty neighbourhoods).
  float maximum() const { return floor + 2.0f; }

  void validate() const {
    if (!(floor > 0.0f) || !std::isfinite(floor)) throw invalid_argument("GeometricUncertainty: floor must be finite and > 0");
    if (!(reference_count > 0.0f) || !std::isfinite(reference_count)) {
      throw invalid_argument("GeometricUncertainty: reference_count must be finite and > 0");
    }
  }

  float operator()(const LocalShape& shape) const {
    const float n = static_cast<float>(shape.neighbours);
    return floor + planarity(shape) + reference_count / (reference_count + n);
  }

  /// u at each query position, from the dense neighbourhood in `tree`.
  Eigen::VectorXf at(const KdTree3f& tree, const Points3f& queries, const Neighbourhood& neighbourhood) const {
    validate();
    require_valid_neighbourhood(neighbourhood, "GeometricUncertainty");
    require_finite_cloud(queries, 0, "GeometricUncertainty (queries)");
    Eigen::VectorXf u(queries.cols());
    std::vector<std::uint32_t> idx;
    std::vector<float> d2;
    for (Eigen::Index i = 0; i < queries.cols(); ++i) {
      const Eigen::Vector3f q = queries.col(i);
      const std::size_t n = detail::gather_neighbourhood(tree, q, neighbourhood, idx, d2);
      u(i) = (*this)(local_shape(tree.points(), idx.data(), n, q));
    }
    return u;
  }
};

}  // namespace eadreg
