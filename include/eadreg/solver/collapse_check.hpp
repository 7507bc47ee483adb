#pragma once
// Collapse check of a final answer: is it a distinct peak of support along
// the street, or a point on a plateau? Not part of the paper.
//
// Along a straight street walls lie on walls and road on road whatever the
// shift along it, so between scans far apart (30-40 m, a third of their
// points shared) an answer can collapse to almost no motion and still pass
// every support test. Only what faces along the street (poles, car ends,
// cross streets) fixes the position there, and it is too little to rank the
// answers by support alone. A right answer is a peak: shifted along the
// street by a few metres or more it loses much of its structure support. A
// collapsed one is not: the shifts beside it, and the true pose far along
// the street, are about as well supported. The check shifts the answer
// along the less constrained wall axis (the symmetry check's) from
// `min_shift_m` out to `max_shift_m` or the target's extent, ranks the
// shifts by how many source points land on target surfaces facing along
// that axis (the only ones a shift moves off their plane), refines the best
// few and scores them as the symmetry check scores street shifts (structure
// only). The answer fails when one keeps more than `max_support_ratio` of
// its structure support. It runs only where the answer's support along the
// weak direction is below `below_weak_direction_support`: where more of the
// street's facing surfaces are supported, no shift is as well supported
// (measured margins: docs/result.md).
#include <algorithm>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/parallel.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/sampling/stride_subset.hpp"
#include "eadreg/search/kdtree.hpp"
#include "eadreg/core/transform.hpp"
#include "eadreg/solver/point_to_plane_icp.hpp"
#include "eadreg/solver/support.hpp"
#include "eadreg/solver/symmetry_check.hpp"

namespace eadreg {

struct CollapseCheckOptions {
  bool enabled = true;
  /// Shifts along the axis: every `step_m` from min_shift_m (nearer ones are
  /// the symmetry check's street shifts) out to max_shift_m or the target's
  /// extent along the axis, whichever is shorter (cloud units).
  double min_shift_m = 3.0;
  double step_m = 1.0;
  double max_shift_m = 45.0;
  /// The shifts ranked by the points of the symmetry check's refinement
  /// sample within step_m of a target surface facing along the axis and
  /// within half of it of its plane; this many best are refined
  /// (`refine_iterations` point-to-plane steps: the axis is the direction
  /// the refinement converges slowest along) and scored.
  int refined_shifts = 20;
  int refine_iterations = 10;
  /// Runs only for answers with a weak-direction support below this.
  double below_weak_direction_support = 0.3;
  /// The answer fails when a refined shift keeps more than this fraction of
  /// its structure support.
  double max_support_ratio = 0.97;
  /// OpenMP threads for the ranking and the refinements; any count gives the same result.
  int threads = 1;
  /// Metres per unit of the clouds, for the lengths in messages only.
  double metres_per_unit = 1.0;
};

struct CollapseCheckResult {
  bool ok = true;
  double answer_support = 0.0;  ///< the answer's structure support (SymmetryCheck::support)
  double best_shift_support = 0.0;  ///< the best refined shift's
  double best_shift = 0.0;      ///< its shift along the axis (cloud units; 0 when none ran)
  /// best_shift_support / answer_support: how much of the answer's support
  /// the best shift keeps (0 when no shift ran, 1 or more on a plateau).
  double ratio = 0.0;
  std::string message;          ///< why not ok (empty when ok)
};

/// The named policy: see the file comment. It scores with the symmetry
/// check's street-shift support, sample sizes and brief refinement.
struct CollapseCheck {
  CollapseCheckOptions options{};

  void validate() const {
    const CollapseCheckOptions& o = options;
    if (!(o.min_shift_m > 0.0 && o.step_m > 0.0 && o.max_shift_m >= o.min_shift_m && std::isfinite(o.max_shift_m))) {
      throw invalid_argument("CollapseCheckOptions: need 0 < min_shift_m <= max_shift_m (finite) and step_m > 0");
    }
    if (o.refine_iterations < 0) throw invalid_argument("CollapseCheckOptions: refine_iterations must be >= 0");
    if (!(o.below_weak_direction_support >= 0.0)) {
      throw invalid_argument("CollapseCheckOptions: below_weak_direction_support must be >= 0");
    }
    if (o.refined_shifts < 1) throw invalid_argument("CollapseCheckOptions: refined_shifts must be >= 1");
    if (!(o.max_support_ratio > 0.0 && o.max_support_ratio <= 1.0)) {
      throw invalid_argument("CollapseCheckOptions: max_support_ratio must be in (0, 1]");
    }
    if (o.threads < 1) throw invalid_argument("CollapseCheckOptions: threads must be >= 1");
  }

  /// Checks T_target_source (`source`: the dense source cloud in its frame)
  /// against the target's dense tree and its unit normals, one per point;
  /// `weak_direction_support` is the answer's (solver/support.hpp).
  CollapseCheckResult check(const Points3f& source, const Transform& T_target_source, const KdTree3f& target_tree,
                            const Points3f& target_normals, const SymmetryCheck& scoring,
                            double weak_direction_support) const {
    validate();
    CollapseCheckResult result;
    if (!options.enabled || source.cols() < 6 || weak_direction_support >= options.below_weak_direction_support) {
      return result;
    }
    const SymmetryCheckOptions& so = scoring.options;
    Eigen::Vector3d up, wall_a, wall_b;
    SymmetryCheck::dominant_axes(target_normals, up, wall_a, wall_b);
    const Eigen::Vector3d axis = SymmetryCheck::less_constrained(target_normals, wall_a, wall_b);
    const std::vector<double> shifts = shift_grid(target_tree.points(), axis);
    if (shifts.empty()) return result;

    const Points3f sample = stride_subset(source, so.max_source_points);
    const Points3f refine_sample = stride_subset(source, std::min(so.refine_source_points, so.max_source_points));
    result.answer_support = scoring.support(sample, T_target_source, target_tree, target_normals, up, so.street_max_normal_vertical);
    const std::vector<double> ranked = best_shifts(shifts, axis, refine_sample, T_target_source, target_tree, target_normals);

    const PointToPlaneIcp icp = brief_point_to_plane(options.refine_iterations, so.refine_start_gate_m, so.refine_final_gate_m);
    std::vector<double> support(ranked.size(), 0.0);
    parallel_for(options.threads, static_cast<std::ptrdiff_t>(ranked.size()), [&](std::ptrdiff_t i) {
      Transform T = shifted(T_target_source, ranked[static_cast<std::size_t>(i)] * axis);
      if (options.refine_iterations > 0) T = icp.refine(refine_sample, target_tree, target_normals, T).T_target_source;
      // A shift that refines back onto the answer is the answer itself.
      if ((T.topRightCorner<3, 1>() - T_target_source.topRightCorner<3, 1>()).norm() < 0.5 * options.min_shift_m) return;
      support[static_cast<std::size_t>(i)] = scoring.support(sample, T, target_tree, target_normals, up, so.street_max_normal_vertical);
    });
    const auto best = std::max_element(support.begin(), support.end());
    result.best_shift_support = *best;
    result.best_shift = ranked[static_cast<std::size_t>(best - support.begin())];
    result.ratio = result.answer_support > 0.0 ? result.best_shift_support / result.answer_support
                                                : (result.best_shift_support > 0.0 ? 1.0 : 0.0);
    if (result.ratio > options.max_support_ratio) {
      result.ok = false;
      result.message = "ambiguous: the answer shifted " + std::to_string(options.metres_per_unit * result.best_shift).substr(0, 5) +
                       " m along the less constrained wall axis keeps " + std::to_string(100.0 * result.ratio).substr(0, 5) +
                       "% of its support on target structure: along a straight street the answer may have collapsed "
                       "(scans far apart?)";
    }
    return result;
  }

 private:
  static Transform shifted(const Transform& T, const Eigen::Vector3d& offset) {
    Transform moved = T;
    moved.topRightCorner<3, 1>() += offset;
    return moved;
  }

  /// +-min_shift_m, +-(min_shift_m + step_m), ... up to the shorter of
  /// max_shift_m and the target's extent along `axis`.
  std::vector<double> shift_grid(const Points3f& target, const Eigen::Vector3d& axis) const {
    const Eigen::RowVectorXf along = axis.cast<float>().transpose() * target;
    const double extent = static_cast<double>(along.maxCoeff() - along.minCoeff());
    std::vector<double> shifts;
    for (double d = options.min_shift_m; d <= std::min(options.max_shift_m, extent); d += options.step_m) {
      shifts.push_back(d);
      shifts.push_back(-d);
    }
    return shifts;
  }

  /// Points of `sample`, warped by T, within step_m of a target point whose
  /// normal faces along `axis` and within half of it of that point's plane.
  double facing_support(const Points3f& sample, const Transform& T, const KdTree3f& target_tree,
                        const Points3f& target_normals, const Eigen::Vector3d& axis) const {
    const Eigen::Vector2d along = axis.head<2>().normalized();
    const float gate2 = static_cast<float>(options.step_m * options.step_m);
    const Points3f warped = transform_points(T, sample);
    Eigen::Index supported = 0;
    for (Eigen::Index i = 0; i < warped.cols(); ++i) {
      const auto found = target_tree.nearest_within(warped.col(i), gate2);
      if (!found) continue;
      const Eigen::Vector3f n = target_normals.col(found->first);
      if (facing_weight(n, along) < min_facing_weight) continue;
      const float off_plane = n.dot(warped.col(i) - target_tree.points().col(found->first));
      if (std::abs(off_plane) <= 0.5f * static_cast<float>(options.step_m)) ++supported;
    }
    return static_cast<double>(supported);
  }

  /// The refined_shifts shifts with the most facing_support(), unrefined.
  std::vector<double> best_shifts(const std::vector<double>& shifts, const Eigen::Vector3d& axis, const Points3f& sample,
                                  const Transform& T_target_source, const KdTree3f& target_tree,
                                  const Points3f& target_normals) const {
    std::vector<std::pair<double, double>> scored(shifts.size());
    parallel_for(options.threads, static_cast<std::ptrdiff_t>(shifts.size()), [&](std::ptrdiff_t i) {
      const double d = shifts[static_cast<std::size_t>(i)];
      scored[static_cast<std::size_t>(i)] = {
          -facing_support(sample, shifted(T_target_source, d * axis), target_tree, target_normals, axis), d};
    });
    const std::size_t keep = std::min(scored.size(), static_cast<std::size_t>(options.refined_shifts));
    std::partial_sort(scored.begin(), scored.begin() + static_cast<std::ptrdiff_t>(keep), scored.end());
    std::vector<double> best;
    for (std::size_t i = 0; i < keep; ++i) best.push_back(scored[i].second);
    return best;
  }
};

}  // namespace eadreg
