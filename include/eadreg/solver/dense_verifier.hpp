#pragma once
// Final check of an answer after the dense refinement (the default preset):
// the refinement must be constrained in every direction (and along any
// direction a cloud's normals barely see, held by the scene), the refined source
// must lie on target surfaces, off the ground and along the scene's least
// constrained direction, and it must be better supported than its symmetric
// alternatives and than its mirror image. Not part of the paper; what each threshold separates, as
// measured: docs/result.md.
#include <algorithm>
#include <optional>
#include <string>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/search/kdtree.hpp"
#include "eadreg/solver/collapse_check.hpp"
#include "eadreg/solver/mirror_check.hpp"
#include "eadreg/solver/point_to_plane_icp.hpp"
#include "eadreg/solver/support.hpp"
#include "eadreg/solver/symmetry_check.hpp"
#include "eadreg/solver/weak_axis_check.hpp"

namespace eadreg {

struct DenseVerifierOptions {
  double min_inlier_ratio = 0.1;             ///< PointToPlaneIcpResult::inlier_ratio
  double min_structure_ratio = 0.06;         ///< PointToPlaneIcpResult::structure_ratio (off the ground)
  /// In open scenes the bar drops to this fraction of the target's own
  /// structure share (PointToPlaneIcpResult::target_structure_share) when
  /// that is lower: min(min_structure_ratio, this * share); 0 keeps the fixed bar.
  double min_structure_of_target_share = 0.2;
  double min_weak_direction_support = 0.15;  ///< weak_direction_support() within support_gate_m
  double support_gate_m = 0.3;
  /// Directions of clouds with weak normals (CloudDegeneracy::weak_normals)
  /// must hold the answer; disabled, the pipeline reports their answers `degenerate`.
  WeakAxisCheckOptions weak_axis{};
  SymmetryCheckOptions symmetry{};  ///< better supported than its 90/180-degree turns
  CollapseCheckOptions collapse{};  ///< a peak of support along the street, not a plateau
  MirrorCheckOptions mirror{};      ///< last: better supported than its mirror image (scored as `symmetry` scores)
};

/// Which check failed, in the order they run.
enum class DenseVerdict {
  ok,
  unconstrained,  ///< the refinement's information, or the scene along a weak direction, leaves a direction free
  low_support,    ///< too few points on surfaces, off the ground, or along the weak direction
  ambiguous,      ///< a symmetric alternative is about as well supported
  mirrored,       ///< the source's mirror image is better supported: a reflected cloud
};

struct DenseCheck {
  DenseVerdict verdict = DenseVerdict::ok;
  double weak_direction_support = 0.0;  ///< always measured
  double symmetry_margin = 0.0;         ///< SymmetryCheckResult::margin; 0 when the symmetry check did not run
  double collapse_ratio = 0.0;          ///< CollapseCheckResult::ratio; 0 when the collapse check did not run
  double mirror_gain = 0.0;             ///< MirrorCheckResult::gain; 0 when the mirror check did not run
  std::string message;                  ///< why not ok
  /// SymmetryCheckResult::better_nearby's pose, when there was one: where the
  /// refinement should start again.
  std::optional<Transform> T_better_nearby;
  bool ok() const { return verdict == DenseVerdict::ok; }
};

struct DenseVerifier {
  DenseVerifierOptions options{};

  void validate() const {
    if (!(options.support_gate_m > 0.0)) throw invalid_argument("DenseVerifier: support_gate_m must be > 0");
    if (!(options.min_structure_of_target_share >= 0.0)) {
      throw invalid_argument("DenseVerifier: min_structure_of_target_share must be >= 0");
    }
    WeakAxisCheck{options.weak_axis}.validate();
    CollapseCheck{options.collapse}.validate();
    MirrorCheck{options.mirror}.validate();
  }

  /// The structure ratio an answer must reach on a target with `target_structure_share`.
  double structure_threshold(double target_structure_share) const {
    if (options.min_structure_of_target_share <= 0.0) return options.min_structure_ratio;
    return std::min(options.min_structure_ratio, options.min_structure_of_target_share * target_structure_share);
  }

  /// Checks the refinement `icp` of the source (its dense tree, in its own
  /// frame) against the target's dense tree, its normals (one per point),
  /// the least constrained horizontal direction of those normals and the
  /// directions the clouds' normals barely see (usually none).
  DenseCheck check(const PointToPlaneIcpResult& icp, const KdTree3f& source_tree, const KdTree3f& target_tree,
                   const Points3f& target_normals, const Eigen::Vector2d& weak_direction,
                   const std::vector<WeakDirection>& weak_normal_directions = {}) const {
    validate();
    DenseCheck c;
    c.weak_direction_support = weak_direction_support(source_tree, icp.T_target_source, target_tree.points(),
                                                      target_normals, weak_direction, options.support_gate_m);
    const auto percent = [](double x) { return std::to_string(x * 100.0) + "%"; };
    if (icp.degenerate) {
      c.verdict = DenseVerdict::unconstrained;
      c.message = "the dense refinement is unconstrained in some direction (smallest information eigenvalue " +
                  std::to_string(icp.min_information_eigenvalue) + ")";
    } else if (const WeakAxisCheckResult held = WeakAxisCheck{options.weak_axis}.check(
                   source_tree.points(), icp.T_target_source, target_tree, target_normals, weak_normal_directions);
               !held.ok) {
      c.verdict = DenseVerdict::unconstrained;
      c.message = held.message;
    } else if (icp.inlier_ratio < options.min_inlier_ratio) {
      c.verdict = DenseVerdict::low_support;
      c.message = "only " + percent(icp.inlier_ratio) + " of the source points found a target surface";
    } else if (icp.structure_ratio < structure_threshold(icp.target_structure_share)) {
      c.verdict = DenseVerdict::low_support;
      c.message = "only " + percent(icp.structure_ratio) + " of the source points found a target surface off the ground";
    } else if (c.weak_direction_support < options.min_weak_direction_support) {
      c.verdict = DenseVerdict::low_support;
      c.message = "only " + percent(c.weak_direction_support) +
                  " support along the least constrained horizontal direction (a straight street?)";
    } else {
      check_alternatives(c, icp.T_target_source, source_tree.points(), target_tree, target_normals);
    }
    return c;
  }

 private:
  /// The last three checks of an answer that passed the others: better
  /// supported than its symmetric alternatives, than its far shifts along
  /// the street, then than its mirror image (which reuses the symmetry
  /// check's support of the answer when it ran).
  void check_alternatives(DenseCheck& c, const Transform& T_target_source, const Points3f& source,
                          const KdTree3f& target_tree, const Points3f& target_normals) const {
    const SymmetryCheck symmetric{options.symmetry};
    const SymmetryCheckResult symmetry = symmetric.check(source, T_target_source, target_tree, target_normals);
    c.symmetry_margin = symmetry.margin;
    if (symmetry.better_nearby >= 0) {
      c.T_better_nearby = symmetry.alternatives[static_cast<std::size_t>(symmetry.better_nearby)].T_target_source;
    }
    if (!symmetry.ok) {
      c.verdict = DenseVerdict::ambiguous;
      c.message = symmetry.message;
      return;
    }
    const CollapseCheckResult collapse =
        CollapseCheck{options.collapse}.check(source, T_target_source, target_tree, target_normals, symmetric,
                                              c.weak_direction_support);
    c.collapse_ratio = collapse.ratio;
    if (!collapse.ok) {
      c.verdict = DenseVerdict::ambiguous;
      c.message = collapse.message;
      return;
    }
    const std::optional<double> answer_support =
        options.symmetry.enabled ? std::optional<double>(symmetry.answer_support) : std::nullopt;
    const MirrorCheckResult mirror =
        MirrorCheck{options.mirror}.check(source, T_target_source, target_tree, target_normals, symmetric, answer_support);
    c.mirror_gain = mirror.gain;
    if (!mirror.ok) {
      c.verdict = DenseVerdict::mirrored;
      c.message = mirror.message;
    }
  }
};

}  // namespace eadreg
