#pragma once
// Trajectory errors of an odometry run against ground-truth poses:
//   - KITTI's odometry metrics (devkit evaluate_odometry): for every 10th
//     first frame and each segment length L in 100..800 m that the path
//     allows, E = (G_f^-1 G_l)^-1 (P_f^-1 P_l) with l the first frame at
//     least L further along the ground-truth path; translation error
//     |t(E)| / L in %, rotation error angle(E) / L in degrees per 100 m;
//   - end-point drift: the same E from the first to the last frame with a
//     pose, over the path length between them (for sequences shorter than
//     100 m, where no segment fits);
//   - pairs (i, i + d): RTE and RRE (core/metrics.hpp) of P_i^-1 P_{i+d}.
// Poses map each frame into one world frame; frames without a pose (gaps)
// and pairs across segments are left out.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/metrics.hpp"
#include "eadreg/core/types.hpp"

namespace eadreg {

/// One frame of an estimated trajectory.
struct TrajectoryPose {
  bool valid = false;   ///< has an estimate and a ground truth
  int segment = 0;      ///< estimates of different segments are not comparable
  Transform estimate = Transform::Identity();
  Transform ground_truth = Transform::Identity();
};

struct SegmentError {
  double length_m = 0.0;
  std::size_t count = 0;
  double translation_pct = 0.0;        ///< mean |t(E)| / L, %
  double rotation_deg_per_100m = 0.0;  ///< mean angle(E) / L * 100
};

struct TrajectoryErrors {
  double path_length_m = 0.0;         ///< ground truth, first to last valid frame of segment 0
  std::vector<SegmentError> segments;  ///< lengths that fit; empty for short sequences
  double translation_pct = 0.0;        ///< mean over all segments (KITTI's t_rel), 0 when none fit
  double rotation_deg_per_100m = 0.0;  ///< KITTI's r_rel
  double end_point_drift_m = 0.0;
  double end_point_drift_pct = 0.0;    ///< of path_length_m
  double end_point_rotation_deg = 0.0;
  std::size_t pairs = 0;               ///< pairs (i, i + d) evaluated
  double pair_rte_mean_m = 0.0, pair_rte_median_m = 0.0, pair_rte_max_m = 0.0;
  double pair_rre_mean_deg = 0.0, pair_rre_median_deg = 0.0, pair_rre_max_deg = 0.0;
};

namespace detail {
inline Transform relative(const Transform& from, const Transform& to) { return from.inverse() * to; }
inline double rotation_angle_deg(const Transform& E) { return arccos_angle_deg(E.topLeftCorner<3, 3>()); }
inline double median_of(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}
}  // namespace detail

/// Errors of segment 0 of `poses` (index = frame); `pair_gap` is d of the pairs.
inline TrajectoryErrors trajectory_errors(const std::vector<TrajectoryPose>& poses, std::size_t pair_gap = 10) {
  if (pair_gap == 0) throw invalid_argument("trajectory_errors: pair_gap must be >= 1");
  TrajectoryErrors out;
  std::vector<std::size_t> frames;  // valid frames of segment 0, in order
  for (std::size_t i = 0; i < poses.size(); ++i) {
    if (!poses[i].estimate.allFinite() || !poses[i].ground_truth.allFinite()) {
      if (poses[i].valid) throw invalid_argument("trajectory_errors: frame " + std::to_string(i) + " has a NaN pose");
    }
    if (poses[i].valid && poses[i].segment == 0) frames.push_back(i);
  }
  if (frames.size() < 2) return out;
  // Ground-truth distance along the path, over every frame with a ground truth in between.
  std::vector<double> distance(frames.size(), 0.0);
  for (std::size_t k = 1; k < frames.size(); ++k) {
    distance[k] = distance[k - 1] + (poses[frames[k]].ground_truth.topRightCorner<3, 1>() -
                                     poses[frames[k - 1]].ground_truth.topRightCorner<3, 1>()).norm();
  }
  out.path_length_m = distance.back();
  const auto error_of = [&](std::size_t a, std::size_t b) {
    const TrajectoryPose& f = poses[frames[a]];
    const TrajectoryPose& l = poses[frames[b]];
    return Transform(detail::relative(f.ground_truth, l.ground_truth).inverse() * detail::relative(f.estimate, l.estimate));
  };
  const Transform E_end = error_of(0, frames.size() - 1);
  out.end_point_drift_m = E_end.topRightCorner<3, 1>().norm();
  out.end_point_drift_pct = out.path_length_m > 0 ? 100.0 * out.end_point_drift_m / out.path_length_m : 0.0;
  out.end_point_rotation_deg = detail::rotation_angle_deg(E_end);

  double t_sum = 0.0, r_sum = 0.0;
  std::size_t all = 0;
  for (double length = 100.0; length <= 800.0; length += 100.0) {
    SegmentError s;
    s.length_m = length;
    for (std::size_t a = 0; a < frames.size(); a += 10) {
      std::size_t b = a;
      while (b < frames.size() && distance[b] < distance[a] + length) ++b;
      if (b == frames.size()) break;
      const Transform E = error_of(a, b);
      const double t = E.topRightCorner<3, 1>().norm() / length, r = detail::rotation_angle_deg(E) / length;
      s.translation_pct += 100.0 * t;
      s.rotation_deg_per_100m += 100.0 * r;
      ++s.count;
    }
    if (s.count == 0) break;
    t_sum += s.translation_pct;
    r_sum += s.rotation_deg_per_100m;
    all += s.count;
    s.translation_pct /= static_cast<double>(s.count);
    s.rotation_deg_per_100m /= static_cast<double>(s.count);
    out.segments.push_back(s);
  }
  if (all > 0) {
    out.translation_pct = t_sum / static_cast<double>(all);
    out.rotation_deg_per_100m = r_sum / static_cast<double>(all);
  }

  std::vector<double> rte, rre;
  for (std::size_t i = 0; i + pair_gap < poses.size(); ++i) {
    const TrajectoryPose& a = poses[i];
    const TrajectoryPose& b = poses[i + pair_gap];
    if (!a.valid || !b.valid || a.segment != b.segment) continue;
    const PairMetrics m = evaluate_pair(detail::relative(a.estimate, b.estimate), detail::relative(a.ground_truth, b.ground_truth));
    rte.push_back(m.rte_m);
    rre.push_back(m.rre_deg);
  }
  out.pairs = rte.size();
  if (!rte.empty()) {
    const auto mean = [](const std::vector<double>& v) { double s = 0; for (double x : v) s += x; return s / static_cast<double>(v.size()); };
    out.pair_rte_mean_m = mean(rte);
    out.pair_rre_mean_deg = mean(rre);
    out.pair_rte_median_m = detail::median_of(rte);
    out.pair_rre_median_deg = detail::median_of(rre);
    out.pair_rte_max_m = *std::max_element(rte.begin(), rte.end());
    out.pair_rre_max_deg = *std::max_element(rre.begin(), rre.end());
  }
  return out;
}

}  // namespace eadreg
