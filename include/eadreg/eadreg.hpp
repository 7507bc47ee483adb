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
#include <string>
#include <utility>
#include <variant>

#include "eadreg/core/error.hpp"
#include "eadreg/core/memory.hpp"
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

/// The pipeline with the learned backbone (features/learned_backbone.hpp) instead of FPFH.
using LearnedPipeline = Pipeline<SuperpointDetector<UniformWeights>, LearnedDescriptor>;

/// The default composition for a model: FPFH or the learned backbone, as
/// the model's `descriptor_type` says ("fpfh" or "learned").
class ModelPipeline {
 public:
  explicit ModelPipeline(std::shared_ptr<const Model> model, PipelineOptions options = presets::kitti())
      : pipeline_(make(std::move(model), std::move(options))) {}

  bool learned() const { return pipeline_.index() == 1; }
  /// Throws invalid_argument for unusable options (Pipeline::check_options).
  void check_options() const {
    std::visit([](const auto& p) { p.check_options(); }, pipeline_);
  }
  template <class SourceCloud, class TargetCloud>
  RegistrationResult register_pair(const SourceCloud& source, const TargetCloud& target) const {
    return std::visit([&](const auto& p) { return p.register_pair(source, target); }, pipeline_);
  }
  template <class Cloud>
  Frame describe_frame(const Cloud& cloud) const {
    return std::visit([&](const auto& p) { return p.describe_frame(cloud); }, pipeline_);
  }
  template <class Cloud>
  Frame describe_frame(const Cloud& cloud, double scale) const {
    return std::visit([&](const auto& p) { return p.describe_frame(cloud, scale); }, pipeline_);
  }
  void complete_frame(Frame& frame) const {
    std::visit([&](const auto& p) { p.complete_frame(frame); }, pipeline_);
  }
  RegistrationResult register_frames(Frame& source, Frame& target) const {
    return std::visit([&](const auto& p) { return p.register_frames(source, target); }, pipeline_);
  }
  RegistrationResult register_frames(Frame& source, Frame& target, const Transform& T_target_source_guess) const {
    return std::visit([&](const auto& p) { return p.register_frames(source, target, T_target_source_guess); }, pipeline_);
  }
  CloudFeatures describe(const Points3f& raw, std::uint64_t seed) const {
    return std::visit([&](const auto& p) { return p.describe(raw, seed); }, pipeline_);
  }
  /// The sampler and detector both compositions share.
  const Preprocessor& sampler() const {
    return std::visit([](const auto& p) -> const Preprocessor& { return p.sampler; }, pipeline_);
  }
  const SuperpointDetector<UniformWeights>& detector() const {
    return std::visit([](const auto& p) -> const SuperpointDetector<UniformWeights>& { return p.detector; }, pipeline_);
  }
  const Model& model() const {
    return std::visit([](const auto& p) -> const Model& { return p.model(); }, pipeline_);
  }

 private:
  using Variant = std::variant<Pipeline<>, LearnedPipeline>;
  static Variant make(std::shared_ptr<const Model> model, PipelineOptions options) {
    if (!model) throw invalid_argument("ModelPipeline: no model given");
    const std::string& type = model->hyper().descriptor_type;
    if (type == LearnedDescriptor::type_name) return Variant(std::in_place_index<1>, std::move(model), std::move(options));
    if (type == FpfhDescriptor::type_name) return Variant(std::in_place_index<0>, std::move(model), std::move(options));
    throw invalid_argument("ModelPipeline: the model's descriptor_type '" + type + "' is neither 'fpfh' nor 'learned'");
  }
  Variant pipeline_;
};

/// Registers `source` to `target` with the default pipeline composition for
/// the model's descriptor (FPFH or the learned backbone).
template <class SourceCloud, class TargetCloud>
RegistrationResult align(const SourceCloud& source, const TargetCloud& target, const AlignOptions& options) {
  if (!options.model) throw invalid_argument("align: AlignOptions::model is empty; load one with Model::load(path)");
  const ModelPipeline pipeline(options.model, options.pipeline);
  return pipeline.register_pair(source, target);
}

}  // namespace eadreg
