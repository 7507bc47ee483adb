#pragma once
// Mirror check of a final answer: is the source a reflection of the scene?
// Not part of the paper.
//
// No rigid motion maps a reflected scan onto the scene it shows, but a scan
// mirrored about a horizontal plane (its z axis flipped, or a left-handed
// frame) keeps its walls, poles and facades vertical and in place: an answer
// near the identity lays them on the target's, and only the ground, the
// ceiling and what breaks the scene's up-down symmetry disagree. Mirrored
// back, the source lies on the target far better than the answer lays it.
// The check mirrors the warped source about z = 0 of the target frame (z is
// up, as the upright prior assumes), lines up the heights of the mirror
// image and the target (the ground dominates both), refines it briefly and
// compares its support with the answer's: the answer fails when the mirror
// image is better supported by more than `max_mirror_gain`. A right answer
// is the best supported pose of a proper scan, so its mirror image gains
// nothing. A mirror about a vertical plane keeps the vertical and shows as
// low support, unless the scene is itself mirror symmetric, where no
// geometric test can tell the two apart (docs/result.md).
#include <algorithm>
#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/transform.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/sampling/stride_subset.hpp"
#include "eadreg/search/kdtree.hpp"
#include "eadreg/solver/point_to_plane_icp.hpp"
#include "eadreg/solver/symmetry_check.hpp"

namespace eadreg {

struct MirrorCheckOptions {
  bool enabled = true;
  /// The answer fails when its mirror image's support (fraction of the
  /// scored source points on target surfaces) exceeds the answer's by more.
  double max_mirror_gain = 0.1;
  /// Height bins (cloud units) of the profiles that line up the mirror image.
  double height_bin = 0.2;
  /// Target points in the height profile (an even stride).
  int max_target_points = 4000;
};

struct MirrorCheckResult {
  bool ok = true;
  double answer_support = 0.0;  ///< SymmetryCheck::support() of the answer, every surface
  double mirror_support = 0.0;  ///< the same for the refined mirror image (0 when disabled)
  double gain = 0.0;            ///< mirror_support - answer_support: below 0 for a proper cloud's right answer
  std::string message;          ///< why not ok (empty when ok)
};

/// The named policy: see the file comment. It scores with the symmetry
/// check's support measure, sample sizes and brief refinement.
struct MirrorCheck {
  MirrorCheckOptions options{};

  void validate() const {
    if (!(options.max_mirror_gain >= 0.0 && options.max_mirror_gain < 1.0)) {
      throw invalid_argument("MirrorCheckOptions: max_mirror_gain must be in [0, 1)");
    }
    if (!(options.height_bin > 0.0 && std::isfinite(options.height_bin))) {
      throw invalid_argument("MirrorCheckOptions: height_bin must be finite and > 0");
    }
    if (options.max_target_points < 1) throw invalid_argument("MirrorCheckOptions: max_target_points must be >= 1");
  }

  /// Checks T_target_source (`source`: the dense source cloud in its frame)
  /// against the target's dense tree and its unit normals, one per point.
  /// `answer_support`: the answer's support() when the caller has it
  /// (SymmetryCheckResult::answer_support), else it is measured here.
  MirrorCheckResult check(const Points3f& source, const Transform& T_target_source, const KdTree3f& target_tree,
                          const Points3f& target_normals, const SymmetryCheck& scoring,
                          std::optional<double> answer_support = std::nullopt) const {
    validate();
    MirrorCheckResult result;
    if (!options.enabled || source.cols() < 6) return result;
    const SymmetryCheckOptions& so = scoring.options;
    const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
    const Points3f sample = stride_subset(source, so.max_source_points);
    result.answer_support = answer_support ? *answer_support
                                           : scoring.support(sample, T_target_source, target_tree, target_normals, up,
                                                             so.max_normal_vertical);

    Points3f mirrored = transform_points(T_target_source, sample);
    mirrored.row(2) = -mirrored.row(2);
    Transform T_lined_up = Transform::Identity();
    T_lined_up(2, 3) = height_offset(mirrored, stride_subset(target_tree.points(), options.max_target_points));
    const Points3f refine_sample = stride_subset(mirrored, std::min(so.refine_source_points, so.max_source_points));
    if (so.refine_iterations > 0) {
      const PointToPlaneIcp icp = brief_point_to_plane(so.refine_iterations, so.refine_start_gate_m, so.refine_final_gate_m);
      T_lined_up = icp.refine(refine_sample, target_tree, target_normals, T_lined_up).T_target_source;
    }
    result.mirror_support = scoring.support(mirrored, T_lined_up, target_tree, target_normals, up, so.max_normal_vertical);
    result.gain = result.mirror_support - result.answer_support;
    if (result.gain > options.max_mirror_gain) {
      result.ok = false;
      result.message = "the source mirrored about a horizontal plane lies on the target better than the answer lays it (" +
                       std::to_string(result.mirror_support * 100.0) + "% of the points on target surfaces against " +
                       std::to_string(result.answer_support * 100.0) +
                       "%): no rigid motion maps a reflection; is a cloud's z axis flipped (a left-handed frame)?";
    }
    return result;
  }

 private:
  /// The vertical shift that best lines up the height profile of `moving`
  /// with that of `fixed` (the peak of their cross-correlation).
  double height_offset(const Points3f& moving, const Points3f& fixed) const {
    const float low = std::min(moving.row(2).minCoeff(), fixed.row(2).minCoeff());
    const float high = std::max(moving.row(2).maxCoeff(), fixed.row(2).maxCoeff());
    // At most 4096 bins, whatever the clouds' height range: the search is quadratic in them.
    const double bin = std::max(options.height_bin, static_cast<double>(high - low) / 4095.0);
    const auto bins = static_cast<std::ptrdiff_t>(std::floor((high - low) / bin)) + 1;
    const auto profile = [&](const Points3f& cloud) {
      std::vector<double> counts(static_cast<std::size_t>(bins), 0.0);
      for (Eigen::Index i = 0; i < cloud.cols(); ++i) {
        const auto b = static_cast<std::ptrdiff_t>(std::floor((cloud(2, i) - low) / bin));
        counts[static_cast<std::size_t>(std::clamp<std::ptrdiff_t>(b, 0, bins - 1))] += 1.0 / static_cast<double>(cloud.cols());
      }
      return counts;
    };
    const std::vector<double> m = profile(moving), f = profile(fixed);
    std::ptrdiff_t best_shift = 0;
    double best = -1.0;
    for (std::ptrdiff_t shift = 1 - bins; shift < bins; ++shift) {
      double score = 0.0;
      for (std::ptrdiff_t b = std::max<std::ptrdiff_t>(0, -shift); b < std::min(bins, bins - shift); ++b) {
        score += m[static_cast<std::size_t>(b)] * f[static_cast<std::size_t>(b + shift)];
      }
      if (score > best) {
        best = score;
        best_shift = shift;
      }
    }
    return static_cast<double>(best_shift) * bin;
  }
};

}  // namespace eadreg
