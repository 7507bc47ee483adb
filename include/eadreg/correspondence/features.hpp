#pragma once
// Per-candidate feature tensors for the correspondence networks.
//  - Coarse (eq. 3-5): F_G = [p_s, p_c, p_s − p_c, ‖p_s − p_c‖], then
//    F_D = [d_s, d_c, u_s, u_c, S], S = [cos(s,c), cos(s,c)/max_t cos(s,t),
//    cos(s,c)/max_s' cos(s',c)] (eq. 4 and HRegNet's normalised variants).
//  - Fine (eq. 11-12): the same F_G on warped source points, and F_D without S.
// Output is C x (N'·K) float, column i*K + k = candidate k of the i-th source
// point of the Candidates. The exact channel order, frames and units are in
// docs/features.md under layout version kFeatureLayoutVersion; training
// builds the same tensors, so any change here must bump that number.
#include <algorithm>
#include <cstdint>
#include <string>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/parallel.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/correspondence/candidates.hpp"

namespace eadreg {

/// Version of the channel order below (docs/features.md).
constexpr int kFeatureLayoutVersion = 1;

/// Row offsets of the feature tensors for descriptor dimension D.
namespace feature_layout {
constexpr Eigen::Index kSourceXyz = 0;     ///< 3 rows
constexpr Eigen::Index kCandidateXyz = 3;  ///< 3 rows
constexpr Eigen::Index kOffset = 6;        ///< 3 rows, source − candidate
constexpr Eigen::Index kDistance = 9;      ///< 1 row, ‖source − candidate‖
constexpr Eigen::Index kGeometricChannels = 10;
constexpr Eigen::Index source_descriptor(Eigen::Index /*D*/) { return 10; }
constexpr Eigen::Index candidate_descriptor(Eigen::Index D) { return 10 + D; }
constexpr Eigen::Index source_uncertainty(Eigen::Index D) { return 10 + 2 * D; }
constexpr Eigen::Index candidate_uncertainty(Eigen::Index D) { return 11 + 2 * D; }
constexpr Eigen::Index cosine(Eigen::Index D) { return 12 + 2 * D; }                 ///< coarse only
constexpr Eigen::Index cosine_over_target_max(Eigen::Index D) { return 13 + 2 * D; }  ///< coarse only
constexpr Eigen::Index cosine_over_source_max(Eigen::Index D) { return 14 + 2 * D; }  ///< coarse only
/// Guards: a descriptor norm below kNormFloor counts as kNormFloor, and a
/// maximum cosine below kMaxCosineFloor counts as kMaxCosineFloor.
constexpr float kNormFloor = 1e-12f;
constexpr float kMaxCosineFloor = 1e-6f;
}  // namespace feature_layout

/// Channels of the coarse tensor (eq. 3-5): 10 + 2D + 2 + 3.
constexpr Eigen::Index coarse_feature_channels(Eigen::Index descriptor_dim) { return 2 * descriptor_dim + 15; }
/// Channels of the fine tensor (eq. 11-12): 10 + 2D + 2.
constexpr Eigen::Index fine_feature_channels(Eigen::Index descriptor_dim) { return 2 * descriptor_dim + 12; }

/// Non-owning view of one level's superpoints: 3xN points, DxN descriptors
/// and N uncertainties (> 0). The referenced data must outlive the view.
struct SuperpointsRef {
  const Points3f& points;
  const Descriptors& descriptors;
  const Eigen::VectorXf& uncertainties;
};

namespace detail {

inline void require_superpoints(const SuperpointsRef& s, const std::string& what) {
  const Eigen::Index n = s.points.cols();
  if (n < 1 || s.descriptors.cols() != n || s.uncertainties.size() != n || s.descriptors.rows() < 1) {
    throw invalid_argument(what + ": expected N >= 1 points with N descriptors (D >= 1) and N uncertainties, found " +
                           std::to_string(n) + " points, " + std::to_string(s.descriptors.rows()) + "x" +
                           std::to_string(s.descriptors.cols()) + " descriptors, " +
                           std::to_string(s.uncertainties.size()) + " uncertainties");
  }
  if (!s.points.allFinite() || !s.descriptors.allFinite() || !s.uncertainties.allFinite()) {
    throw invalid_argument(what + ": points, descriptors or uncertainties contain NaN or Inf");
  }
  if ((s.uncertainties.array() <= 0.0f).any()) throw invalid_argument(what + ": uncertainties must be > 0");
}

inline void require_candidates(const Candidates& c, Eigen::Index n_source, Eigen::Index n_target, const std::string& what) {
  if (c.k() < 1 || c.size() < 1 || static_cast<Eigen::Index>(c.source_indices.size()) != c.size() ||
      c.squared_distances.rows() != c.k() || c.squared_distances.cols() != c.size()) {
    throw invalid_argument(what + ": malformed candidates (" + std::to_string(c.source_indices.size()) + " sources, " +
                           std::to_string(c.k()) + "x" + std::to_string(c.size()) + " target ids)");
  }
  for (std::uint32_t s : c.source_indices) {
    if (static_cast<Eigen::Index>(s) >= n_source) {
      throw invalid_argument(what + ": source id " + std::to_string(s) + " out of range [0, " + std::to_string(n_source) + ")");
    }
  }
  if ((c.target_indices.array() >= static_cast<std::uint32_t>(n_target)).any()) {
    throw invalid_argument(what + ": a candidate target id is out of range [0, " + std::to_string(n_target) + ")");
  }
}

/// Rows 0 .. 11+2D, shared by the coarse and fine tensors.
inline void fill_common_features(const SuperpointsRef& source, const SuperpointsRef& target, const Candidates& c,
                                 Eigen::MatrixXf& F) {
  namespace L = feature_layout;
  const Eigen::Index D = source.descriptors.rows(), K = c.k();
  for (Eigen::Index i = 0; i < c.size(); ++i) {
    const Eigen::Index s = c.source_indices[static_cast<std::size_t>(i)];
    for (Eigen::Index k = 0; k < K; ++k) {
      const Eigen::Index t = c.target_indices(k, i), col = i * K + k;
      const Eigen::Vector3f offset = source.points.col(s) - target.points.col(t);
      F.block<3, 1>(L::kSourceXyz, col) = source.points.col(s);
      F.block<3, 1>(L::kCandidateXyz, col) = target.points.col(t);
      F.block<3, 1>(L::kOffset, col) = offset;
      F(L::kDistance, col) = offset.norm();
      F.block(L::source_descriptor(D), col, D, 1) = source.descriptors.col(s);
      F.block(L::candidate_descriptor(D), col, D, 1) = target.descriptors.col(t);
      F(L::source_uncertainty(D), col) = source.uncertainties(s);
      F(L::candidate_uncertainty(D), col) = target.uncertainties(t);
    }
  }
}

inline Descriptors unit_columns(const Descriptors& d) {
  const Eigen::RowVectorXf norms = d.colwise().norm().cwiseMax(feature_layout::kNormFloor);
  return (d.array().rowwise() / norms.array()).matrix();
}

}  // namespace detail

/// Coarse tensor (eq. 3-5) from the candidates of descriptor_candidates().
/// Source xyz are in the source frame, candidate xyz in the target frame
/// (no alignment exists yet), in metres. The normalising maxima of S run
/// over all kept sources (candidates.source_indices) and all kept targets
/// (candidates.kept_target_indices). `threads` OpenMP threads share the
/// cosines, with the same result.
inline Eigen::MatrixXf coarse_features(const SuperpointsRef& source, const SuperpointsRef& target,
                                       const Candidates& candidates, int threads = 1) {
  namespace L = feature_layout;
  const std::string what = "coarse_features";
  detail::require_superpoints(source, what + " (source)");
  detail::require_superpoints(target, what + " (target)");
  if (threads < 1) throw invalid_argument(what + ": threads must be >= 1, got " + std::to_string(threads));
  const Eigen::Index D = source.descriptors.rows();
  if (target.descriptors.rows() != D) {
    throw invalid_argument(what + ": descriptor dimensions differ (source " + std::to_string(D) + ", target " +
                           std::to_string(target.descriptors.rows()) + ")");
  }
  detail::require_candidates(candidates, source.points.cols(), target.points.cols(), what);
  const auto& kept_targets = candidates.kept_target_indices;
  if (kept_targets.empty()) throw invalid_argument(what + ": candidates name no kept target");
  // Position of each target id inside the kept subset (-1 = not kept).
  std::vector<Eigen::Index> kept_position(static_cast<std::size_t>(target.points.cols()), -1);
  for (std::size_t j = 0; j < kept_targets.size(); ++j) {
    if (static_cast<Eigen::Index>(kept_targets[j]) >= target.points.cols()) {
      throw invalid_argument(what + ": kept target id " + std::to_string(kept_targets[j]) + " out of range");
    }
    kept_position[kept_targets[j]] = static_cast<Eigen::Index>(j);
  }
  const Eigen::Index K = candidates.k(), N = candidates.size();
  for (Eigen::Index i = 0; i < N; ++i)
    for (Eigen::Index k = 0; k < K; ++k)
      if (kept_position[candidates.target_indices(k, i)] < 0) {
        throw invalid_argument(what + ": candidate target " + std::to_string(candidates.target_indices(k, i)) +
                               " is not among the kept targets");
      }

  Eigen::MatrixXf F(coarse_feature_channels(D), N * K);
  detail::fill_common_features(source, target, candidates, F);

  // Cosine similarity (eq. 4) between every kept source and kept target.
  const Descriptors src_unit = detail::unit_columns(detail::gather_columns(source.descriptors, candidates.source_indices));
  const Descriptors tgt_unit = detail::unit_columns(detail::gather_columns(target.descriptors, kept_targets));
  // N' x M', in blocks of targets; a maximum is exact in any order.
  constexpr Eigen::Index kBlock = 128;
  const Eigen::Index n_kept = src_unit.cols(), m_kept = tgt_unit.cols(), blocks = (m_kept + kBlock - 1) / kBlock;
  Eigen::MatrixXf cosines(n_kept, m_kept);
  Eigen::MatrixXf block_max_over_targets(n_kept, blocks);
  Eigen::RowVectorXf max_over_sources(m_kept);
  parallel_for(threads, blocks, [&](Eigen::Index b) {
    const Eigen::Index first = b * kBlock, count = std::min(kBlock, m_kept - first);
    auto block = cosines.middleCols(first, count);
    block.noalias() = src_unit.transpose() * tgt_unit.middleCols(first, count);
    block_max_over_targets.col(b) = block.rowwise().maxCoeff();
    max_over_sources.segment(first, count) = block.colwise().maxCoeff().cwiseMax(L::kMaxCosineFloor);
  });
  const Eigen::VectorXf max_over_targets = block_max_over_targets.rowwise().maxCoeff().cwiseMax(L::kMaxCosineFloor);
  for (Eigen::Index i = 0; i < N; ++i) {
    for (Eigen::Index k = 0; k < K; ++k) {
      const Eigen::Index t = kept_position[candidates.target_indices(k, i)], col = i * K + k;
      const float cos = cosines(i, t);
      F(L::cosine(D), col) = cos;
      F(L::cosine_over_target_max(D), col) = cos / max_over_targets(i);
      F(L::cosine_over_source_max(D), col) = cos / max_over_sources(t);
    }
  }
  return F;
}

/// Fine tensor (eq. 11-12) from the candidates of spatial_candidates().
/// `warped_source` holds the source superpoints moved into the target frame
/// by the current T_target_source (with their own descriptors and
/// uncertainties); all xyz are then in the target frame, in metres.
inline Eigen::MatrixXf fine_features(const SuperpointsRef& warped_source, const SuperpointsRef& target,
                                     const Candidates& candidates) {
  const std::string what = "fine_features";
  detail::require_superpoints(warped_source, what + " (warped source)");
  detail::require_superpoints(target, what + " (target)");
  const Eigen::Index D = warped_source.descriptors.rows();
  if (target.descriptors.rows() != D) {
    throw invalid_argument(what + ": descriptor dimensions differ (source " + std::to_string(D) + ", target " +
                           std::to_string(target.descriptors.rows()) + ")");
  }
  detail::require_candidates(candidates, warped_source.points.cols(), target.points.cols(), what);
  Eigen::MatrixXf F(fine_feature_channels(D), candidates.size() * candidates.k());
  detail::fill_common_features(warped_source, target, candidates, F);
  return F;
}

}  // namespace eadreg
