#pragma once
// What a registration returns. Meaning of each status: docs/result.md.
#include <string>
#include <utility>
#include <vector>

#include "eadreg/core/types.hpp"

namespace eadreg {

/// Whether the answer can be trusted. Anything but `ok` means: do not use
/// T_target_source without another check.
enum class Status {
  ok,                ///< every stage ran and the final confidence passed its threshold
  too_few_points,    ///< a cloud had too few valid points for the configured stages
  degenerate,        ///< the geometry does not constrain all six degrees of freedom
  low_confidence,    ///< the stages ran but too little support was found for the answer
  ambiguous,         ///< a 90/180-degree turn of the answer is about as well supported (a symmetric scene)
};

inline const char* to_string(Status status) {
  switch (status) {
    case Status::ok: return "ok";
    case Status::too_few_points: return "too_few_points";
    case Status::degenerate: return "degenerate";
    case Status::low_confidence: return "low_confidence";
    case Status::ambiguous: return "ambiguous";
  }
  return "unknown";
}

/// Which path of register_frames gave the answer (docs/odometry.md).
enum class RegistrationPath {
  global,  ///< the global stages (coarse, fine, dense refinement): no prior, or the prior's answer failed the final check
  prior,   ///< the dense refinement from the caller's T_target_source_guess passed the final check
};

inline const char* to_string(RegistrationPath path) { return path == RegistrationPath::prior ? "prior" : "global"; }

/// 6x6 information matrix of a pose, order (omega, v): see RegistrationResult::information.
using Information6d = Eigen::Matrix<double, 6, 6>;

/// Wall time of one stage, in milliseconds (monotonic clock).
struct StageTime {
  std::string stage;
  double ms = 0.0;
};

/// Full output of Pipeline::register_pair and eadreg::align.
struct RegistrationResult {
  Status status = Status::low_confidence;
  std::string message;  ///< why the status is not ok (empty when ok)

  Transform T_target_source = Transform::Identity();  ///< final answer
  Transform T_coarse = Transform::Identity();         ///< after the coarse stage (eq. 9)
  std::vector<Transform> T_fine_steps;                ///< accumulated transform after each DDIM step (eq. 15)
  int coarse_k = 0;                ///< K of the coarse candidates the result came from (PipelineOptions::coarse.retry_k)
  int coarse_hypothesis = 0;       ///< which coarse answer, best supported first, the result started from
  RegistrationPath path = RegistrationPath::global;  ///< prior: answered by the refinement from the guess
  std::string prior_message;       ///< why the guess was not accepted ("" without a guess or when path == prior)
  /// Of T_target_source, from the final point-to-plane refinement's normal
  /// equations (PointToPlaneIcpResult::information): tangent order
  /// (omega_x, omega_y, omega_z, v_x, v_y, v_z) with the true pose
  /// [Exp(omega) | v] * T_target_source, i.e. a perturbation in the target
  /// frame, rotation in radians, translation in metres. Zero when there was
  /// no dense refinement (docs/result.md).
  Information6d information = Information6d::Zero();

  double coarse_confidence = 0.0;  ///< mean predicted confidence w_i of the coarse correspondences (eq. 8)
  double fine_confidence = 0.0;    ///< mean confidence of the last fine step
  double inlier_ratio = 0.0;       ///< fraction of final correspondences within the inlier distance
  double weak_direction_support = 0.0;  ///< weak_direction_support() of the final answer (solver/support.hpp)
  double structure_ratio = 0.0;    ///< the same, counting only targets off the ground (walls, poles, cars)
  double target_structure_share = 0.0;  ///< share of the target's refinement points off the ground (the bar's scale)
  double symmetry_margin = 0.0;    ///< SymmetryCheckResult::margin of the final answer (1: no alternative counted)
  double collapse_ratio = 0.0;     ///< CollapseCheckResult::ratio of the final answer (0 when the check did not run)
  double mirror_gain = 0.0;        ///< MirrorCheckResult::gain of the final answer (0 when the check did not run)
  int dense_iterations = 0;        ///< of the dense refinement, every round and restart (0 without one)
  bool dense_converged = false;    ///< its last round converged (PointToPlaneIcpResult::converged)
  double scale = 1.0;              ///< the scene scale s the stages ran at (PipelineOptions::input.scale; 1 outdoors)

  int source_points = 0;           ///< after preprocessing
  int target_points = 0;
  int source_kept = 0;             ///< coarse superpoints kept by the outlier filter (eq. 2)
  int target_kept = 0;
  int source_filtered = 0;         ///< coarse superpoints removed by the outlier filter or the ground mask
  int target_filtered = 0;
  int source_ground = 0;           ///< coarse superpoints on the ground (PipelineOptions::gmm.mask_ground)
  int target_ground = 0;

  std::vector<StageTime> stage_times;  ///< in pipeline order
  double total_ms = 0.0;

  bool ok() const { return status == Status::ok; }
};

}  // namespace eadreg
