#pragma once
// Named pipeline settings. `kitti()` is the default: the paper's pipeline plus
// two stages the paper lacks, kept because they measurably help
// (docs/ablations.md). `paper()` is faithful to the paper.
#include "eadreg/pipeline/pipeline.hpp"

namespace eadreg::presets {

/// Default for outdoor LiDAR pairs (KITTI-like): consistency gate before the
/// coarse solver and point-to-plane refinement after the fine stage.
inline PipelineOptions kitti() { return PipelineOptions{}; }

/// The paper's pipeline only: coarse predictor + weighted SVD, DDIM fine stage.
inline PipelineOptions paper() {
  PipelineOptions o;
  o.use_consistency = false;
  o.dense_refinement = false;
  return o;
}

}  // namespace eadreg::presets
