#pragma once
// The coarse predictor (paper eq. 3-8): top-K descriptor candidates among the
// purified superpoints, the feature tensor [F_G, F_D], F_c, softmax over K,
// the fused counterpart of each source superpoint and its confidence.
#include <cstdint>
#include <vector>

#include "eadreg/correspondence/candidates.hpp"
#include "eadreg/correspondence/features.hpp"
#include "eadreg/nn/correspondence_net.hpp"

namespace eadreg {

struct CoarsePrediction {
  Candidates candidates;      ///< K x N' target ids per kept source superpoint
  CorrespondenceOutput net;   ///< logits, softmax weights (K x N'), confidence (N')
  Points3f source_points;     ///< 3 x N' kept source superpoints (source frame)
  Points3f fused_points;      ///< 3 x N' fused counterparts (target frame, eq. 7)
};

struct CoarsePredictorOptions {
  /// OpenMP threads for the candidate search, the features and F_c; any count gives the same answer.
  int threads = 1;
};

struct CoarsePredictor {
  CoarsePredictorOptions options{};

  /// `source_mask` / `target_mask` come from the outlier filter (eq. 2).
  CoarsePrediction predict(const SuperpointsRef& source, const SuperpointsRef& target,
                           const std::vector<bool>& source_mask, const std::vector<bool>& target_mask,
                           std::size_t K, const CorrespondenceNet& net) const {
    CoarsePrediction p;
    p.candidates =
        descriptor_candidates(source.descriptors, target.descriptors, K, source_mask, target_mask, options.threads);
    const Eigen::MatrixXf features = coarse_features(source, target, p.candidates, options.threads);
    p.net = net.forward(features, static_cast<Eigen::Index>(K), 1.0f, options.threads);
    const Eigen::Index n = p.candidates.size();
    p.source_points.resize(3, n);
    p.fused_points.setZero(3, n);
    for (Eigen::Index i = 0; i < n; ++i) {
      p.source_points.col(i) = source.points.col(p.candidates.source_indices[static_cast<std::size_t>(i)]);
      for (Eigen::Index k = 0; k < p.candidates.k(); ++k) {
        p.fused_points.col(i) += p.net.weights(k, i) * target.points.col(p.candidates.target_indices(k, i));
      }
    }
    return p;
  }
};

}  // namespace eadreg
