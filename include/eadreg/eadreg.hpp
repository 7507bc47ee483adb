#pragma once
// eadreg umbrella header and the one-call entry point.
//
//   auto model = eadreg::Model::load("share/eadreg/eadreg.eadw");
//   eadreg::RegistrationResult r = eadreg::align(source_cloud, target_cloud, {model});
//   if (r.ok()) use(r.T_target_source);   // maps source points into the target frame
//
// Clouds may be any type with cloud_traits (std::vector of structs with
// x/y/z, Eigen 3xN or Nx3 matrices, ...). For a model compiled into the
// binary, include <eadreg/embedded_model.hpp> and pass eadreg::embedded_model().
#include <memory>
#include <utility>

#include "eadreg/core/error.hpp"
#include "eadreg/core/metrics.hpp"
#include "eadreg/core/point_traits.hpp"
#include "eadreg/core/transform.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/pipeline/model.hpp"
#include "eadreg/pipeline/pipeline.hpp"
#include "eadreg/pipeline/presets.hpp"
#include "eadreg/pipeline/result.hpp"

namespace eadreg {

struct AlignOptions {
  std::shared_ptr<const Model> model;          ///< required: Model::load(path) or embedded_model()
  PipelineOptions pipeline = presets::kitti();
};

/// Registers `source` to `target` with the default pipeline composition.
template <class SourceCloud, class TargetCloud>
RegistrationResult align(const SourceCloud& source, const TargetCloud& target, const AlignOptions& options) {
  if (!options.model) throw invalid_argument("align: AlignOptions::model is empty; load one with Model::load(path)");
  const Pipeline<> pipeline(options.model, options.pipeline);
  return pipeline.register_pair(source, target);
}

}  // namespace eadreg
