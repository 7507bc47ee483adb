#pragma once
// Pipeline<...>: the EADReg registration composed from policy types, each a
// public member that can be replaced or run on its own. Data flow and stage
// names: docs/pipeline.md. Ablations of the paper (only coarse, without GMM,
// K, S, J) are run-time options.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <numeric>
#include <optional>
#include <random>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/parallel.hpp"
#include "eadreg/core/point_traits.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/core/validate.hpp"
#include "eadreg/correspondence/coarse_predictor.hpp"
#include "eadreg/correspondence/geometric_consistency.hpp"
#include "eadreg/diffusion/autoregressive_refiner.hpp"
#include "eadreg/diffusion/ddim.hpp"
#include "eadreg/features/degeneracy.hpp"
#include "eadreg/features/fpfh.hpp"
#include "eadreg/features/ground.hpp"
#include "eadreg/features/learned_backbone.hpp"
#include "eadreg/features/normals.hpp"
#include "eadreg/features/voxel_normals.hpp"
#include "eadreg/gmm/bgmm_filter.hpp"
#include "eadreg/pipeline/frame.hpp"
#include "eadreg/pipeline/model.hpp"
#include "eadreg/pipeline/preprocess.hpp"
#include "eadreg/pipeline/result.hpp"
#include "eadreg/sampling/stride_subset.hpp"
#include "eadreg/sampling/superpoints.hpp"
#include "eadreg/search/kdtree.hpp"
#include "eadreg/solver/point_to_plane_icp.hpp"
#include "eadreg/solver/superpoint_verifier.hpp"
#include "eadreg/solver/dense_verifier.hpp"
#include "eadreg/solver/support.hpp"
#include "eadreg/solver/upright_prior.hpp"
#include "eadreg/solver/weighted_kabsch.hpp"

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

// LevelFeatures, CloudFeatures and Frame: pipeline/frame.hpp.

namespace detail {
template <class T, class = void>
struct has_gmm_fitter : std::false_type {};
template <class T>
struct has_gmm_fitter<T, std::void_t<decltype(std::declval<T&>().fitter.options.components)>> : std::true_type {};
/// Milliseconds since `start` on the monotonic clock.
inline double elapsed_ms(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
}
template <class T, class = void>
struct has_point_count : std::false_type {};
template <class T>
struct has_point_count<T, std::void_t<decltype(std::size_t{std::declval<const T&>().point_count})>> : std::true_type {};
template <class T, class = void>
struct has_detector_sigma_power : std::false_type {};
template <class T>
struct has_detector_sigma_power<T, std::void_t<decltype(std::declval<T&>().detector_sigma_power = 1.0f)>> : std::true_type {};
template <class T, class = void>
struct has_detect_and_describe : std::false_type {};
template <class T>
struct has_detect_and_describe<T, std::void_t<decltype(std::declval<const T&>().detect_and_describe(
                                      std::declval<const Points3f&>(), std::declval<const KdTree3f&>(),
                                      std::declval<const std::vector<std::size_t>&>()))>> : std::true_type {};
template <class T, class = void>
struct has_bind : std::false_type {};
template <class T>
struct has_bind<T, std::void_t<decltype(std::declval<T&>().bind(std::declval<const WeightsFile&>()))>> : std::true_type {};
/// Policies with an OpenMP thread count in their options (PointToPlaneIcp)
/// or as a member (BgmmFilter).
template <class T, class = void>
struct has_threads_option : std::false_type {};
template <class T>
struct has_threads_option<T, std::void_t<decltype(std::declval<T&>().options.threads)>> : std::true_type {};
template <class T, class = void>
struct has_threads_member : std::false_type {};
template <class T>
struct has_threads_member<T, std::void_t<decltype(std::declval<T&>().threads)>> : std::true_type {};

/// A copy of `policy` that runs on `threads` threads, where it can.
template <class Policy>
Policy with_threads(const Policy& policy, int threads) {
  Policy copy = policy;
  if constexpr (has_threads_option<Policy>::value) copy.options.threads = threads;
  if constexpr (has_threads_member<Policy>::value) copy.threads = threads;
  return copy;
}

template <class T, class = void>
struct has_compute_levels : std::false_type {};
template <class T>
struct has_compute_levels<T, std::void_t<decltype(std::declval<const T&>().compute_levels(
                                 std::declval<const Points3f&>(), std::declval<const KdTree3f&>(),
                                 std::declval<const std::vector<Points3f>&>(), std::declval<const std::vector<float>&>()))>>
    : std::true_type {};
}  // namespace detail

/// The scale s of PipelineOptions::input.scale for a scene whose largest
/// principal standard deviation is `largest_std_m`.
inline double scene_scale(double largest_std_m, const SceneScaleOptions& o) {
  if (!o.automatic) return o.fixed;
  return std::min(1.0, std::max(o.min_scale, largest_std_m / o.reference_std_m));
}

/// Empty when a cloud of these principal standard deviations (`stds`, of the
/// input, ascending) spans a scene the pipeline is made for at scale `scale`,
/// else why not (PipelineOptions::input.min_scene_std_m). Clouds of fewer
/// than min_points points, or narrower than 0.1 m in every direction (one
/// voxel at s = 1), are left to the voxel-count check.
inline std::string scene_too_small(const Eigen::Vector3d& stds, Eigen::Index points, double scale,
                                   const PipelineOptions& options) {
  const double needed = options.input.min_scene_std_m * scale;
  if (needed <= 0.0 || points < static_cast<Eigen::Index>(options.input.min_points)) return "";
  if (stds(2) >= needed || stds(2) < 0.1 * scale) return "";
  char text[512];
  std::snprintf(text, sizeof text,
                "spans too small a scene for this pipeline: standard deviations %.2f, %.2f, %.2f m along its "
                "principal axes, the largest must reach %.2f m (PipelineOptions::input.min_scene_std_m %.2f times "
                "the scale %.3g, input.scale); below it the gates and the model are too coarse for the scene",
                stds(2), stds(1), stds(0), needed, options.input.min_scene_std_m, scale);
  return text;
}

/// Preprocessing of one cloud: the voxel grid and subset, the kd-tree and
/// the degeneracy tests (no superpoints yet).
/// `raw` is in the pipeline's scaled coordinates (input / `scale`) and `stds`
/// are the input's principal_stds(); scale 1 and the stds of `raw` by default.
template <class Sampler>
CloudFeatures preprocess_cloud(const Points3f& raw, std::uint64_t seed, const Sampler& sampler,
                               const PipelineOptions& options, double scale = 1.0,
                               const Eigen::Vector3d* stds = nullptr) {
  using clock = std::chrono::steady_clock;
  CloudFeatures f;
  auto t0 = clock::now();
  f.scale = scale;
  f.scene_too_small = scene_too_small(stds ? *stds : principal_stds(raw), raw.cols(), scale, options);
  PreprocessResult pre = sampler(raw, seed);
  f.voxels = pre.voxels;
  f.dense_tree = spatially_ordered_tree(std::move(pre.points));
  f.dense = f.dense_tree->points();
  if (f.voxels < static_cast<Eigen::Index>(options.input.min_points)) {
    f.preprocess_ms = detail::elapsed_ms(t0);
    return f;
  }
  DegeneracyOptions degeneracy = options.input.degeneracy;
  degeneracy.invariance_shift_m /= scale;  // a shift in metres, whatever the scene's scale
  degeneracy.metres_per_unit = scale;
  f.degeneracy = check_degeneracy(*f.dense_tree, degeneracy);
  f.preprocess_ms = detail::elapsed_ms(t0);
  return f;
}

/// Superpoints from the detector, then descriptors at those positions.
template <class Detector, class Descriptor>
void describe_levels_classical(CloudFeatures& f, const Detector& detector, const Descriptor& descriptor,
                               const PipelineOptions& options) {
  using clock = std::chrono::steady_clock;
  auto t1 = clock::now();
  std::vector<SuperpointLevel> levels = detector(f.dense);
  f.detector_ms = detail::elapsed_ms(t1);
  auto t2 = clock::now();
  std::vector<float> radii(levels.size());
  for (std::size_t l = 0; l < levels.size(); ++l) {
    radii[l] = options.descriptor_radii.at(std::min(l, options.descriptor_radii.size() - 1));
  }
  std::vector<DescriptorSet> sets;
  if constexpr (detail::has_compute_levels<Descriptor>::value) {
    // One call shares normals and SPFH between levels.
    std::vector<Points3f> positions;
    for (const SuperpointLevel& level : levels) positions.push_back(level.points);
    sets = descriptor.compute_levels(f.dense, *f.dense_tree, positions, radii);
  } else {
    for (std::size_t l = 0; l < levels.size(); ++l) {
      sets.push_back(descriptor.compute(f.dense, *f.dense_tree, levels[l].points, radii[l]));
    }
  }
  f.levels.resize(levels.size());
  for (std::size_t l = 0; l < levels.size(); ++l) {
    f.levels[l].points = std::move(levels[l].points);
    f.levels[l].descriptors = std::move(sets[l].descriptors);
    f.levels[l].uncertainties = std::move(sets[l].uncertainty);
  }
  f.descriptor_ms = detail::elapsed_ms(t2);
}

/// Superpoints and descriptors of a preprocessed cloud; nothing when it has
/// too few points or is degenerate.
template <class Detector, class Descriptor>
void describe_levels(CloudFeatures& f, const Detector& detector, const Descriptor& descriptor,
                     const PipelineOptions& options) {
  if (f.voxels < static_cast<Eigen::Index>(options.input.min_points) || f.degeneracy.degenerate) return;
  NeighbourTable coarse_knn;  // the coarse superpoints' nearest dense points, when the descriptor found them
  Eigen::MatrixXf coarse_knn_squared_distances;
  if constexpr (detail::has_detect_and_describe<Descriptor>::value) {
    // A learned backbone detects its superpoints from its own σ (features/learned_backbone.hpp).
    Descriptor policy = descriptor;
    if constexpr (detail::has_detector_sigma_power<Descriptor>::value) {
      if (options.detector_sigma_power) policy.detector_sigma_power = *options.detector_sigma_power;
    }
    DetectedLevels d = policy.detect_and_describe(f.dense, *f.dense_tree, detector.sizes);
    f.levels.resize(d.levels.size());
    for (std::size_t l = 0; l < d.levels.size(); ++l) {
      f.levels[l].points = std::move(d.levels[l].points);
      f.levels[l].descriptors = std::move(d.sets[l].descriptors);
      f.levels[l].uncertainties = std::move(d.sets[l].uncertainty);
    }
    f.detector_ms = d.detector_ms;
    f.descriptor_ms = d.descriptor_ms;
    coarse_knn = std::move(d.coarse_knn);
    coarse_knn_squared_distances = std::move(d.coarse_knn_squared_distances);
  } else {
    describe_levels_classical(f, detector, descriptor, options);
  }
  if (options.gmm.mask_ground && !f.levels.empty()) {
    // The ground mask's normals, once per frame; no search of their own when
    // the tables hold at least the normals' cap.
    const auto t = std::chrono::steady_clock::now();
    const std::size_t cap = descriptor.normals.neighbourhood.max_neighbours;
    f.coarse_normals = cap > 0 && cap <= static_cast<std::size_t>(coarse_knn.rows())
                           ? normals_from_knn(f.dense, f.levels.front().points, coarse_knn, coarse_knn_squared_distances,
                                              descriptor.normals)
                           : estimate_normals_at(*f.dense_tree, f.levels.front().points, descriptor.normals);
    f.detector_ms += detail::elapsed_ms(t);
  }
}

/// The ground mask of a described cloud's coarse superpoints
/// (features/ground.hpp): from the normals described with it, or, for a cloud
/// described while the mask was off, from normals estimated here.
inline std::vector<bool> coarse_ground(const CloudFeatures& f, const NormalOptions& normals, const GroundMaskOptions& options) {
  const Points3f& points = f.levels.front().points;
  return f.coarse_normals.cols() == points.cols() ? ground_superpoints(points, f.coarse_normals, options)
                                                  : ground_superpoints(*f.dense_tree, points, normals, options);
}

/// Preprocessing, superpoints and descriptors of one cloud: the part of the
/// pipeline that needs no model. `eadreg dump` exports exactly this.
template <class Sampler, class Detector, class Descriptor>
CloudFeatures describe_cloud(const Points3f& raw, std::uint64_t seed, const Sampler& sampler, const Detector& detector,
                             const Descriptor& descriptor, const PipelineOptions& options) {
  CloudFeatures f = preprocess_cloud(raw, seed, sampler, options);
  describe_levels(f, detector, descriptor, options);
  return f;
}

template <class Detector = SuperpointDetector<UniformWeights>, class Descriptor = FpfhDescriptor,
          class OutlierFilter = BgmmFilter<MeanDistance>, class Predictor = CoarsePredictor,
          class Consistency = SpectralConsistency, class Refiner = AutoregressiveDdimRefiner,
          class DenseRefiner = PointToPlaneIcp, class Sampler = Preprocessor>
class Pipeline {
 public:
  Sampler sampler{};
  Detector detector{};
  Descriptor descriptor{};
  OutlierFilter outlier_filter{};
  Predictor predictor{};
  Consistency consistency{};
  Refiner refiner{};
  DenseRefiner dense_refiner{};
  PipelineOptions options{};

  explicit Pipeline(std::shared_ptr<const Model> model, PipelineOptions opts = {})
      : options(std::move(opts)), model_(std::move(model)) {
    if (!model_) throw invalid_argument("Pipeline: no model given");
    const auto& h = model_->hyper();
    if (h.descriptor_type != Descriptor::type_name) {
      throw invalid_argument("Pipeline: the model was trained on '" + h.descriptor_type + "' descriptors, this pipeline computes '" +
                             Descriptor::type_name + "' ones");
    }
    if constexpr (detail::has_bind<Descriptor>::value) descriptor.bind(model_->weights());
    if (h.descriptor_dim != descriptor_dimension(descriptor)) {
      throw invalid_argument("Pipeline: the model was trained on " + std::to_string(h.descriptor_dim) + "-d " +
                             h.descriptor_type + " descriptors, this pipeline computes " +
                             std::to_string(descriptor_dimension(descriptor)) + "-d ones");
    }
    detector.sizes = options.levels.empty() ? h.levels : options.levels;
    if (detector.sizes.size() < 2) throw invalid_argument("Pipeline: need a coarse and at least one fine level");
  }

  const Model& model() const { return *model_; }

  /// Throws invalid_argument for unusable options (register_pair does too);
  /// lets a caller check them before reading any input.
  void check_options() const { validate_options(); }

  /// Preprocessing, superpoints and descriptors of one cloud (no pairing).
  CloudFeatures describe(const Points3f& raw, std::uint64_t seed) const {
    return describe_cloud(raw, seed, sampler, detector, descriptor, options);
  }

  /// Describes one scan for register_frames (pipeline/frame.hpp says what is
  /// computed now and what lazily). Accepts any cloud type with cloud_traits;
  /// throws invalid_argument on an empty cloud or NaN/Inf coordinates. The
  /// scale (input.scale) is this cloud's own; frames registered together need
  /// one scale, so a sequence describes its later scans with
  /// describe_frame(cloud, first.scale) (Odometry does).
  template <class Cloud>
  Frame describe_frame(const Cloud& cloud) const {
    return describe_frame_at(cloud, nullptr);
  }

  /// As above at a given scale s (> 0): the cloud is divided by s before any stage.
  template <class Cloud>
  Frame describe_frame(const Cloud& cloud, double scale) const {
    if (!(scale > 0.0 && std::isfinite(scale))) {
      throw invalid_argument("describe_frame: the scale must be finite and > 0, found " + std::to_string(scale));
    }
    return describe_frame_at(cloud, &scale);
  }

  /// Computes a frame's lazy parts now (superpoints, descriptors, and the
  /// refinement normals when the dense refinement is on), e.g. on another
  /// thread, or so that the frame can be shared by concurrent registrations.
  void complete_frame(Frame& frame) const {
    require_frame(frame, "complete_frame");
    ensure_levels(frame);
    if (options.dense.enabled) ensure_normals(frame);
  }

  /// Registers two described frames with the global stages; the answer is
  /// bit-identical to register_pair on the clouds they were made from.
  RegistrationResult register_frames(Frame& source, Frame& target) const {
    return register_frames_impl(source, target, nullptr);
  }

  /// As above with a motion prior: first the dense refinement from
  /// `T_target_source_guess` and the final check (the prior path); only when
  /// that fails, the global stages (result.path, result.prior_message).
  /// Throws invalid_argument for a guess that is not a finite rigid transform
  /// (within 1e-3; it is projected onto the nearest rotation).
  RegistrationResult register_frames(Frame& source, Frame& target, const Transform& T_target_source_guess) const {
    const Transform guess = rigid_guess(T_target_source_guess, "register_frames: T_target_source_guess");
    return register_frames_impl(source, target, &guess);
  }

  /// Registers `source` to `target`: the result's T_target_source maps
  /// source points into the target frame. Accepts any cloud type with
  /// cloud_traits (core/point_traits.hpp). Throws invalid_argument on an
  /// empty cloud or NaN/Inf coordinates; other problems are a status.
  /// Describes both clouds and calls register_frames.
  template <class SourceCloud, class TargetCloud>
  RegistrationResult register_pair(const SourceCloud& source, const TargetCloud& target) const {
    checked_centroid(source, "register_pair (source)");
    const Eigen::Vector3d target_centroid = checked_centroid(target, "register_pair (target)");
    validate_options();
    // Both clouds shift by the target's centroid (docs/pipeline.md).
    const Eigen::Vector3d offset =
        target_centroid.norm() <= options.input.recentre_beyond_m ? Eigen::Vector3d::Zero() : target_centroid;
    Points3f source_points = shifted_points(source, offset);
    Points3f target_points = shifted_points(target, offset);
    const auto start = std::chrono::steady_clock::now();
    Points3f* raw[2] = {&source_points, &target_points};
    // One scale for both clouds, from the smaller scene (input.scale).
    Eigen::Vector3d stds[2];
    parallel_for(options.threads, 2, [&](std::ptrdiff_t c) { stds[c] = principal_stds(*raw[c]); });
    const double scale = scene_scale(std::min(stds[0](2), stds[1](2)), options.input.scale);
    if (scale != 1.0) {
      for (Points3f* points : raw) *points /= static_cast<float>(scale);
    }
    Frame frames[2];
    // One subset seed for both clouds: the same input gives the same subset.
    parallel_for(options.threads, 2, [&](std::ptrdiff_t c) {
      frames[c] = describe_local(*raw[c], offset, scale, stds[c]);
      ensure_levels(frames[c]);
    });
    RegistrationResult r = register_frames_impl(frames[0], frames[1], nullptr);
    r.total_ms = detail::elapsed_ms(start);
    return r;
  }

 private:
  // A user's cloud is read twice through cloud_traits (this check, then
  // shifted_points) rather than copied to double once: on a 120k-point scan
  // the copy's fresh pages cost more than the arithmetic.

  /// Throws invalid_argument on an empty cloud or a point that is not finite
  /// in float (NaN, Inf and doubles beyond float's range alike); returns the
  /// centroid in double.
  template <class Cloud>
  static Eigen::Vector3d checked_centroid(const Cloud& cloud, const std::string& what) {
    const std::size_t n = cloud_size(cloud);
    if (n < 1) throw invalid_argument(what + ": expected at least 1 points, found 0");
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d p = cloud_traits<Cloud>::point(cloud, i).template cast<double>();
      if (!p.cast<float>().allFinite()) {
        throw invalid_argument(what + ": point " + std::to_string(i) + " has a NaN or infinite coordinate");
      }
      sum += p;
    }
    return sum / static_cast<double>(n);
  }

  template <class Cloud>
  Frame describe_frame_at(const Cloud& cloud, const double* fixed_scale) const {
    const Eigen::Vector3d centroid = checked_centroid(cloud, "describe_frame");
    validate_options();
    const Eigen::Vector3d origin = centroid.norm() <= options.input.recentre_beyond_m ? Eigen::Vector3d::Zero() : centroid;
    Points3f points = shifted_points(cloud, origin);
    const Eigen::Vector3d stds = principal_stds(points);
    const double scale = fixed_scale ? *fixed_scale : scene_scale(stds(2), options.input.scale);
    if (scale != 1.0) points /= static_cast<float>(scale);
    return describe_local(points, origin, scale, stds);
  }

  /// The cloud minus `origin` (subtracted in double), in float.
  template <class Cloud>
  static Points3f shifted_points(const Cloud& cloud, const Eigen::Vector3d& origin) {
    const std::size_t n = cloud_size(cloud);
    Points3f out(3, static_cast<Eigen::Index>(n));
    for (std::size_t i = 0; i < n; ++i) {
      out.col(static_cast<Eigen::Index>(i)) =
          (cloud_traits<Cloud>::point(cloud, i).template cast<double>() - origin).template cast<float>();
    }
    return out;
  }

  /// Preprocessing of a cloud already shifted by `origin` and divided by
  /// `scale` (`stds`: the input's principal_stds); levels and normals come later.
  Frame describe_local(const Points3f& points, const Eigen::Vector3d& origin, double scale, const Eigen::Vector3d& stds) const {
    const auto start = std::chrono::steady_clock::now();
    Frame f;
    f.features = preprocess_cloud(points, options.seed, sampler, options, scale, &stds);
    f.origin = origin;
    f.seed = options.seed;
    f.level_sizes = detector.sizes;
    f.describe_ms = detail::elapsed_ms(start);
    return f;
  }

  void ensure_levels(Frame& f) const {
    if (f.levels_ready) return;
    // A scene too small is refused before the detector (register_local).
    if (!f.features.scene_too_small.empty()) {
      f.levels_ready = true;
      return;
    }
    const auto start = std::chrono::steady_clock::now();
    describe_levels(f.features, detector, descriptor, options);
    f.levels_ready = true;
    f.lazy_ms += detail::elapsed_ms(start);
  }

  /// The target's refinement normals: once per frame, however many sources.
  void ensure_normals(Frame& f) const {
    if (f.normals_ready) return;
    const auto start = std::chrono::steady_clock::now();
    CloudFeatures& c = f.features;
    const auto cap = static_cast<Eigen::Index>(options.dense.max_target_points);
    if (cap > 0 && c.dense.cols() > cap) c.refinement_subset_tree = std::make_unique<KdTree3f>(stride_subset(c.dense, cap));
    if (options.dense.normal_method == RefinementNormals::voxel_moments) {
      // Every dense point's normal; the same stride as the targets keeps theirs.
      c.refinement_normals = stride_subset(estimate_voxel_normals(c.dense, options.dense.voxel_normals, options.threads), cap);
    } else {
      c.refinement_normals = estimate_normals_at(*c.dense_tree, c.refinement_tree().points(), options.dense.normals, options.threads);
    }
    c.weak_direction = least_constrained_direction(c.refinement_normals);
    f.normals_ready = true;
    f.lazy_ms += detail::elapsed_ms(start);
  }

  void require_frame(const Frame& f, const std::string& what) const {
    if (f.empty()) throw invalid_argument(what + " is empty; make it with Pipeline::describe_frame");
    if (f.seed != options.seed || f.level_sizes != detector.sizes) {
      throw invalid_argument(what + " was described by a pipeline with another seed or other levels");
    }
    if (!(f.scale() > 0.0)) throw invalid_argument(what + " has a scale of " + std::to_string(f.scale()) + "; expected > 0");
  }

  /// A guess within 1e-3 of a rigid transform (as the KITTI readers accept,
  /// core/io), projected onto the nearest one; invalid_argument otherwise.
  static Transform rigid_guess(const Transform& T, const std::string& what) {
    if (!T.allFinite()) throw invalid_argument(what + " has a NaN or infinite entry");
    const double bottom = (T.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff();
    if (!(bottom <= 1e-9)) throw invalid_argument(what + ": expected the bottom row 0 0 0 1");
    const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
    const double off = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
    if (!(off <= 1e-3) || R.determinant() <= 0) {
      throw invalid_argument(what + ": the left 3x3 is not a rotation (max |R^T R - I| = " + std::to_string(off) + ")");
    }
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Transform rigid = Transform::Identity();
    rigid.topLeftCorner<3, 3>() = svd.matrixU() * svd.matrixV().transpose();
    rigid.topRightCorner<3, 1>() = T.topRightCorner<3, 1>();
    return rigid;
  }

  /// register_frames in the frames' local coordinates, then back: with the
  /// scale s, T = translation(o_t) * [R | s t_local] * translation(-o_s).
  RegistrationResult register_frames_impl(Frame& source, Frame& target, const Transform* guess) const {
    require_frame(source, "register_frames: the source frame");
    require_frame(target, "register_frames: the target frame");
    if (source.scale() != target.scale()) {
      throw invalid_argument("register_frames: the source frame was described at scale " + std::to_string(source.scale()) +
                             " and the target at " + std::to_string(target.scale()) +
                             "; describe both at one scale (describe_frame(cloud, scale))");
    }
    validate_options();
    const Eigen::Vector3d& o_s = source.origin;
    const Eigen::Vector3d& o_t = target.origin;
    const double scale = source.scale();
    const bool shifted = !o_s.isZero() || !o_t.isZero();
    Transform guess_local = Transform::Identity();
    if (guess) {
      guess_local = *guess;
      guess_local.block<3, 1>(0, 3) += guess->block<3, 3>(0, 0) * o_s - o_t;
      guess_local.block<3, 1>(0, 3) /= scale;
    }
    RegistrationResult r = register_local(source, target, guess ? &guess_local : nullptr);
    r.scale = scale;
    if (scale != 1.0) {
      const auto unscale = [scale](Transform& T) { T.block<3, 1>(0, 3) *= scale; };
      unscale(r.T_target_source);
      unscale(r.T_coarse);
      for (Transform& T : r.T_fine_steps) unscale(T);
      // The translation part of the tangent (v) is in scaled units: v = s v_local.
      Information6d D_inverse = Information6d::Identity();
      D_inverse.bottomRightCorner<3, 3>() /= scale;
      r.information = D_inverse * r.information * D_inverse;
    }
    if (shifted) {
      const auto shift_back = [&o_s, &o_t](Transform& T) { T.block<3, 1>(0, 3) += o_t - T.block<3, 3>(0, 0) * o_s; };
      shift_back(r.T_target_source);
      shift_back(r.T_coarse);
      for (Transform& T : r.T_fine_steps) shift_back(T);
      // The perturbation [Exp(w) | v] rotates about the target's local
      // origin; about the input origin it is (w, v + o_t x w) = A (w, v).
      Information6d A_inverse = Information6d::Identity();
      A_inverse.bottomLeftCorner<3, 3>() = -skew(o_t);
      r.information = A_inverse.transpose() * r.information * A_inverse;
    }
    return r;
  }

  static Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
    Eigen::Matrix3d S;
    S << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
    return S;
  }

  /// The prior path: the dense refinement (or, without it, the fine stage)
  /// from the guess, and the final check. Returns whether it passed.
  bool refine_from_prior(RegistrationResult& r, Frame& source, Frame& target, const Transform& guess) const {
    double fine_ms = 0.0, dense_ms = 0.0;
    r.T_coarse = guess;
    r.T_target_source = guess;
    if (options.dense.enabled) {
      ensure_normals(target);
      dense_refine_and_verify(r, source.features, target.features, dense_ms);
    } else {
      // Without the dense refinement the fine stage refines, and the
      // superpoint verifier checks (docs/pipeline.md).
      ensure_levels(source);
      ensure_levels(target);
      refine(r, source.features, target.features, fine_ms, dense_ms);
    }
    return r.ok();
  }

  /// The stages on two frames already in a frame near the origin.
  RegistrationResult register_local(Frame& source_frame, Frame& target_frame, const Transform* guess) const {
    using clock = std::chrono::steady_clock;
    const auto start = clock::now();
    CloudFeatures& src = source_frame.features;
    CloudFeatures& tgt = target_frame.features;

    RegistrationResult r;
    for (int c = 0; c < 2; ++c) {
      const CloudFeatures& cloud = c == 0 ? src : tgt;
      if (cloud.scene_too_small.empty()) continue;
      r.status = Status::degenerate;
      r.message = std::string(c == 0 ? "the source " : "the target ") + cloud.scene_too_small;
      return finish(r, start);
    }
    r.source_points = static_cast<int>(src.voxels);
    r.target_points = static_cast<int>(tgt.voxels);
    r.stage_times.push_back({"preprocess", src.preprocess_ms + tgt.preprocess_ms});
    const auto min_points = static_cast<Eigen::Index>(options.input.min_points);
    if (src.voxels < min_points || tgt.voxels < min_points) {
      r.status = Status::too_few_points;
      r.message = "after the voxel grid the source has " + std::to_string(src.voxels) + " and the target " +
                  std::to_string(tgt.voxels) + " distinct points; at least " + std::to_string(options.input.min_points) +
                  " are needed";
      return finish(r, start);
    }
    // A weak normal direction is left to the pair: the dense verifier's
    // WeakAxisCheck, or flag_unchecked_weak_normals() without it.
    for (int c = 0; c < 2; ++c) {
      const CloudDegeneracy& d = (c == 0 ? src : tgt).degeneracy;
      if (d.degenerate) {
        r.status = Status::degenerate;
        r.message = std::string(c == 0 ? "the source " : "the target ") + d.reason;
        return finish(r, start);
      }
    }
    if (guess) {
      auto t = clock::now();
      RegistrationResult trial = r;
      const bool passed = refine_from_prior(trial, source_frame, target_frame, *guess);
      const double prior_ms = detail::elapsed_ms(t);
      if (passed) {
        trial.path = RegistrationPath::prior;
        trial.stage_times.push_back({"prior_refine", prior_ms});
        flag_unchecked_weak_normals(trial, src, tgt);
        return finish(trial, start);
      }
      r.prior_message = std::string(to_string(trial.status)) + (trial.message.empty() ? "" : ": " + trial.message);
      r.stage_times.push_back({"prior_refine", prior_ms});
    }
    ensure_levels(source_frame);
    ensure_levels(target_frame);
    r.stage_times.push_back({"detector", src.detector_ms + tgt.detector_ms});
    r.stage_times.push_back({"descriptor", src.descriptor_ms + tgt.descriptor_ms});

    // Coarse stage: GMM purification (eq. 1-2), predictor (eq. 3-8), solver (eq. 9).
    auto t = clock::now();
    const LevelFeatures& sc = src.levels.front();
    const LevelFeatures& tc = tgt.levels.front();
    std::vector<bool> source_mask(static_cast<std::size_t>(sc.points.cols()), true);
    std::vector<bool> target_mask(static_cast<std::size_t>(tc.points.cols()), true);
    if (options.gmm.enabled) {
      OutlierFilter filter = detail::with_threads(outlier_filter, options.threads);
      if constexpr (detail::has_gmm_fitter<OutlierFilter>::value) filter.fitter.options.components = options.gmm.components;
      OutlierFilterResult kept = filter.filter(sc.points, tc.points);
      source_mask = std::move(kept.source_mask);
      target_mask = std::move(kept.target_mask);
    }
    if (options.gmm.mask_ground) {
      std::vector<bool> ground[2];
      parallel_for(options.threads, 2, [&](std::ptrdiff_t c) {
        ground[c] = coarse_ground(c == 0 ? src : tgt, descriptor.normals, options.gmm.ground);
      });
      const std::vector<bool>& source_ground = ground[0];
      const std::vector<bool>& target_ground = ground[1];
      r.source_ground = count(source_ground);
      r.target_ground = count(target_ground);
      for (std::size_t i = 0; i < source_mask.size(); ++i) source_mask[i] = source_mask[i] && !source_ground[i];
      for (std::size_t i = 0; i < target_mask.size(); ++i) target_mask[i] = target_mask[i] && !target_ground[i];
    }
    r.source_kept = count(source_mask);
    r.target_kept = count(target_mask);
    r.source_filtered = static_cast<int>(source_mask.size()) - r.source_kept;
    r.target_filtered = static_cast<int>(target_mask.size()) - r.target_kept;
    r.stage_times.push_back({"gmm_filter", detail::elapsed_ms(t)});

    const int coarse_k = options.coarse.k > 0 ? options.coarse.k : model_->hyper().coarse_k;
    if (r.source_kept < 3 || r.target_kept < coarse_k) {
      r.status = Status::too_few_points;
      r.message = "the outlier filter kept " + std::to_string(r.source_kept) + " source and " +
                  std::to_string(r.target_kept) + " target superpoints";
      return finish(r, start);
    }
    // The coarse stage with the model's K; when no answer passes the final
    // check, once more with retry_coarse_k candidates per superpoint.
    std::vector<int> ks{coarse_k};
    if (options.coarse.use_consistency && options.coarse.retry_k > coarse_k && r.target_kept >= options.coarse.retry_k) {
      ks.push_back(options.coarse.retry_k);
    }
    double coarse_ms = 0.0, fine_ms = 0.0, dense_ms = 0.0;
    if (options.dense.enabled) {
      // Once per target frame: every coarse answer tried refines against the same target.
      t = clock::now();
      ensure_normals(target_frame);
      dense_ms += detail::elapsed_ms(t);
    }
    RegistrationResult best;
    for (std::size_t pass = 0; pass < ks.size(); ++pass) {
      RegistrationResult attempt =
          match_and_refine(r, src, tgt, source_mask, target_mask, ks[pass], coarse_ms, fine_ms, dense_ms);
      if (pass == 0 || better(attempt, best)) best = std::move(attempt);
      if (best.ok()) break;
    }
    best.stage_times.push_back({"coarse", coarse_ms});
    best.stage_times.push_back({"fine", fine_ms});
    best.stage_times.push_back({options.dense.enabled ? "dense_refine" : "verify", dense_ms});
    flag_unchecked_weak_normals(best, src, tgt);
    return finish(best, start);
  }

  /// Without the weak-axis check (no dense refinement, or the check off), an
  /// answer for a cloud whose normals barely see a direction cannot be
  /// verified along it: it is returned as `degenerate`, with the cloud's reason.
  void flag_unchecked_weak_normals(RegistrationResult& r, const CloudFeatures& src, const CloudFeatures& tgt) const {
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

  /// Coarse stage with K candidates (eq. 3-9), then the fine and dense stages
  /// from each coarse answer in turn until one passes the final check;
  /// otherwise the best supported one is returned.
  RegistrationResult match_and_refine(const RegistrationResult& base, const CloudFeatures& src, const CloudFeatures& tgt,
                                      const std::vector<bool>& source_mask, const std::vector<bool>& target_mask,
                                      int coarse_k, double& coarse_ms, double& fine_ms, double& dense_ms) const {
    const auto t = std::chrono::steady_clock::now();
    const LevelFeatures& sc = src.levels.front();
    const LevelFeatures& tc = tgt.levels.front();
    RegistrationResult r = base;
    r.coarse_k = coarse_k;
    const CoarsePrediction coarse = detail::with_threads(predictor, options.threads)
                                        .predict(sc.ref(), tc.ref(), source_mask, target_mask,
                                                 static_cast<std::size_t>(coarse_k), model_->coarse());
    r.coarse_confidence = coarse.net.confidence.mean();
    std::vector<Transform> coarse_answers;
    if (options.coarse.use_consistency) {
      const std::vector<ConsistencyResult> found = detail::with_threads(consistency, options.threads)
                                                       .hypotheses(candidate_correspondences(coarse, tc), options.coarse.cliques);
      for (const ConsistencyResult& h : found) {
        if (h.inliers >= options.coarse.min_consistent) coarse_answers.push_back(h.T_target_source);
      }
      coarse_answers = upright_answers(coarse_answers, options.coarse.upright);
      if (coarse_answers.empty()) {
        r.status = Status::low_confidence;
        r.message = "no upright coarse answer is supported by " + std::to_string(options.coarse.min_consistent) +
                    " mutually consistent correspondences";
        coarse_ms += detail::elapsed_ms(t);
        return r;
      }
      if (options.dense.enabled) rank_by_support(coarse_answers, src.levels.back().points, tgt);
      if (coarse_answers.size() > static_cast<std::size_t>(options.coarse.hypotheses)) {
        coarse_answers.resize(static_cast<std::size_t>(options.coarse.hypotheses));
      }
    } else {
      const WeightedKabschResult solved = weighted_kabsch(coarse.source_points, coarse.fused_points,
                                                          coarse.net.confidence.cast<double>());
      if (!solved.ok()) {
        r.status = Status::degenerate;
        r.message = std::string("coarse solver: ") + to_string(solved.status);
        coarse_ms += detail::elapsed_ms(t);
        return r;
      }
      coarse_answers.push_back(solved.T_target_source);
    }
    coarse_ms += detail::elapsed_ms(t);

    RegistrationResult best;
    for (std::size_t h = 0; h < coarse_answers.size(); ++h) {
      RegistrationResult trial = r;
      trial.T_coarse = coarse_answers[h];
      trial.coarse_hypothesis = static_cast<int>(h);
      refine(trial, src, tgt, fine_ms, dense_ms);
      if (h == 0 || better(trial, best)) best = std::move(trial);
      if (best.ok()) break;
    }
    return best;
  }

  /// Algorithm 1 on each fine level from r.T_coarse, then the dense
  /// refinement; sets r's transform, confidences and status.
  void refine(RegistrationResult& r, const CloudFeatures& src, const CloudFeatures& tgt, double& fine_ms,
              double& dense_ms) const {
    using clock = std::chrono::steady_clock;
    auto t = clock::now();
    r.T_target_source = r.T_coarse;
    if (options.fine.enabled) {
      const auto& h = model_->hyper();
      const DdimScheduler scheduler(h.training_steps, noise_schedule_from_string(h.noise_schedule));
      FineStepSettings settings;
      settings.K = options.fine.k > 0 ? options.fine.k : h.fine_k;
      settings.sampling_steps = options.fine.sampling_steps > 0 ? options.fine.sampling_steps : h.sampling_steps;
      settings.eta = h.ddim_eta;
      settings.time_embedding_dim = h.time_embedding_dim;
      settings.logit_scale = static_cast<float>(h.fine_logit_scale);
      settings.state = options.fine.state;
      settings.threads = options.threads;
      std::mt19937_64 rng(options.seed);
      for (std::size_t l = 1; l < src.levels.size(); ++l) {
        settings.last_step_solve = l + 1 == src.levels.size() ? options.fine.final_solve : RobustKabschOptions{};
        const KdTree3f target_tree(tgt.levels[l].points);
        const FineLevelResult level = refiner.refine_level(src.levels[l].ref(), tgt.levels[l].ref(), target_tree,
                                                           r.T_target_source, model_->fine(), scheduler, settings, rng);
        r.T_fine_steps.insert(r.T_fine_steps.end(), level.step_transforms.begin(), level.step_transforms.end());
        r.T_target_source = level.T_target_source;
        r.fine_confidence = level.mean_confidence;
        if (level.degenerate) {
          r.status = Status::degenerate;
          r.message = level.message;
          fine_ms += detail::elapsed_ms(t);
          return;
        }
      }
    }
    fine_ms += detail::elapsed_ms(t);
    dense_refine_and_verify(r, src, tgt, dense_ms);
  }

  /// The weakest normal directions of the clouds with weak normals, in the
  /// target frame of T_target_source (usually none).
  static std::vector<WeakDirection> weak_normal_directions(const CloudFeatures& src, const CloudFeatures& tgt,
                                                           const Transform& T_target_source) {
    std::vector<WeakDirection> directions;
    if (src.degeneracy.weak_normals) {
      directions.push_back({T_target_source.topLeftCorner<3, 3>() * src.degeneracy.weakest_direction,
                            "the source " + src.degeneracy.reason});
    }
    if (tgt.degeneracy.weak_normals) directions.push_back({tgt.degeneracy.weakest_direction, "the target " + tgt.degeneracy.reason});
    return directions;
  }

  /// The final check's options in the coordinates of a scene at scale s. Its
  /// gates scale with the scene, except two that stay in metres: the size
  /// that tells a room from a street, and the weak-direction gate, which must
  /// bridge the sensor's ring spacing (a sparse VLP-16's right indoor answers
  /// failed it at 0.3 s m: docs/indoor.md). A scene the scale rule shrank
  /// (s < 1) is a room whatever the extent of its voxelized points, which
  /// weigh far walls seen through doors as much as the near ones (docs/indoor.md).
  /// Its symmetric alternatives keep to the coarse stage's upright prior.
  DenseVerifierOptions scaled_check(double scale) const {
    DenseVerifierOptions check = options.dense.check;
    check.symmetry.shifts_below_std_m =
        scale < 1.0 ? std::numeric_limits<double>::infinity() : check.symmetry.shifts_below_std_m / scale;
    check.support_gate_m /= scale;
    check.symmetry.threads = options.threads;
    check.symmetry.max_tilt_deg = options.coarse.upright.max_tilt_deg;
    check.symmetry.metres_per_unit = scale;
    check.weak_axis.threads = options.threads;
    check.weak_axis.metres_per_unit = scale;
    return check;
  }

  /// The dense refinement from r.T_target_source and the final check (or,
  /// without the dense refinement, the superpoint verifier); sets r's
  /// transform, support ratios, information and status. The tail of
  /// refine(), and the whole of the prior path.
  void dense_refine_and_verify(RegistrationResult& r, const CloudFeatures& src, const CloudFeatures& tgt,
                               double& dense_ms) const {
    using clock = std::chrono::steady_clock;
    const auto t = clock::now();
    if (!options.dense.enabled) {
      // Without the dense refinement the fine superpoints are checked instead.
      const double confidence = options.fine.enabled ? r.fine_confidence : r.coarse_confidence;
      // Thresholds the caller left negative come from the model's calibration.
      SuperpointVerifierOptions thresholds = options.superpoint_check;
      const auto& h = model_->hyper();
      const auto calibrate = [](double& set, double calibrated) { if (set < 0.0) set = calibrated; };
      calibrate(thresholds.min_fine_confidence, h.verify_min_fine_confidence);
      calibrate(thresholds.min_inlier_ratio, h.verify_min_inlier_ratio);
      calibrate(thresholds.min_structure_ratio, h.verify_min_structure_ratio);
      calibrate(thresholds.min_weak_direction, h.verify_min_weak_direction);
      const SuperpointCheck check = SuperpointVerifier{thresholds}.check(
          src.levels.back().points, r.T_target_source, *tgt.dense_tree, tgt.levels.back().points, confidence);
      r.inlier_ratio = check.inlier_ratio;
      r.structure_ratio = check.structure_ratio;
      r.weak_direction_support = check.weak_direction;
      r.status = check.ok ? Status::ok : Status::low_confidence;
      r.message = check.message;
      dense_ms += detail::elapsed_ms(t);
      return;
    }
    // Dense refinement on the preprocessed clouds (default preset only), then its verifier.
    const DenseVerifier verifier{scaled_check(tgt.scale)};
    const DenseRefiner refiner = detail::with_threads(dense_refiner, options.threads);
    const auto verify = [&](const PointToPlaneIcpResult& refined) {
      return verifier.check(refined, *src.dense_tree, tgt.refinement_tree(), tgt.refinement_normals, tgt.weak_direction,
                            weak_normal_directions(src, tgt, refined.T_target_source));
    };
    int iterations = 0;
    const auto refine_from = [&](const Transform& T_start) {
      PointToPlaneIcpResult refined = refiner.refine(src.dense, tgt.refinement_tree(), tgt.refinement_normals, T_start);
      iterations += refined.iterations;
      for (int round = 0; round < options.dense.unconverged_rounds && !refined.converged; ++round) {
        refined = refiner.refine(src.dense, tgt.refinement_tree(), tgt.refinement_normals, refined.T_target_source);
        iterations += refined.iterations;
      }
      return refined;
    };
    PointToPlaneIcpResult icp = refine_from(r.T_target_source);
    DenseCheck check = verify(icp);
    // A better supported pose next to the answer: the refinement stopped in a
    // local minimum; it starts again from there (docs/result.md).
    for (int restart = 0; restart < options.dense.local_minimum_restarts && check.T_better_nearby; ++restart) {
      icp = refine_from(*check.T_better_nearby);
      check = verify(icp);
    }
    dense_ms += detail::elapsed_ms(t);
    r.T_target_source = icp.T_target_source;
    r.dense_iterations = iterations;
    r.dense_converged = icp.converged;
    r.information = icp.information;
    r.inlier_ratio = icp.inlier_ratio;
    r.structure_ratio = icp.structure_ratio;
    r.target_structure_share = icp.target_structure_share;
    r.weak_direction_support = check.weak_direction_support;
    r.symmetry_margin = check.symmetry_margin;
    r.mirror_gain = check.mirror_gain;
    r.message = check.message;
    switch (check.verdict) {
      case DenseVerdict::ok: r.status = Status::ok; break;
      case DenseVerdict::unconstrained: r.status = Status::degenerate; break;
      case DenseVerdict::low_support: r.status = Status::low_confidence; break;
      case DenseVerdict::ambiguous: r.status = Status::ambiguous; break;
      case DenseVerdict::mirrored: r.status = Status::low_confidence; break;
    }
  }

  /// Orders coarse answers by the product of answer_support()'s two
  /// fractions for the fine superpoints, highest first, then by structure
  /// support; stable, so ties keep the clique order.
  void rank_by_support(std::vector<Transform>& answers, const Points3f& source_superpoints,
                       const CloudFeatures& tgt) const {
    // The superpoints in FPS order jump across the scene; in 1 m cells their
    // searches walk the tree in turn. The supports are counts, the same in any order.
    const Points3f walked = source_superpoints(Eigen::all, detail::spatial_order(source_superpoints, 1.0f));
    std::vector<std::pair<double, double>> key(answers.size());
    parallel_for(options.threads, static_cast<std::ptrdiff_t>(answers.size()), [&](std::ptrdiff_t h) {
      const AnswerSupport s = answer_support(walked, answers[static_cast<std::size_t>(h)], tgt.refinement_tree(),
                                             tgt.refinement_normals, tgt.weak_direction, options.coarse.support_gate_m);
      key[static_cast<std::size_t>(h)] = {s.structure * s.weak_direction, s.structure};
    });
    std::vector<std::size_t> order(answers.size());
    std::iota(order.begin(), order.end(), std::size_t{0});
    std::stable_sort(order.begin(), order.end(), [&key](std::size_t a, std::size_t b) { return key[a] > key[b]; });
    std::vector<Transform> ranked;
    ranked.reserve(answers.size());
    for (std::size_t h : order) ranked.push_back(answers[h]);
    answers = std::move(ranked);
  }

  /// Whether `candidate` replaces `incumbent`: an ok answer always does; of
  /// two failed ones, the one with more support off the ground.
  static bool better(const RegistrationResult& candidate, const RegistrationResult& incumbent) {
    return candidate.ok() || (!incumbent.ok() && candidate.structure_ratio > incumbent.structure_ratio);
  }

  static int count(const std::vector<bool>& mask) {
    return static_cast<int>(std::count(mask.begin(), mask.end(), true));
  }
  static RegistrationResult& finish(RegistrationResult& r, std::chrono::steady_clock::time_point start) {
    r.total_ms = detail::elapsed_ms(start);
    return r;
  }

  /// Every coarse candidate (not only the fused point) with score w_ik * c_i,
  /// so the consistency gate can pick the right one of the K.
  static ScoredCorrespondences candidate_correspondences(const CoarsePrediction& p, const LevelFeatures& target) {
    const Eigen::Index n = p.candidates.size(), K = p.candidates.k();
    ScoredCorrespondences c;
    c.source.resize(3, n * K);
    c.target.resize(3, n * K);
    c.score.resize(n * K);
    for (Eigen::Index i = 0; i < n; ++i) {
      for (Eigen::Index k = 0; k < K; ++k) {
        c.source.col(i * K + k) = p.source_points.col(i);
        c.target.col(i * K + k) = target.points.col(p.candidates.target_indices(k, i));
        c.score(i * K + k) = p.net.weights(k, i) * p.net.confidence(i);
      }
    }
    return c;
  }

  void validate_options() const {
    if (options.threads < 1) throw invalid_argument("Pipeline: threads must be >= 1, got " + std::to_string(options.threads));
    if (options.descriptor_radii.empty()) throw invalid_argument("Pipeline: descriptor_radii is empty");
    if (options.detector_sigma_power) {
      if (!detail::has_detector_sigma_power<Descriptor>::value) {
        throw invalid_argument(std::string("Pipeline: detector_sigma_power weights a learned detector; the '") +
                               Descriptor::type_name + "' descriptor has none");
      }
      LearnedDescriptor::require_valid_sigma_power(*options.detector_sigma_power, "Pipeline: detector_sigma_power");
    }
    for (float radius : options.descriptor_radii) {
      if (!(radius > 0.0f)) throw invalid_argument("Pipeline: descriptor radii must be > 0");
    }
    if (options.coarse.k < 0 || options.fine.k < 0 || options.fine.sampling_steps < 0) {
      throw invalid_argument("Pipeline: K and S must be >= 0 (0 = the model's)");
    }
    if (options.fine.final_solve.iterations < 0 || !(options.fine.final_solve.scale > 0.0) ||
        !std::isfinite(options.fine.final_solve.scale)) {
      throw invalid_argument("Pipeline: fine.final_solve needs iterations >= 0 and a finite scale > 0");
    }
    if (options.gmm.components < 1) throw invalid_argument("Pipeline: J must be >= 1");
    if (options.coarse.cliques < 1) throw invalid_argument("Pipeline: coarse.cliques must be >= 1");
    if (options.coarse.hypotheses < 1) throw invalid_argument("Pipeline: coarse.hypotheses must be >= 1");
    if (!(options.coarse.support_gate_m > 0.0)) throw invalid_argument("Pipeline: coarse.support_gate_m must be > 0");
    if (options.coarse.retry_k < 0) throw invalid_argument("Pipeline: coarse.retry_k must be >= 0");
    require_valid(options.coarse.upright, "Pipeline: coarse.upright");
    DenseVerifier{options.dense.check}.validate();
    require_valid_neighbourhood(options.dense.normals.neighbourhood, "Pipeline: dense.normals");
    if (options.dense.normal_method == RefinementNormals::voxel_moments) {
      require_valid(options.dense.voxel_normals, "Pipeline: dense.voxel_normals");
    }
    if (!(options.input.recentre_beyond_m >= 0.0)) throw invalid_argument("Pipeline: input.recentre_beyond_m must be >= 0");
    if (options.dense.local_minimum_restarts < 0) throw invalid_argument("Pipeline: dense.local_minimum_restarts must be >= 0");
    if (options.dense.unconverged_rounds < 0) throw invalid_argument("Pipeline: dense.unconverged_rounds must be >= 0");
    if (!(options.input.min_scene_std_m >= 0.0)) throw invalid_argument("Pipeline: input.min_scene_std_m must be >= 0");
    const SceneScaleOptions& sc = options.input.scale;
    if (!(sc.fixed > 0.0 && std::isfinite(sc.fixed))) throw invalid_argument("Pipeline: input.scale.fixed must be finite and > 0");
    if (!(sc.min_scale > 0.0 && sc.min_scale <= 1.0)) throw invalid_argument("Pipeline: input.scale.min_scale must be in (0, 1]");
    if (!(sc.reference_std_m > 0.0 && std::isfinite(sc.reference_std_m))) {
      throw invalid_argument("Pipeline: input.scale.reference_std_m must be finite and > 0");
    }
    validate_levels();
  }

  /// The levels the detector samples, against the stages that consume them,
  /// so that no stage fails on them half way through a pair.
  void validate_levels() const {
    const std::vector<std::size_t>& sizes = detector.sizes;
    if (sizes.size() < 2) throw invalid_argument("Pipeline: levels: need a coarse and at least one fine level");
    std::size_t dense = 0;
    if constexpr (detail::has_point_count<Sampler>::value) dense = sampler.point_count;
    const auto& h = model_->hyper();
    const std::size_t coarse_k = static_cast<std::size_t>(options.coarse.k > 0 ? options.coarse.k : h.coarse_k);
    const std::size_t fine_k = static_cast<std::size_t>(options.fine.k > 0 ? options.fine.k : h.fine_k);
    const std::size_t gmm = options.gmm.enabled ? static_cast<std::size_t>(options.gmm.components) : 0;
    for (std::size_t l = 0; l < sizes.size(); ++l) {
      const std::string which = "Pipeline: levels: level " + std::to_string(l) + " (" +
                                (l == 0 ? std::string("coarse") : std::string("fine")) + ") has " +
                                std::to_string(sizes[l]) + " superpoints";
      if (dense > 0 && sizes[l] > dense) {
        throw invalid_argument(which + ", more than the " + std::to_string(dense) +
                               " points of the preprocessed cloud they are sampled from");
      }
      const std::size_t k = l == 0 ? coarse_k : fine_k;
      if (sizes[l] < k) {
        throw invalid_argument(which + ", fewer than the " + std::to_string(k) + " candidates (K) each one needs");
      }
      if (l == 0 && sizes[l] < gmm) {
        throw invalid_argument(which + ", fewer than the " + std::to_string(gmm) +
                               " GMM components (J) fitted to them");
      }
    }
  }


  std::shared_ptr<const Model> model_;
};

}  // namespace eadreg
