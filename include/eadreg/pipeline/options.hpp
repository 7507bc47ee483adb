#pragma once
// The pipeline's run-time settings, one group per stage (docs/pipeline.md);
// checked by validate_pipeline_options (pipeline/option_checks.hpp).
#include <cstddef>
#include <cstdint>
#include <optional>
#include <vector>

#include "eadreg/diffusion/autoregressive_refiner.hpp"
#include "eadreg/features/degeneracy.hpp"
#include "eadreg/features/ground.hpp"
#include "eadreg/features/yaw_profile.hpp"
#include "eadreg/features/normals.hpp"
#include "eadreg/features/voxel_normals.hpp"
#include "eadreg/solver/dense_verifier.hpp"
#include "eadreg/solver/robust_kabsch.hpp"
#include "eadreg/solver/superpoint_verifier.hpp"
#include "eadreg/solver/upright_prior.hpp"

namespace eadreg {

/// How the metric settings follow the scene's size (docs/indoor.md). The
/// clouds are divided by a scale s before any stage and the answer's
/// translation is multiplied by it, so every voxel, radius and gate, and the
/// model's geometry, act at s times their metres.
struct SceneScaleOptions {
  /// true: s = clamp(sigma / reference_std_m, min_scale, 1), sigma the smaller
  /// of the two clouds' largest principal standard deviation (one cloud's for
  /// describe_frame); false: s = `fixed`.
  bool automatic = true;
  double fixed = 1.0;
  /// Below every outdoor scan measured (KITTI >= 11.6 m, the simulated sets
  /// >= 11.1 m), so outdoor scans keep s = 1 and their figures.
  double reference_std_m = 10.0;
  double min_scale = 0.05;
};

/// Checks of each input cloud before any stage (docs/robustness.md).
struct InputOptions {
  std::size_t min_points = 100;  ///< distinct points after the voxel grid, per cloud
  DegeneracyOptions degeneracy{};  ///< shape and normal tests on each preprocessed cloud
  /// When the target's centroid is farther than this from the origin (m),
  /// both clouds are shifted by it in double before the float stages (local
  /// map or UTM frames) and the answer is shifted back. The refinement's
  /// information test failed from ~200 m on (docs/robustness.md); scans in a
  /// sensor frame (centroids <= 3.6 m measured) are never shifted, so the
  /// networks see the coordinates they were trained on.
  double recentre_beyond_m = 20.0;
  /// Scene-scale check: a cloud (of at least min_points points) whose largest
  /// principal standard deviation is below this times the scale s (m) is not
  /// registered (Status::degenerate). The metric gates and the model fit
  /// outdoor scans (>= 11.6 m); scenes of <= 3.6 m at s = 1 gave wrong answers
  /// that passed every final check (docs/robustness.md). 0 disables.
  double min_scene_std_m = 6.0;
  SceneScaleOptions scale{};
};

/// The heading search before the global stages (pipeline/heading_search.hpp).
struct HeadingSearchOptions {
  bool enabled = true;
  /// Headings tried first, best agreeing first (the local maxima of the yaw
  /// profiles' agreement), until one passes the final check.
  int estimated_headings = 2;
  /// Then the source as given, when no estimated heading was within
  /// as_given_within_deg of 0 (taken as 0: the learned stages were trained
  /// on sources turned by up to +-30 degrees).
  bool then_as_given = true;
  double as_given_within_deg = 30.0;
  double min_separation_deg = 30.0;  ///< headings closer than this to one tried are not tried
  /// An ok answer of a turned source ends the search when its
  /// weak-direction support reaches this (the collapse check's gate); a
  /// thinner one is compared with the answers of the headings left. An ok
  /// answer of the source as given always ends it.
  double settled_weak_direction_support = 0.3;
  /// An ok answer needs this times the structure support of any other
  /// heading's different answer; else it is ambiguous.
  double min_structure_gain = 1.5;
  YawProfileOptions profile{};       ///< in the clouds' units (after the scene scale)
};

/// The GMM stage (eq. 1-2) and the ground mask after it.
struct GmmStageOptions {
  bool enabled = true;     ///< false: the paper's "w/o GMM"
  int components = 8;      ///< J (eq. 1)
  bool mask_ground = true;  ///< keep ground superpoints out of coarse matching (not in the paper)
  GroundMaskOptions ground{};
};

/// The coarse stage (eq. 3-9) and the answers it hands on.
struct CoarseStageOptions {
  int k = 0;                    ///< K of the coarse candidates (eq. 6)
  bool use_consistency = true;  ///< pairwise-consistency gate before eq. 9 (not in the paper)
  /// Correspondences agreeing with a coarse answer: 4, the fewest a clique
  /// may have, because the final check decides (docs/pipeline.md).
  int min_consistent = 4;
  /// Coarse answers: up to `cliques` consistency cliques (each next one
  /// among the candidates earlier ones leave), ranked by answer_support() of
  /// the fine superpoints within `support_gate_m` when the dense refinement
  /// is on (clique order otherwise); the first `hypotheses` are refined in
  /// turn until one passes the final check (why: docs/pipeline.md).
  int cliques = 12;
  int hypotheses = 3;
  double support_gate_m = 2.0;
  /// When no coarse answer passes the final check with the model's K, the
  /// coarse stage runs once more with this many candidates per superpoint
  /// (0 or <= K: never).
  int retry_k = 16;
  /// Coarse answers that turn the vertical upside down are dropped before
  /// the ranking (solver/upright_prior.hpp).
  UprightPriorOptions upright{};
};

/// The fine stage (eq. 10-15, Algorithm 1).
struct FineStageOptions {
  bool enabled = true;     ///< false: the paper's "only coarse"
  int k = 0;               ///< K of the fine candidates (eq. 11)
  int sampling_steps = 0;  ///< S, DDIM steps per fine level
  FineState state = FineState::denoised;  ///< zero / fresh_noise: ablations that blind F_f to C_t
  /// The last solve of the last fine level, re-weighted against the fused
  /// points of superpoints without a partner (docs/pipeline.md); in the
  /// clouds' units. iterations = 0: eq. 14's weighted SVD alone.
  RobustKabschOptions final_solve{3, 0.3};
};

/// How the refinement's target normals are estimated.
enum class RefinementNormals {
  nearest_points,  ///< PCA of each target's neighbourhood (`DenseStageOptions::normals`)
  voxel_moments    ///< PCA per coarse voxel of pooled moments (`DenseStageOptions::voxel_normals`)
};

/// The dense refinement and its final check (not in the paper).
struct DenseStageOptions {
  bool enabled = true;  ///< point-to-plane ICP after the fine stage
  /// Target normals: pooled moments of the 8 nearest 1 m voxels (within
  /// 3 m), or per point from the 48 nearest within 3 m, either enough to span
  /// several sparse VLP-16 rings (docs/pipeline.md).
  RefinementNormals normal_method = RefinementNormals::voxel_moments;
  VoxelNormalOptions voxel_normals{};
  NormalOptions normals{Neighbourhood{3.0f, 48}};  ///< used when normal_method is nearest_points
  /// Target points of the refinement and its checks: an even stride through
  /// the target's dense cloud down to at most this many (0: all). Their
  /// normals still come from every dense point (docs/pipeline.md).
  std::size_t max_target_points = 8192;
  /// The final check after the refinement (solver/dense_verifier.hpp; its
  /// thresholds: docs/result.md).
  DenseVerifierOptions check{};
  /// Times the refinement starts again from a better supported pose that the
  /// symmetry check found next to the answer (DenseCheck::T_better_nearby).
  int local_minimum_restarts = 1;
  /// Rounds of the refinement added, from where it stopped, while its
  /// iterations run out with the pose still moving (a slow valley: a
  /// room's coupled tilt and height took 45 iterations; docs/result.md).
  int unconverged_rounds = 2;
};

/// Run-time settings, one group per stage. Zero for a count means "as the
/// model was trained".
struct PipelineOptions {
  std::vector<std::size_t> levels;  ///< superpoints per level, coarse first; empty = the model's
  std::vector<float> descriptor_radii{1.2f};  ///< FPFH radius per level, coarse first; the last repeats (m)
  /// The learned detector's p in w = 1/(σ^p + 1e-5); empty = the model's
  /// (LearnedDescriptor::detector_sigma_power). Refused for FPFH models.
  std::optional<float> detector_sigma_power;
  InputOptions input{};
  HeadingSearchOptions heading{};
  GmmStageOptions gmm{};
  CoarseStageOptions coarse{};
  FineStageOptions fine{};
  DenseStageOptions dense{};
  /// The final check when the dense refinement is off (solver/superpoint_verifier.hpp).
  SuperpointVerifierOptions superpoint_check{};
  std::uint64_t seed = 0;  ///< subsets and the DDIM noise
  /// > 1 with OpenMP: the two clouds side by side, then within the stages
  /// (F_c and F_f, the candidate search, the refinement and its checks);
  /// the same result for any count.
  int threads = 1;
};

}  // namespace eadreg
