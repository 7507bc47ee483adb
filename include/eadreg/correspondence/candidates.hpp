#pragma once
// Top-K correspondence candidates for each source superpoint.
//  - Coarse stage (§3.1): the K nearest target superpoints in descriptor
//    space (squared L2, eadreg::feature_knn), searched only among the points
//    the outlier filter kept (eq. 2 masks) and asked only for kept sources.
//  - Fine stage (§3.2): the K nearest target superpoints in 3D, for the
//    source superpoints warped by the current estimate (eadreg::KdTree3f).
// Indices in the result are always ids of the original, unmasked arrays.
#include <cstdint>
#include <string>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/core/validate.hpp"
#include "eadreg/search/feature_knn.hpp"
#include "eadreg/search/kdtree.hpp"

namespace eadreg {

/// K candidates per source point. Column i answers source point
/// source_indices[i]; the feature tensors (correspondence/features.hpp) put
/// candidate k of that point in column i*K + k.
struct Candidates {
  using IndexMatrix = Eigen::Matrix<std::uint32_t, Eigen::Dynamic, Eigen::Dynamic>;
  std::vector<std::uint32_t> source_indices;       ///< N' source ids, ascending
  std::vector<std::uint32_t> kept_target_indices;  ///< target ids that were searched, ascending
  IndexMatrix target_indices;                      ///< K x N' target ids, nearest first
  Eigen::MatrixXf squared_distances;               ///< K x N', descriptor or 3D squared L2

  Eigen::Index k() const { return target_indices.rows(); }
  Eigen::Index size() const { return target_indices.cols(); }
};

/// Ids of the true entries of a mask, ascending.
inline std::vector<std::uint32_t> mask_indices(const std::vector<bool>& mask) {
  std::vector<std::uint32_t> ids;
  for (std::size_t i = 0; i < mask.size(); ++i)
    if (mask[i]) ids.push_back(static_cast<std::uint32_t>(i));
  return ids;
}

namespace detail {

inline Descriptors gather_columns(const Descriptors& m, const std::vector<std::uint32_t>& ids) {
  Descriptors out(m.rows(), static_cast<Eigen::Index>(ids.size()));
  for (std::size_t i = 0; i < ids.size(); ++i) out.col(static_cast<Eigen::Index>(i)) = m.col(ids[i]);
  return out;
}

inline std::vector<std::uint32_t> all_indices(Eigen::Index n) {
  std::vector<std::uint32_t> ids(static_cast<std::size_t>(n));
  for (std::size_t i = 0; i < ids.size(); ++i) ids[i] = static_cast<std::uint32_t>(i);
  return ids;
}

}  // namespace detail

/// Coarse candidates: for every kept source descriptor, the K nearest kept
/// target descriptors (squared L2, ties to the lower target id). Descriptors
/// are D x N; masks have one entry per column (true = kept); `threads`
/// OpenMP threads search side by side, with the same result.
inline Candidates descriptor_candidates(const Descriptors& source_descriptors, const Descriptors& target_descriptors,
                                        std::size_t K, const std::vector<bool>& source_mask,
                                        const std::vector<bool>& target_mask, int threads = 1) {
  const std::string what = "descriptor_candidates";
  if (source_descriptors.rows() != target_descriptors.rows() || source_descriptors.rows() < 1) {
    throw invalid_argument(what + ": descriptor dimensions differ or are zero (source " +
                           std::to_string(source_descriptors.rows()) + ", target " +
                           std::to_string(target_descriptors.rows()) + ")");
  }
  if (static_cast<Eigen::Index>(source_mask.size()) != source_descriptors.cols() ||
      static_cast<Eigen::Index>(target_mask.size()) != target_descriptors.cols()) {
    throw invalid_argument(what + ": mask sizes (" + std::to_string(source_mask.size()) + ", " +
                           std::to_string(target_mask.size()) + ") differ from the descriptor counts (" +
                           std::to_string(source_descriptors.cols()) + ", " +
                           std::to_string(target_descriptors.cols()) + ")");
  }
  if (!source_descriptors.allFinite() || !target_descriptors.allFinite()) {
    throw invalid_argument(what + ": descriptors contain NaN or Inf");
  }
  Candidates c;
  c.source_indices = mask_indices(source_mask);
  c.kept_target_indices = mask_indices(target_mask);
  if (c.source_indices.empty() || c.kept_target_indices.empty()) {
    throw invalid_argument(what + ": the " + std::string(c.source_indices.empty() ? "source" : "target") +
                           " mask keeps no point");
  }
  if (K == 0 || K > c.kept_target_indices.size()) {
    throw invalid_argument(what + ": K=" + std::to_string(K) + " must be in [1, " +
                           std::to_string(c.kept_target_indices.size()) + "] (the kept target points)");
  }
  const KnnResult knn = feature_knn(detail::gather_columns(source_descriptors, c.source_indices),
                                    detail::gather_columns(target_descriptors, c.kept_target_indices), K, threads);
  // Map positions in the kept subset back to original target ids.
  c.target_indices.resize(knn.indices.rows(), knn.indices.cols());
  for (Eigen::Index i = 0; i < knn.indices.cols(); ++i)
    for (Eigen::Index k = 0; k < knn.indices.rows(); ++k) c.target_indices(k, i) = c.kept_target_indices[knn.indices(k, i)];
  c.squared_distances = knn.squared_distances;
  return c;
}

/// Coarse candidates with every point kept (the "w/o GMM" setting).
inline Candidates descriptor_candidates(const Descriptors& source_descriptors, const Descriptors& target_descriptors,
                                        std::size_t K) {
  return descriptor_candidates(source_descriptors, target_descriptors, K,
                               std::vector<bool>(static_cast<std::size_t>(source_descriptors.cols()), true),
                               std::vector<bool>(static_cast<std::size_t>(target_descriptors.cols()), true));
}

/// Fine candidates: the K nearest target superpoints in 3D for each warped
/// source superpoint (source points already moved into the target frame by
/// the current T_target_source). The tree is built once per target level and
/// reused across the DDIM steps.
inline Candidates spatial_candidates(const Points3f& warped_source_points, const KdTree3f& target_tree, std::size_t K) {
  require_finite_cloud(warped_source_points, 1, "spatial_candidates (warped source)");
  if (K == 0 || static_cast<Eigen::Index>(K) > target_tree.size()) {
    throw invalid_argument("spatial_candidates: K=" + std::to_string(K) + " must be in [1, " +
                           std::to_string(target_tree.size()) + "] (the target points)");
  }
  Candidates c;
  c.source_indices = detail::all_indices(warped_source_points.cols());
  c.kept_target_indices = detail::all_indices(target_tree.size());
  target_tree.knn_batch(warped_source_points, K, c.target_indices, c.squared_distances);
  return c;
}

/// Fine candidates, building the k-d tree on the target points.
inline Candidates spatial_candidates(const Points3f& warped_source_points, const Points3f& target_points, std::size_t K) {
  require_finite_cloud(target_points, 1, "spatial_candidates (target)");
  return spatial_candidates(warped_source_points, KdTree3f(target_points), K);
}

}  // namespace eadreg
