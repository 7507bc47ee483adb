#pragma once
// k nearest neighbours in D-dimensional descriptor space (squared L2), by
// brute force through one Eigen matrix product: at superpoint sizes (a few
// hundred to a thousand descriptors) this beats a k-d tree, whose pruning
// fails in 33 or more dimensions (see bench/README.md).
#include <algorithm>
#include <cstdint>
#include <numeric>
#include <string>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"

namespace eadreg {

/// Result of a batched kNN: column j holds the k neighbours of query j,
/// nearest first.
struct KnnResult {
  Eigen::Matrix<std::uint32_t, Eigen::Dynamic, Eigen::Dynamic> indices;  // k x M
  Eigen::MatrixXf squared_distances;                                       // k x M
};

/// Squared L2 distances between every query column and every reference
/// column: M x N.
inline Eigen::MatrixXf pairwise_squared_distances(const Descriptors& queries, const Descriptors& references) {
  if (queries.rows() != references.rows()) {
    throw invalid_argument("pairwise_squared_distances: dimension mismatch, queries have " +
                           std::to_string(queries.rows()) + " rows, references " + std::to_string(references.rows()));
  }
  const Eigen::VectorXf q2 = queries.colwise().squaredNorm().transpose();
  const Eigen::RowVectorXf r2 = references.colwise().squaredNorm();
  Eigen::MatrixXf d2 = -2.0f * (queries.transpose() * references);
  d2.colwise() += q2;
  d2.rowwise() += r2;
  return d2.cwiseMax(0.0f);  // rounding can make a zero distance slightly negative
}

/// k nearest reference columns for every query column. Ties are broken by
/// the lower index, so the result is deterministic.
inline KnnResult feature_knn(const Descriptors& queries, const Descriptors& references, std::size_t k) {
  if (k == 0 || static_cast<Eigen::Index>(k) > references.cols()) {
    throw invalid_argument("feature_knn: k=" + std::to_string(k) + " must be in [1, " +
                           std::to_string(references.cols()) + "]");
  }
  if (!queries.allFinite() || !references.allFinite()) {
    throw invalid_argument("feature_knn: descriptors contain NaN or Inf");
  }
  const Eigen::MatrixXf d2 = pairwise_squared_distances(queries, references);
  const auto kk = static_cast<Eigen::Index>(k);
  KnnResult result;
  result.indices.resize(kk, queries.cols());
  result.squared_distances.resize(kk, queries.cols());
  std::vector<std::uint32_t> order(static_cast<std::size_t>(references.cols()));
  for (Eigen::Index i = 0; i < queries.cols(); ++i) {
    std::iota(order.begin(), order.end(), 0u);
    std::partial_sort(order.begin(), order.begin() + kk, order.end(), [&](std::uint32_t a, std::uint32_t b) {
      const float da = d2(i, a), db = d2(i, b);
      return da < db || (da == db && a < b);
    });
    for (Eigen::Index j = 0; j < kk; ++j) {
      result.indices(j, i) = order[static_cast<std::size_t>(j)];
      result.squared_distances(j, i) = d2(i, order[static_cast<std::size_t>(j)]);
    }
  }
  return result;
}

}  // namespace eadreg
