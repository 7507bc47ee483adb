#pragma once
// Weighted rigid solver of the paper's eq. 9 (weighted Kabsch / SVD), in
// double whatever the input scalar:
//   w ← w / Σw,  p̄ = Σ w p,  q̄ = Σ w q,
//   H = Σ w (p − p̄)(q − q̄)ᵀ = U S Vᵀ,
//   R = V · diag(1, 1, det(V Uᵀ)) · Uᵀ   (reflection fix),
//   t = q̄ − R p̄,
// so that T_target_source = [R t] minimises Σ w ‖R p + t − q‖².
//
// Misuse throws invalid_argument: empty input, not 3xN, mismatched sizes,
// NaN/Inf coordinates, negative/NaN/Inf weights. Input that is well formed but
// does not determine a unique transform returns a status other than ok (and
// the identity, never to be used as an answer): total weight near zero, fewer
// than 3 effective points, or collinear/coincident points (rank H < 2).
// HRegNet normalises by Σw + 1e-4 and silently returns the identity on
// failure; we normalise exactly and report the failure instead.
#include <cmath>
#include <string>
#include <utility>

#include <Eigen/Core>
#include <Eigen/SVD>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"

namespace eadreg {

/// Why a weighted rigid solve did or did not produce a transform.
enum class RigidSolveStatus {
  ok,                   // unique solution; T_target_source is the answer
  zero_weights,         // Σw below min_total_weight
  too_few_points,       // fewer than 3 nonzero weights or effective points
  degenerate_geometry,  // points collinear or coincident: rotation not unique
};

/// Human-readable status name.
inline const char* to_string(RigidSolveStatus status) {
  switch (status) {
    case RigidSolveStatus::ok: return "ok";
    case RigidSolveStatus::zero_weights: return "zero_weights";
    case RigidSolveStatus::too_few_points: return "too_few_points";
    case RigidSolveStatus::degenerate_geometry: return "degenerate_geometry";
  }
  return "unknown";
}

/// Thresholds that decide when the input is degenerate.
struct WeightedKabschOptions {
  /// Σw below this (absolute) means the weights are all near zero.
  double min_total_weight = 1e-6;
  /// Kish's effective count (Σw)²/Σw² below this means too few points;
  /// equal weights on n points give n. Compared with a 1e-9 relative slack.
  double min_effective_points = 3.0;
  /// Degenerate when s₂(H) ≤ this · s₁(H) (collinear source or target).
  /// Float coordinates of collinear points are off the line by rounding,
  /// ~1e-7 relative, so the default sits above that.
  double min_singular_ratio = 1e-6;
  /// Degenerate when s₁(H) ≤ this · rms‖p‖ · rms‖q‖ (coincident points;
  /// the scale is the magnitude at which rounding happens).
  double min_relative_spread = 1e-12;
};

/// Result of weighted_kabsch().
struct WeightedKabschResult {
  /// The solution when status == ok; the identity otherwise.
  Transform T_target_source = Transform::Identity();
  RigidSolveStatus status = RigidSolveStatus::zero_weights;
  /// Singular values of H, largest first (zero when not computed).
  Eigen::Vector3d singular_values = Eigen::Vector3d::Zero();
  /// Kish's effective number of points, (Σw)²/Σw².
  double effective_points = 0.0;
  /// Points with a weight > 0.
  Eigen::Index nonzero_weights = 0;
  /// sqrt(Σ w ‖R p + t − q‖²) with normalised w (0 when status != ok).
  double weighted_rms_residual = 0.0;

  bool ok() const { return status == RigidSolveStatus::ok; }
};

namespace detail {
/// Eq. 9 on input weighted_kabsch() has already checked: finite points,
/// matching sizes, weights finite and >= 0, valid options.
inline WeightedKabschResult solve_weighted_kabsch(const Eigen::Matrix<double, 3, Eigen::Dynamic>& p,
                                                  const Eigen::Matrix<double, 3, Eigen::Dynamic>& q, Eigen::VectorXd w,
                                                  const WeightedKabschOptions& options) {
  WeightedKabschResult result;
  const double total = w.sum();
  result.nonzero_weights = (w.array() > 0.0).count();
  result.effective_points = total > 0.0 ? total * total / w.squaredNorm() : 0.0;
  if (!(total >= options.min_total_weight) || total <= 0.0) {
    result.status = RigidSolveStatus::zero_weights;
    return result;
  }
  if (result.nonzero_weights < 3 || result.effective_points < options.min_effective_points * (1.0 - 1e-9)) {
    result.status = RigidSolveStatus::too_few_points;
    return result;
  }

  w /= total;
  const Eigen::Vector3d p_mean = p * w;
  const Eigen::Vector3d q_mean = q * w;
  const Eigen::Matrix<double, 3, Eigen::Dynamic> p_centred = p.colwise() - p_mean;
  const Eigen::Matrix<double, 3, Eigen::Dynamic> q_centred = q.colwise() - q_mean;
  const Eigen::Matrix3d H = p_centred * w.asDiagonal() * q_centred.transpose();

  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  result.singular_values = svd.singularValues();
  const double scale = std::sqrt(p.colwise().squaredNorm().dot(w)) * std::sqrt(q.colwise().squaredNorm().dot(w));
  const double s1 = result.singular_values(0), s2 = result.singular_values(1);
  if (!(s1 > options.min_relative_spread * scale) || !(s2 > options.min_singular_ratio * s1)) {
    result.status = RigidSolveStatus::degenerate_geometry;
    return result;
  }

  const Eigen::Matrix3d& U = svd.matrixU();
  const Eigen::Matrix3d& V = svd.matrixV();
  const Eigen::Vector3d fix(1.0, 1.0, (V * U.transpose()).determinant() < 0.0 ? -1.0 : 1.0);
  const Eigen::Matrix3d R = V * fix.asDiagonal() * U.transpose();
  const Eigen::Vector3d t = q_mean - R * p_mean;

  result.T_target_source.topLeftCorner<3, 3>() = R;
  result.T_target_source.topRightCorner<3, 1>() = t;
  result.weighted_rms_residual = std::sqrt(((R * p).colwise() + t - q).colwise().squaredNorm().dot(w));
  result.status = RigidSolveStatus::ok;
  return result;
}
}  // namespace detail

/// Solves eq. 9 for T_target_source from correspondences source.col(i) ↔
/// target.col(i) with weights(i) ≥ 0. Source and target are 3xN float or
/// double matrices; weights is a length-N vector.
template <typename DerivedSource, typename DerivedTarget, typename DerivedWeights>
WeightedKabschResult weighted_kabsch(const Eigen::MatrixBase<DerivedSource>& source,
                                     const Eigen::MatrixBase<DerivedTarget>& target,
                                     const Eigen::MatrixBase<DerivedWeights>& weights,
                                     const WeightedKabschOptions& options = {}) {
  const Eigen::Index n = source.cols();
  if (source.rows() != 3 || target.rows() != 3) {
    throw invalid_argument("weighted_kabsch: source and target must be 3xN, found " + std::to_string(source.rows()) +
                           "x" + std::to_string(source.cols()) + " and " + std::to_string(target.rows()) + "x" +
                           std::to_string(target.cols()));
  }
  if (n == 0) throw invalid_argument("weighted_kabsch: no correspondences");
  if (target.cols() != n) {
    throw invalid_argument("weighted_kabsch: source has " + std::to_string(n) + " points, target " +
                           std::to_string(target.cols()));
  }
  if ((weights.rows() != 1 && weights.cols() != 1) || weights.size() != n) {
    throw invalid_argument("weighted_kabsch: expected " + std::to_string(n) + " weights, found a " +
                           std::to_string(weights.rows()) + "x" + std::to_string(weights.cols()) + " matrix");
  }
  if (!(options.min_total_weight >= 0.0) || !(options.min_effective_points >= 0.0) ||
      !(options.min_singular_ratio >= 0.0) || !(options.min_relative_spread >= 0.0) ||
      !std::isfinite(options.min_total_weight + options.min_effective_points + options.min_singular_ratio +
                     options.min_relative_spread)) {
    throw invalid_argument("weighted_kabsch: options must be finite and >= 0");
  }
  if (!source.allFinite() || !target.allFinite()) {
    throw invalid_argument("weighted_kabsch: source or target has a NaN or infinite coordinate");
  }

  const Eigen::Matrix<double, 3, Eigen::Dynamic> p = source.template cast<double>();
  const Eigen::Matrix<double, 3, Eigen::Dynamic> q = target.template cast<double>();
  Eigen::VectorXd w(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    w(i) = static_cast<double>(weights(i));
    if (!std::isfinite(w(i)) || w(i) < 0.0) {
      throw invalid_argument("weighted_kabsch: weight " + std::to_string(i) + " is " + std::to_string(w(i)) +
                             "; weights must be finite and >= 0");
    }
  }

  return detail::solve_weighted_kabsch(p, q, std::move(w), options);
}

}  // namespace eadreg
