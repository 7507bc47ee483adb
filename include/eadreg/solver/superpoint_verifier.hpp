#pragma once
// Final check of an answer when there is no dense refinement (the `paper`
// preset): how the fine source superpoints, warped by the answer, sit on the
// target's dense surfaces. Not part of the paper; thresholds and their
// measured separation: docs/result.md.
#include <string>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/features/normals.hpp"
#include "eadreg/search/kdtree.hpp"
#include "eadreg/solver/support.hpp"

namespace eadreg {

struct SuperpointVerifierOptions {
  double gate_m = 0.5;              ///< a warped superpoint is an inlier within this of a dense target point
  NormalOptions normals{Neighbourhood{1.0f, 16}};  ///< target surface normals at the inliers
  /// Thresholds; negative means the model's calibration (Pipeline), and
  /// without one the fallback below.
  double min_fine_confidence = -1.0;  ///< mean confidence of the last fine step
  double min_inlier_ratio = -1.0;
  double min_structure_ratio = -1.0;  ///< inliers on target surfaces off the ground (|n_z| < 0.7)
  double min_weak_direction = -1.0;   ///< inliers on target surfaces facing the least constrained direction
  /// Answers of scenes the scale rule shrank below this scale (rooms, s < 1)
  /// are not ok: without the dense refinement they are only as accurate as
  /// the fine superpoints, ~0.8 m in a room (docs/result.md); 0 keeps them.
  double min_scene_scale = 1.0;
  static constexpr double fallback_fine_confidence = 0.3;
  static constexpr double fallback_inlier_ratio = 0.3;
  static constexpr double fallback_structure_ratio = 0.06;
  static constexpr double fallback_weak_direction = 0.02;
};

struct SuperpointCheck {
  double inlier_ratio = 0.0;
  double structure_ratio = 0.0;
  double weak_direction = 0.0;
  bool ok = false;
  std::string message;  ///< why not ok
};

/// Ground finds ground at any horizontal offset, and facades find facades
/// along a street, so inliers alone would pass wrong answers: the structure
/// and weak-direction fractions (as answer_support(), solver/support.hpp)
/// and the fine network's own confidence decide.
struct SuperpointVerifier {
  SuperpointVerifierOptions options{};

  SuperpointCheck check(const Points3f& source_superpoints, const Transform& T_target_source,
                        const KdTree3f& target_dense_tree, const Points3f& target_superpoints,
                        double fine_confidence) const {
    if (!(options.gate_m > 0.0)) throw invalid_argument("SuperpointVerifier: gate_m must be > 0");
    SuperpointCheck c;
    const Eigen::Index n = source_superpoints.cols();
    if (n == 0 || target_superpoints.cols() == 0) {
      c.message = "no superpoints to check";
      return c;
    }
    const Points3f warped = transform_points(T_target_source, source_superpoints);
    const float gate2 = static_cast<float>(options.gate_m * options.gate_m);
    Points3f inliers(3, n);
    Eigen::Index m = 0;
    for (Eigen::Index i = 0; i < n; ++i) {
      if (target_dense_tree.nearest_within(warped.col(i), gate2)) inliers.col(m++) = warped.col(i);
    }
    inliers.conservativeResize(3, m);
    const Points3f inlier_normals = estimate_normals_at(target_dense_tree, inliers, options.normals);
    const Eigen::Vector2d weak = least_constrained_direction(estimate_normals_at(target_dense_tree, target_superpoints, options.normals));
    Eigen::Index structure = 0, along = 0;
    for (Eigen::Index j = 0; j < m; ++j) {
      const Eigen::Vector3f normal = inlier_normals.col(j);
      if (std::abs(normal.z()) < 0.7f) ++structure;
      if (facing_weight(normal, weak) >= min_facing_weight) ++along;
    }
    const auto total = static_cast<double>(n);
    c.inlier_ratio = static_cast<double>(m) / total;
    c.structure_ratio = static_cast<double>(structure) / total;
    c.weak_direction = static_cast<double>(along) / total;
    const auto percent = [](double x) { return std::to_string(x * 100.0) + "%"; };
    const auto threshold = [](double set, double fallback) { return set >= 0.0 ? set : fallback; };
    using O = SuperpointVerifierOptions;
    if (fine_confidence < threshold(options.min_fine_confidence, O::fallback_fine_confidence)) {
      c.message = "the fine stage's mean confidence is " + std::to_string(fine_confidence);
    } else if (c.inlier_ratio < threshold(options.min_inlier_ratio, O::fallback_inlier_ratio)) {
      c.message = "only " + percent(c.inlier_ratio) + " of the fine superpoints lie on a target surface";
    } else if (c.structure_ratio < threshold(options.min_structure_ratio, O::fallback_structure_ratio)) {
      c.message = "only " + percent(c.structure_ratio) + " of the fine superpoints lie on a target surface off the ground";
    } else if (c.weak_direction < threshold(options.min_weak_direction, O::fallback_weak_direction)) {
      c.message = "only " + percent(c.weak_direction) +
                  " of the fine superpoints lie on surfaces facing the least constrained direction (a straight street?)";
    } else {
      c.ok = true;
    }
    return c;
  }
};

}  // namespace eadreg
