#pragma once
// k nearest neighbours in D-dimensional descriptor space (squared L2), by
// brute force through one Eigen matrix product: at superpoint sizes (a few
// hundred to a thousand descriptors) this beats a k-d tree, whose pruning
// fails in 33 or more dimensions (see bench/README.md).
#include <algorithm>
#include <cstdint>
#include <limits>
#include <numeric>
#include <string>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/parallel.hpp"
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
/// the lower index, so the result is deterministic; `threads` OpenMP
/// threads search blocks of queries side by side, with the same result.
inline KnnResult feature_knn(const Descriptors& queries, const Descriptors& references, std::size_t k, int threads = 1) {
  if (k == 0 || static_cast<Eigen::Index>(k) > references.cols()) {
    throw invalid_argument("feature_knn: k=" + std::to_string(k) + " must be in [1, " +
                           std::to_string(references.cols()) + "]");
  }
  if (queries.rows() != references.rows()) {
    throw invalid_argument("feature_knn: dimension mismatch, queries have " + std::to_string(queries.rows()) +
                           " rows, references " + std::to_string(references.rows()));
  }
  if (!queries.allFinite() || !references.allFinite()) {
    throw invalid_argument("feature_knn: descriptors contain NaN or Inf");
  }
  if (threads < 1) throw invalid_argument("feature_knn: threads must be >= 1, got " + std::to_string(threads));
  // N x M, one query per column: each query's distances are contiguous, so
  // the top-k scan below reads memory in order (about 3x faster at N = 1024
  // than a partial sort over a strided row; bench/README.md, "Descriptor
  // kNN"). Terms are added in the same order as pairwise_squared_distances.
  const auto kk = static_cast<Eigen::Index>(k);
  KnnResult result;
  result.indices.resize(kk, queries.cols());
  result.squared_distances.resize(kk, queries.cols());
  const Eigen::RowVectorXf query_norms = queries.colwise().squaredNorm();
  const Eigen::VectorXf reference_norms = references.colwise().squaredNorm().transpose();
  // Blocks of queries, so that a block's distances stay in the core's cache
  // while they are ranked.
  constexpr Eigen::Index kBlock = 64;
  const Eigen::Index blocks = (queries.cols() + kBlock - 1) / kBlock;
  parallel_for(threads, blocks, [&](Eigen::Index b) {
    const Eigen::Index first = b * kBlock, count = std::min(kBlock, queries.cols() - first);
    Eigen::MatrixXf d2 = -2.0f * (references.transpose() * queries.middleCols(first, count));
    d2.rowwise() += query_norms.segment(first, count);
    d2.colwise() += reference_norms;
    for (Eigen::Index jj = 0; jj < count; ++jj) {
      const Eigen::Index j = first + jj;
      const float* column = d2.col(jj).data();
      std::uint32_t* best_index = result.indices.col(j).data();
      float* best = result.squared_distances.col(j).data();
      // Running insertion into the sorted k best. References are visited in
      // index order and a candidate only displaces strictly larger distances,
      // so equal distances keep the lower index first. The k-th distance is
      // held in a local: stores through `best` would reload it every entry.
      float worst = std::numeric_limits<float>::infinity();
      Eigen::Index filled = 0;
      for (Eigen::Index i = 0; i < d2.rows(); ++i) {
        const float d = std::max(column[i], 0.0f);  // rounding can make a zero distance slightly negative
        if (filled == kk && !(d < worst)) continue;
        Eigen::Index slot = filled < kk ? filled++ : kk - 1;
        while (slot > 0 && best[slot - 1] > d) {
          best[slot] = best[slot - 1];
          best_index[slot] = best_index[slot - 1];
          --slot;
        }
        best[slot] = d;
        best_index[slot] = static_cast<std::uint32_t>(i);
        if (filled == kk) worst = best[kk - 1];
      }
    }
  });
  if (!result.squared_distances.allFinite()) {
    throw invalid_argument("feature_knn: squared distances overflow float; descriptors are too large");
  }
  return result;
}

}  // namespace eadreg
