#pragma once
// The pipeline's answer and its final check as functions of values: the
// dense refinement (point-to-plane ICP) and its verifier, or, without it,
// the superpoint verifier; and the choice among the answers tried.
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "eadreg/core/types.hpp"
#include "eadreg/pipeline/frame.hpp"
#include "eadreg/pipeline/model.hpp"
#include "eadreg/pipeline/options.hpp"
#include "eadreg/pipeline/policy_traits.hpp"
#include "eadreg/pipeline/result.hpp"
#include "eadreg/solver/dense_verifier.hpp"
#include "eadreg/solver/point_to_plane_icp.hpp"
#include "eadreg/solver/superpoint_verifier.hpp"
#include "eadreg/solver/weak_axis_check.hpp"

namespace eadreg {

/// The dense refinement's answer and the final check's verdict on it.
struct DenseAnswer {
  PointToPlaneIcpResult icp;
  DenseCheck check;
  int iterations = 0;  ///< of every round and restart
};

/// The final check's options in the coordinates of a scene at scale s. Its
/// gates scale with the scene, except two that stay in metres: the size
/// that tells a room from a street, and the weak-direction gate, which must
/// bridge the sensor's ring spacing (a sparse VLP-16's right indoor answers
/// failed it at 0.3 s m: docs/indoor.md). A scene the scale rule shrank
/// (s < 1) is a room whatever the extent of its voxelized points, which
/// weigh far walls seen through doors as much as the near ones (docs/indoor.md).
/// Its symmetric alternatives keep to the coarse stage's upright prior.
inline DenseVerifierOptions scaled_check(const PipelineOptions& options, double scale) {
  DenseVerifierOptions check = options.dense.check;
  check.symmetry.shifts_below_std_m =
      scale < 1.0 ? std::numeric_limits<double>::infinity() : check.symmetry.shifts_below_std_m / scale;
  check.support_gate_m /= scale;
  check.symmetry.threads = options.threads;
  check.symmetry.max_tilt_deg = options.coarse.upright.max_tilt_deg;
  check.symmetry.metres_per_unit = scale;
  check.weak_axis.threads = options.threads;
  check.collapse.min_shift_m /= scale;
  check.collapse.step_m /= scale;
  check.collapse.max_shift_m /= scale;
  check.collapse.threads = options.threads;
  check.collapse.metres_per_unit = scale;
  check.weak_axis.metres_per_unit = scale;
  return check;
}

/// The weakest normal directions of the clouds with weak normals, in the
/// target frame of T_target_source (usually none).
inline std::vector<WeakDirection> weak_normal_directions(const CloudFeatures& src, const CloudFeatures& tgt,
                                                         const Transform& T_target_source) {
  std::vector<WeakDirection> directions;
  if (src.degeneracy.weak_normals) {
    directions.push_back({T_target_source.topLeftCorner<3, 3>() * src.degeneracy.weakest_direction,
                          "the source " + src.degeneracy.reason});
  }
  if (tgt.degeneracy.weak_normals) directions.push_back({tgt.degeneracy.weakest_direction, "the target " + tgt.degeneracy.reason});
  return directions;
}

/// The dense refinement from `T_start` (more rounds while it has not
/// converged), its final check, and a restart from a better supported pose
/// next to the answer: the refinement stopped in a local minimum (docs/result.md).
template <class DenseRefiner>
DenseAnswer dense_answer(const DenseRefiner& dense_refiner, const CloudFeatures& src, const CloudFeatures& tgt,
                         const Transform& T_start, const PipelineOptions& options) {
  const DenseVerifier verifier{scaled_check(options, tgt.scale)};
  const DenseRefiner refiner = detail::with_threads(dense_refiner, options.threads);
  DenseAnswer answer;
  const auto verify = [&](const PointToPlaneIcpResult& refined) {
    return verifier.check(refined, *src.dense_tree, tgt.refinement_tree(), tgt.refinement_normals, tgt.weak_direction,
                          weak_normal_directions(src, tgt, refined.T_target_source));
  };
  const auto refine_from = [&](const Transform& T) {
    PointToPlaneIcpResult refined = refiner.refine(src.dense, tgt.refinement_tree(), tgt.refinement_normals, T);
    answer.iterations += refined.iterations;
    for (int round = 0; round < options.dense.unconverged_rounds && !refined.converged; ++round) {
      refined = refiner.refine(src.dense, tgt.refinement_tree(), tgt.refinement_normals, refined.T_target_source);
      answer.iterations += refined.iterations;
    }
    return refined;
  };
  answer.icp = refine_from(T_start);
  answer.check = verify(answer.icp);
  for (int restart = 0; restart < options.dense.local_minimum_restarts && answer.check.T_better_nearby; ++restart) {
    answer.icp = refine_from(*answer.check.T_better_nearby);
    answer.check = verify(answer.icp);
  }
  return answer;
}

/// Sets r's answer, support, information and status from the dense refinement.
inline void record(RegistrationResult& r, const DenseAnswer& a) {
  r.T_target_source = a.icp.T_target_source;
  r.dense_iterations = a.iterations;
  r.dense_converged = a.icp.converged;
  r.information = a.icp.information;
  r.inlier_ratio = a.icp.inlier_ratio;
  r.structure_ratio = a.icp.structure_ratio;
  r.target_structure_share = a.icp.target_structure_share;
  r.weak_direction_support = a.check.weak_direction_support;
  r.symmetry_margin = a.check.symmetry_margin;
  r.collapse_ratio = a.check.collapse_ratio;
  r.mirror_gain = a.check.mirror_gain;
  r.message = a.check.message;
  switch (a.check.verdict) {
    case DenseVerdict::ok: r.status = Status::ok; break;
    case DenseVerdict::unconstrained: r.status = Status::degenerate; break;
    case DenseVerdict::low_support: r.status = Status::low_confidence; break;
    case DenseVerdict::ambiguous: r.status = Status::ambiguous; break;
    case DenseVerdict::mirrored: r.status = Status::low_confidence; break;
  }
}

/// The superpoint verifier's thresholds: those the caller left negative
/// come from the model's calibration.
inline SuperpointVerifierOptions calibrated_thresholds(const SuperpointVerifierOptions& set, const ModelHyperParameters& h) {
  SuperpointVerifierOptions thresholds = set;
  const auto calibrate = [](double& value, double calibrated) { if (value < 0.0) value = calibrated; };
  calibrate(thresholds.min_fine_confidence, h.verify_min_fine_confidence);
  calibrate(thresholds.min_inlier_ratio, h.verify_min_inlier_ratio);
  calibrate(thresholds.min_structure_ratio, h.verify_min_structure_ratio);
  calibrate(thresholds.min_weak_direction, h.verify_min_weak_direction);
  return thresholds;
}

/// Without the dense refinement: the fine superpoints of r.T_target_source
/// checked against the target (solver/superpoint_verifier.hpp); sets r's
/// support ratios and status.
inline void superpoint_check(RegistrationResult& r, const CloudFeatures& src, const CloudFeatures& tgt,
                             const Model& model, const PipelineOptions& options) {
  const double confidence = options.fine.enabled ? r.fine_confidence : r.coarse_confidence;
  const SuperpointCheck check = SuperpointVerifier{calibrated_thresholds(options.superpoint_check, model.hyper())}.check(
      src.levels.back().points, r.T_target_source, *tgt.dense_tree, tgt.levels.back().points, confidence);
  r.inlier_ratio = check.inlier_ratio;
  r.structure_ratio = check.structure_ratio;
  r.weak_direction_support = check.weak_direction;
  r.status = check.ok ? Status::ok : Status::low_confidence;
  r.message = check.message;
  if (r.ok() && tgt.scale < options.superpoint_check.min_scene_scale) {
    r.status = Status::low_confidence;
    r.message = "a scene at scale " + std::to_string(tgt.scale) +
                " (a room): without the dense refinement the answer is only as accurate as the fine superpoints "
                "(about 0.8 m in a room); use the default preset";
  }
}

/// Without the weak-axis check (no dense refinement, or the check off), an
/// answer for a cloud whose normals barely see a direction cannot be
/// verified along it: it is returned as `degenerate`, with the cloud's reason.
inline void flag_unchecked_weak_normals(RegistrationResult& r, const CloudFeatures& src, const CloudFeatures& tgt,
                                        const PipelineOptions& options) {
  if (options.dense.enabled && options.dense.check.weak_axis.enabled) return;
  for (int c = 0; c < 2; ++c) {
    const CloudDegeneracy& d = (c == 0 ? src : tgt).degeneracy;
    if (!d.weak_normals) continue;
    r.status = Status::degenerate;
    r.message = std::string(c == 0 ? "the source " : "the target ") + d.reason + "; not checked along it (" +
                (options.dense.enabled ? "the weak-axis check is off" : "no dense refinement") + ")";
    return;
  }
}

/// Whether `candidate` replaces `incumbent`: an ok answer always does; of
/// two failed ones, the one with more support off the ground.
inline bool better(const RegistrationResult& candidate, const RegistrationResult& incumbent) {
  return candidate.ok() || (!incumbent.ok() && candidate.structure_ratio > incumbent.structure_ratio);
}

/// `refine_and_verify(hypothesis, index)` on each hypothesis in turn until
/// one passes the final check; otherwise the best() of the failed ones (the
/// first of equals). Both retries use it: over the coarse K, and over the
/// coarse answers of one K.
template <class Hypothesis, class RefineAndVerify>
RegistrationResult best_of(const std::vector<Hypothesis>& hypotheses, RefineAndVerify&& refine_and_verify) {
  RegistrationResult best;
  for (std::size_t i = 0; i < hypotheses.size(); ++i) {
    RegistrationResult trial = refine_and_verify(hypotheses[i], static_cast<int>(i));
    if (i == 0 || better(trial, best)) best = std::move(trial);
    if (best.ok()) break;
  }
  return best;
}

}  // namespace eadreg
