#pragma once
// Named pipeline settings. `kitti()` is the default: the paper's pipeline plus
// three stages the paper lacks, kept because they measurably help
// (docs/ablations.md). `paper()` is faithful to the paper.
#include "eadreg/pipeline/pipeline.hpp"

namespace eadreg::presets {

/// Default for outdoor LiDAR pairs (KITTI-like): ground superpoints kept out
/// of coarse matching, a consistency gate before the coarse solver and
/// point-to-plane refinement after the fine stage.
/// Coarse matching runs on 1024 superpoints (256 leave too few true matches
/// among FPFH candidates, docs/ablations.md), then one fine level of 1024
/// with three DDIM steps: the refinement reaches the same accuracy from
/// them as from the model's six (docs/pipeline.md), ~3 ms sooner.
inline PipelineOptions kitti() {
  PipelineOptions o;
  o.levels = {1024, 1024};
  o.descriptor_radii = {2.0f};
  o.fine.sampling_steps = 3;
  return o;
}

/// `kitti()` for frame-to-frame registration (a SLAM frontend, Odometry<>):
/// the refinement ignores target voxels whose neighbourhood is a line (one
/// scan ring), whose tilted normals pitch every step the same way. Measured
/// over 200-frame simulated sequences it cut the drift of every sensor's
/// rotation, and on 10-frame pairs it cost accuracy (docs/pipeline.md).
inline PipelineOptions odometry() {
  PipelineOptions o = kitti();
  o.dense.voxel_normals.min_spread_ratio = 0.2f;
  return o;
}

/// The paper's pipeline only: coarse predictor + weighted SVD, DDIM fine
/// stage, at the levels the model was trained with; the final check is the
/// superpoint verifier (solver/superpoint_verifier.hpp), since there is no
/// dense refinement.
inline PipelineOptions paper() {
  PipelineOptions o;
  o.descriptor_radii = {2.0f};
  o.coarse.use_consistency = false;
  o.dense.enabled = false;
  o.gmm.mask_ground = false;
  return o;
}

}  // namespace eadreg::presets
