#pragma once
// A scan described once for registration: what the pipeline
// computes from one cloud alone, so that a SLAM frontend registering scan k
// to k-1 and then k+1 to k describes each scan once. Made by
// Pipeline::describe_frame; registered by Pipeline::register_frames
// (docs/odometry.md).
//
// What is computed when:
//   at describe_frame: the preprocessed cloud (voxel grid + subset), its
//     kd-tree and the degeneracy tests: everything the prior path needs of
//     a source;
//   lazily, on the first register_frames that needs it (or complete_frame):
//     the superpoint levels and their descriptors (only the global path
//     needs them: FPFH is most of a pair's time), and the refinement normals
//     and weak direction of a target (pooled 1 m voxel moments, once per frame
//     however many sources are registered to it).
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/correspondence/features.hpp"
#include "eadreg/features/degeneracy.hpp"
#include "eadreg/search/kdtree.hpp"

namespace eadreg {

/// Superpoints of one level with their descriptors and uncertainties.
struct LevelFeatures {
  Points3f points;
  Descriptors descriptors;
  Eigen::VectorXf uncertainties;
  SuperpointsRef ref() const { return {points, descriptors, uncertainties}; }
};

/// Everything computed from one cloud alone.
struct CloudFeatures {
  Points3f dense;                       ///< preprocessed cloud, in the input's units divided by `scale`
  double scale = 1.0;                   ///< the scale s it was described at (PipelineOptions::input.scale)
  Eigen::Index voxels = 0;
  std::vector<LevelFeatures> levels;    ///< coarse first
  /// Normals at levels.front()'s superpoints for the ground mask (the
  /// descriptor policy's NormalOptions); empty when the mask is off.
  Points3f coarse_normals;
  std::unique_ptr<KdTree3f> dense_tree;
  /// The target points of the dense refinement and its checks when they are
  /// a subset of `dense` (DenseStageOptions::max_target_points); null when
  /// they are all of it. Set by the pipeline, as the two fields below.
  std::unique_ptr<KdTree3f> refinement_subset_tree;
  Points3f refinement_normals;          ///< one per refinement target point (refinement_tree())
  Eigen::Vector2d weak_direction{1.0, 0.0};  ///< least_constrained_direction() of refinement_normals
  const KdTree3f& refinement_tree() const { return refinement_subset_tree ? *refinement_subset_tree : *dense_tree; }
  CloudDegeneracy degeneracy;           ///< when degenerate, no levels are computed
  std::string scene_too_small;          ///< why the cloud spans too small a scene (PipelineOptions::input.min_scene_std_m); empty if it does not
  double preprocess_ms = 0, detector_ms = 0, descriptor_ms = 0;
};

/// One described scan. Cheap to move, not copyable (it owns a kd-tree).
/// Registering may complete its lazy parts, so register_frames takes frames
/// by reference: one frame must not be in two registrations at once unless
/// Pipeline::complete_frame was called on it first.
struct Frame {
  CloudFeatures features;  ///< in the frame's local coordinates (input minus `origin`)
  /// The input-frame point that is the local origin: the cloud's centroid
  /// when it is farther than PipelineOptions::input.recentre_beyond_m from the
  /// origin (UTM coordinates), else zero (sensor-frame scans are not shifted).
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  bool levels_ready = false;   ///< superpoints and descriptors computed (or not needed: too few points, degenerate, scene too small)
  bool normals_ready = false;  ///< refinement_normals and weak_direction computed
  /// What it was described with; register_frames rejects a frame described
  /// by a pipeline with another seed or other levels.
  std::uint64_t seed = 0;
  std::vector<std::size_t> level_sizes;
  /// Wall time of describe_frame, and of the lazy parts when they were computed (ms).
  double describe_ms = 0.0, lazy_ms = 0.0;

  bool empty() const { return !features.dense_tree; }
  /// The scale s it was described at (CloudFeatures::scale).
  double scale() const { return features.scale; }
  /// Distinct points after the voxel grid.
  Eigen::Index points() const { return features.voxels; }
};

/// Throws invalid_argument naming `what` unless `f` was described by a
/// pipeline with this seed and these level sizes, at a scale above 0.
inline void require_described(const Frame& f, const std::string& what, std::uint64_t seed,
                              const std::vector<std::size_t>& level_sizes) {
  if (f.empty()) throw invalid_argument(what + " is empty; make it with Pipeline::describe_frame");
  if (f.seed != seed || f.level_sizes != level_sizes) {
    throw invalid_argument(what + " was described by a pipeline with another seed or other levels");
  }
  if (!(f.scale() > 0.0)) throw invalid_argument(what + " has a scale of " + std::to_string(f.scale()) + "; expected > 0");
}

}  // namespace eadreg
