#pragma once
// Eq. 9 re-weighted against outliers: the weighted SVD, then `iterations`
// times a solve with weights w_i · (c² / (c² + r_i²))², r_i the residual of
// correspondence i under the previous solve (Geman–McClure; c the scale).
// The fine stage's last step (eq. 14) uses it: fused points of superpoints
// with no partner in the target keep some confidence and tilt a plain
// solve (docs/pipeline.md). A re-weighting that leaves the solve without a
// unique answer returns the last solve that had one.
#include <cmath>
#include <string>

#include <Eigen/Core>

#include "eadreg/core/error.hpp"
#include "eadreg/solver/weighted_kabsch.hpp"

namespace eadreg {

struct RobustKabschOptions {
  int iterations = 0;  ///< re-weighted solves after the first; 0: eq. 9 alone
  double scale = 0.3;  ///< c, in the clouds' units (metres at scene scale 1)
};

/// weighted_kabsch() followed by options.iterations Geman–McClure
/// re-weightings. Throws invalid_argument as weighted_kabsch does, and for
/// iterations < 0 or a scale that is not finite and > 0.
template <typename DerivedSource, typename DerivedTarget, typename DerivedWeights>
WeightedKabschResult robust_weighted_kabsch(const Eigen::MatrixBase<DerivedSource>& source,
                                            const Eigen::MatrixBase<DerivedTarget>& target,
                                            const Eigen::MatrixBase<DerivedWeights>& weights,
                                            const RobustKabschOptions& options,
                                            const WeightedKabschOptions& solve = {}) {
  if (options.iterations < 0) {
    throw invalid_argument("robust_weighted_kabsch: iterations must be >= 0, got " + std::to_string(options.iterations));
  }
  if (!(options.scale > 0.0) || !std::isfinite(options.scale)) {
    throw invalid_argument("robust_weighted_kabsch: scale must be finite and > 0, got " + std::to_string(options.scale));
  }
  WeightedKabschResult result = weighted_kabsch(source, target, weights, solve);
  if (!result.ok() || options.iterations == 0) return result;
  const Eigen::Matrix<double, 3, Eigen::Dynamic> p = source.template cast<double>();
  const Eigen::Matrix<double, 3, Eigen::Dynamic> q = target.template cast<double>();
  const Eigen::VectorXd w = weights.template cast<double>();
  const double c2 = options.scale * options.scale;
  for (int i = 0; i < options.iterations; ++i) {
    const Eigen::Matrix3d R = result.T_target_source.topLeftCorner<3, 3>();
    const Eigen::Vector3d t = result.T_target_source.topRightCorner<3, 1>();
    const Eigen::ArrayXd r2 = ((R * p).colwise() + t - q).colwise().squaredNorm().transpose().array();
    const Eigen::VectorXd reweighted = (w.array() * (c2 / (c2 + r2)).square()).matrix();
    // The input was checked by the first solve, and the new weights are w scaled into (0, 1].
    WeightedKabschResult next = detail::solve_weighted_kabsch(p, q, reweighted, solve);
    if (!next.ok()) break;
    result = next;
  }
  return result;
}

}  // namespace eadreg
