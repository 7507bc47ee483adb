#pragma once
// The fine stage (eq. 10-15): Algorithm 1 on each fine level, from the
// coarse answer, as a function of values.
#include <random>
#include <string>
#include <vector>

#include "eadreg/core/types.hpp"
#include "eadreg/diffusion/autoregressive_refiner.hpp"
#include "eadreg/diffusion/ddim.hpp"
#include "eadreg/pipeline/frame.hpp"
#include "eadreg/pipeline/model.hpp"
#include "eadreg/pipeline/options.hpp"
#include "eadreg/search/kdtree.hpp"

namespace eadreg {

/// The fine stage's answer.
struct FineAnswer {
  Transform T_target_source = Transform::Identity();
  std::vector<Transform> steps;  ///< accumulated transform after each DDIM step (eq. 15), every level
  double confidence = 0.0;       ///< mean confidence of the last step run
  bool degenerate = false;       ///< a step's solver failed; the stage stopped there
  std::string message;
};

/// The fine steps' settings: the options' K and S, else the model's.
inline FineStepSettings fine_step_settings(const ModelHyperParameters& h, const PipelineOptions& options) {
  FineStepSettings settings;
  settings.K = options.fine.k > 0 ? options.fine.k : h.fine_k;
  settings.sampling_steps = options.fine.sampling_steps > 0 ? options.fine.sampling_steps : h.sampling_steps;
  settings.eta = h.ddim_eta;
  settings.time_embedding_dim = h.time_embedding_dim;
  settings.logit_scale = static_cast<float>(h.fine_logit_scale);
  settings.state = options.fine.state;
  settings.threads = options.threads;
  return settings;
}

/// Algorithm 1 on each fine level in turn from `T_coarse`; the last level's
/// last solve is FineStageOptions::final_solve.
template <class Refiner>
FineAnswer fine_answer(const Refiner& refiner, const CloudFeatures& src, const CloudFeatures& tgt,
                       const Transform& T_coarse, const Model& model, const PipelineOptions& options) {
  const auto& h = model.hyper();
  const DdimScheduler scheduler(h.training_steps, noise_schedule_from_string(h.noise_schedule));
  FineStepSettings settings = fine_step_settings(h, options);
  std::mt19937_64 rng(options.seed);
  FineAnswer answer;
  answer.T_target_source = T_coarse;
  for (std::size_t l = 1; l < src.levels.size(); ++l) {
    settings.last_step_solve = l + 1 == src.levels.size() ? options.fine.final_solve : RobustKabschOptions{};
    const KdTree3f target_tree(tgt.levels[l].points);
    const FineLevelResult level = refiner.refine_level(src.levels[l].ref(), tgt.levels[l].ref(), target_tree,
                                                       answer.T_target_source, model.fine(), scheduler, settings, rng);
    answer.steps.insert(answer.steps.end(), level.step_transforms.begin(), level.step_transforms.end());
    answer.T_target_source = level.T_target_source;
    answer.confidence = level.mean_confidence;
    if (level.degenerate) {
      answer.degenerate = true;
      answer.message = level.message;
      return answer;
    }
  }
  return answer;
}

}  // namespace eadreg
