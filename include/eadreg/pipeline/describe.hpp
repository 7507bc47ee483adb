#pragma once
// What the pipeline computes from one cloud alone (pipeline/frame.hpp): the
// scene scale and size check, preprocessing, superpoints and descriptors,
// and a target's refinement normals. `eadreg dump` exports describe_cloud.
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "eadreg/core/types.hpp"
#include "eadreg/features/degeneracy.hpp"
#include "eadreg/features/ground.hpp"
#include "eadreg/features/learned_backbone.hpp"
#include "eadreg/features/normals.hpp"
#include "eadreg/features/voxel_normals.hpp"
#include "eadreg/pipeline/frame.hpp"
#include "eadreg/pipeline/options.hpp"
#include "eadreg/pipeline/policy_traits.hpp"
#include "eadreg/pipeline/preprocess.hpp"
#include "eadreg/pipeline/stage_timer.hpp"
#include "eadreg/sampling/stride_subset.hpp"
#include "eadreg/sampling/superpoints.hpp"
#include "eadreg/search/kdtree.hpp"
#include "eadreg/solver/support.hpp"

namespace eadreg {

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
  std::vector<SuperpointLevel> levels;
  {
    const StageTimer timer(f.detector_ms);
    levels = detector(f.dense);
  }
  const StageTimer timer(f.descriptor_ms);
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
    const StageTimer timer(f.detector_ms);
    const std::size_t cap = descriptor.normals.neighbourhood.max_neighbours;
    f.coarse_normals = cap > 0 && cap <= static_cast<std::size_t>(coarse_knn.rows())
                           ? normals_from_knn(f.dense, f.levels.front().points, coarse_knn, coarse_knn_squared_distances,
                                              descriptor.normals)
                           : estimate_normals_at(*f.dense_tree, f.levels.front().points, descriptor.normals);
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

/// The target points of the dense refinement and their normals
/// (DenseStageOptions::max_target_points, normal_method), and the weak
/// direction of those normals: once per target frame, however many sources.
inline void describe_refinement_targets(CloudFeatures& c, const DenseStageOptions& dense, int threads) {
  const auto cap = static_cast<Eigen::Index>(dense.max_target_points);
  if (cap > 0 && c.dense.cols() > cap) c.refinement_subset_tree = std::make_unique<KdTree3f>(stride_subset(c.dense, cap));
  if (dense.normal_method == RefinementNormals::voxel_moments) {
    // Every dense point's normal; the same stride as the targets keeps theirs.
    c.refinement_normals = stride_subset(estimate_voxel_normals(c.dense, dense.voxel_normals, threads), cap);
  } else {
    c.refinement_normals = estimate_normals_at(*c.dense_tree, c.refinement_tree().points(), dense.normals, threads);
  }
  c.weak_direction = least_constrained_direction(c.refinement_normals);
}

}  // namespace eadreg
