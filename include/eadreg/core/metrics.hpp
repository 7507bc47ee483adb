#pragma once
// Registration metrics exactly as HRegNet computes them (docs/eval-json.md):
//   RRE = degrees(arccos(clip((tr(R̂ᵀR) − 1) / 2, −1, 1)))   [degrees]
//   RTE = ‖t̂ − t‖₂                                          [metres]
//   success = RTE < 2 m and RRE < 5° (both thresholds are parameters);
// and a summary over many pairs: recall, mean ± std of RTE and RRE over the
// successful pairs only, and the median and mean time per pair.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <string>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/transform.hpp"
#include "eadreg/core/types.hpp"

namespace eadreg {

/// Success thresholds; a pair succeeds when both errors are strictly below.
struct SuccessThresholds {
  double max_rte_m = 2.0;
  double max_rre_deg = 5.0;
};

/// Errors of one registered pair.
struct PairMetrics {
  double rre_deg = 0.0;
  double rte_m = 0.0;
  bool success = false;
  /// Time spent on the pair in milliseconds; NaN when it was not timed.
  double time_ms = std::numeric_limits<double>::quiet_NaN();
};

namespace detail {
inline void require_finite_transform(const Transform& T, const char* what) {
  if (!T.allFinite()) throw invalid_argument(std::string(what) + ": transform has a NaN or infinite entry");
}

/// The rotation angle of R in degrees, arccos(clip((tr R - 1) / 2, -1, 1)),
/// with the radians turned to degrees as (angle * 180) / pi: the trajectory
/// metrics' and SymmetryCheck's same-pose test (relative_rotation_error_deg
/// rounds angle * (180 / pi), HRegNet's).
inline double arccos_angle_deg(const Eigen::Matrix3d& R) {
  return std::acos(std::clamp(0.5 * (R.trace() - 1.0), -1.0, 1.0)) * 180.0 / kPi;
}
}  // namespace detail

/// Relative rotation error in degrees between an estimate and the ground
/// truth (arccos form, as HRegNet; clipped so rounding cannot give NaN).
inline double relative_rotation_error_deg(const Transform& T_estimate, const Transform& T_ground_truth) {
  detail::require_finite_transform(T_estimate, "relative_rotation_error_deg (estimate)");
  detail::require_finite_transform(T_ground_truth, "relative_rotation_error_deg (ground truth)");
  const Eigen::Matrix3d R_est = T_estimate.topLeftCorner<3, 3>();
  const Eigen::Matrix3d R_gt = T_ground_truth.topLeftCorner<3, 3>();
  const double cos_angle = std::clamp(0.5 * ((R_est.transpose() * R_gt).trace() - 1.0), -1.0, 1.0);
  return detail::radians_to_degrees(std::acos(cos_angle));
}

/// Relative translation error in metres, ‖t̂ − t‖₂.
inline double relative_translation_error_m(const Transform& T_estimate, const Transform& T_ground_truth) {
  detail::require_finite_transform(T_estimate, "relative_translation_error_m (estimate)");
  detail::require_finite_transform(T_ground_truth, "relative_translation_error_m (ground truth)");
  return (T_estimate.topRightCorner<3, 1>() - T_ground_truth.topRightCorner<3, 1>()).norm();
}

/// RRE, RTE and success of one pair. `time_ms` is stored as given (NaN =
/// not timed; otherwise it must be finite and >= 0).
inline PairMetrics evaluate_pair(const Transform& T_estimate, const Transform& T_ground_truth,
                                 double time_ms = std::numeric_limits<double>::quiet_NaN(),
                                 const SuccessThresholds& thresholds = {}) {
  if (!(thresholds.max_rte_m > 0.0) || !(thresholds.max_rre_deg > 0.0)) {
    throw invalid_argument("evaluate_pair: success thresholds must be > 0");
  }
  if (!std::isnan(time_ms) && (!std::isfinite(time_ms) || time_ms < 0.0)) {
    throw invalid_argument("evaluate_pair: time_ms must be NaN (not timed) or finite and >= 0, found " +
                           std::to_string(time_ms));
  }
  PairMetrics m;
  m.rre_deg = relative_rotation_error_deg(T_estimate, T_ground_truth);
  m.rte_m = relative_translation_error_m(T_estimate, T_ground_truth);
  m.success = m.rte_m < thresholds.max_rte_m && m.rre_deg < thresholds.max_rre_deg;
  m.time_ms = time_ms;
  return m;
}

/// Summary over many pairs, in the paper's table columns. Error statistics
/// are over successful pairs only (NaN when none succeeded); stds are
/// population stds (divide by n, as numpy's default np.std that HRegNet uses).
struct MetricsSummary {
  std::size_t pairs = 0;
  std::size_t successes = 0;
  double recall = 0.0;  // successes / pairs, in [0, 1]
  double rte_mean_m = 0.0, rte_std_m = 0.0;
  double rre_mean_deg = 0.0, rre_std_deg = 0.0;
  std::size_t timed_pairs = 0;  // pairs whose time_ms is not NaN
  double time_median_ms = 0.0;  // over all timed pairs (NaN when none)
  double time_mean_ms = 0.0;
};

/// Summarises per-pair metrics. Throws on an empty list.
inline MetricsSummary summarize(const std::vector<PairMetrics>& per_pair) {
  if (per_pair.empty()) throw invalid_argument("summarize: no pairs");
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const auto mean_and_std = [nan](const std::vector<double>& values, double& mean, double& stddev) {
    if (values.empty()) {
      mean = stddev = nan;
      return;
    }
    double sum = 0.0;
    for (double v : values) sum += v;
    mean = sum / static_cast<double>(values.size());
    double squares = 0.0;
    for (double v : values) squares += (v - mean) * (v - mean);
    stddev = std::sqrt(squares / static_cast<double>(values.size()));
  };

  MetricsSummary s;
  s.pairs = per_pair.size();
  std::vector<double> rte, rre, times;
  for (std::size_t i = 0; i < per_pair.size(); ++i) {
    const PairMetrics& m = per_pair[i];
    if (!std::isfinite(m.rte_m) || !std::isfinite(m.rre_deg)) {
      throw invalid_argument("summarize: pair " + std::to_string(i) + " has a non-finite RTE or RRE");
    }
    if (m.success) {
      rte.push_back(m.rte_m);
      rre.push_back(m.rre_deg);
    }
    if (!std::isnan(m.time_ms)) times.push_back(m.time_ms);
  }
  s.successes = rte.size();
  s.recall = static_cast<double>(s.successes) / static_cast<double>(s.pairs);
  mean_and_std(rte, s.rte_mean_m, s.rte_std_m);
  mean_and_std(rre, s.rre_mean_deg, s.rre_std_deg);
  s.timed_pairs = times.size();
  if (times.empty()) {
    s.time_median_ms = s.time_mean_ms = nan;
  } else {
    double unused_std = 0.0;
    mean_and_std(times, s.time_mean_ms, unused_std);
    std::sort(times.begin(), times.end());
    const std::size_t mid = times.size() / 2;
    s.time_median_ms = times.size() % 2 == 1 ? times[mid] : 0.5 * (times[mid - 1] + times[mid]);
  }
  return s;
}

}  // namespace eadreg
