#pragma once
// Checks of PipelineOptions before any input is read, so that no stage
// fails half way through a pair: every unusable setting throws
// invalid_argument naming the option. Per-option ranges come from the
// option table (pipeline/option_table.hpp); the checks here are those a
// range cannot state.
#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/features/normals.hpp"
#include "eadreg/features/voxel_normals.hpp"
#include "eadreg/pipeline/option_table.hpp"
#include "eadreg/pipeline/options.hpp"
#include "eadreg/solver/dense_verifier.hpp"

namespace eadreg {
namespace detail {

/// The range of every option of the table (pipeline/option_table.hpp).
inline void check_option_ranges(const PipelineOptions& options) {
  for (const OptionSpec& spec : pipeline_option_table()) {
    const OptionValue value = spec.get(options);
    if (!accepts(spec, value)) {
      throw invalid_argument("Pipeline: " + spec.name + " must be " + expected_text(spec) + ", found " + value_text(value));
    }
  }
}

/// What the ranges cannot say: `descriptor_name` is the descriptor policy's
/// type_name; `weights_detector` whether it has a sigma-weighted detector.
inline void check_descriptor_options(const PipelineOptions& options, const char* descriptor_name, bool weights_detector) {
  if (options.detector_sigma_power && !weights_detector) {
    throw invalid_argument(std::string("Pipeline: detector_sigma_power weights a learned detector; the '") +
                           descriptor_name + "' descriptor has none");
  }
}

/// The dense refinement's structured settings and its final check's.
inline void check_dense_options(const DenseStageOptions& dense) {
  DenseVerifier{dense.check}.validate();
  require_valid_neighbourhood(dense.normals.neighbourhood, "Pipeline: dense.normals");
  if (dense.normal_method == RefinementNormals::voxel_moments) {
    require_valid(dense.voxel_normals, "Pipeline: dense.voxel_normals");
  }
}

/// The scene scale's settings that are not in the table (open bounds).
inline void check_scene_scale(const SceneScaleOptions& sc) {
  if (!(sc.fixed > 0.0 && std::isfinite(sc.fixed))) throw invalid_argument("Pipeline: input.scale.fixed must be finite and > 0");
  if (!(sc.min_scale > 0.0 && sc.min_scale <= 1.0)) throw invalid_argument("Pipeline: input.scale.min_scale must be in (0, 1]");
  if (!(sc.reference_std_m > 0.0 && std::isfinite(sc.reference_std_m))) {
    throw invalid_argument("Pipeline: input.scale.reference_std_m must be finite and > 0");
  }
}

}  // namespace detail

/// What the superpoint levels must hold for the stages that consume them:
/// the points they are sampled from (0: unknown), the candidates K of the
/// coarse level and of the fine ones, and the GMM's J (0: no GMM).
struct LevelDemand {
  std::size_t dense_points = 0;
  std::size_t coarse_k = 0;
  std::size_t fine_k = 0;
  std::size_t gmm_components = 0;
};

/// Throws invalid_argument for unusable PipelineOptions (the descriptor
/// arguments as detail::check_descriptor_options takes them).
inline void validate_pipeline_options(const PipelineOptions& options, const char* descriptor_name, bool weights_detector) {
  detail::check_option_ranges(options);
  detail::check_descriptor_options(options, descriptor_name, weights_detector);
  detail::check_dense_options(options.dense);
  detail::check_scene_scale(options.input.scale);
}

/// Throws invalid_argument when the levels the detector samples (`sizes`,
/// coarse first) cannot feed the stages.
inline void validate_levels(const std::vector<std::size_t>& sizes, const LevelDemand& demand) {
  if (sizes.size() < 2) throw invalid_argument("Pipeline: levels: need a coarse and at least one fine level");
  for (std::size_t l = 0; l < sizes.size(); ++l) {
    const std::string which = "Pipeline: levels: level " + std::to_string(l) + " (" +
                              (l == 0 ? std::string("coarse") : std::string("fine")) + ") has " +
                              std::to_string(sizes[l]) + " superpoints";
    if (demand.dense_points > 0 && sizes[l] > demand.dense_points) {
      throw invalid_argument(which + ", more than the " + std::to_string(demand.dense_points) +
                             " points of the preprocessed cloud they are sampled from");
    }
    const std::size_t k = l == 0 ? demand.coarse_k : demand.fine_k;
    if (sizes[l] < k) {
      throw invalid_argument(which + ", fewer than the " + std::to_string(k) + " candidates (K) each one needs");
    }
    if (l == 0 && sizes[l] < demand.gmm_components) {
      throw invalid_argument(which + ", fewer than the " + std::to_string(demand.gmm_components) +
                             " GMM components (J) fitted to them");
    }
  }
}

}  // namespace eadreg
