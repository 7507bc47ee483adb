#pragma once
// Pipeline<...>: the EADReg registration composed from policy types, each a
// public member that can be replaced or run on its own. Data flow and stage
// names: docs/pipeline.md. Ablations of the paper (only coarse, without GMM,
// K, S, J) are run-time options (pipeline/options.hpp). The stages are
// functions of values: describe.hpp (one cloud), coarse_stage.hpp,
// fine_stage.hpp and final_check.hpp (a pair); this class describes the
// inputs, runs the stages in the order of Algorithm 1 and keeps the timings.
#include <chrono>
#include <cmath>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/parallel.hpp"
#include "eadreg/core/point_traits.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/correspondence/coarse_predictor.hpp"
#include "eadreg/correspondence/geometric_consistency.hpp"
#include "eadreg/diffusion/autoregressive_refiner.hpp"
#include "eadreg/features/fpfh.hpp"
#include "eadreg/gmm/bgmm_filter.hpp"
#include "eadreg/pipeline/coarse_stage.hpp"
#include "eadreg/pipeline/describe.hpp"
#include "eadreg/pipeline/final_check.hpp"
#include "eadreg/pipeline/fine_stage.hpp"
#include "eadreg/pipeline/heading_search.hpp"
#include "eadreg/pipeline/frame.hpp"
#include "eadreg/pipeline/input.hpp"
#include "eadreg/pipeline/local_frame.hpp"
#include "eadreg/pipeline/model.hpp"
#include "eadreg/pipeline/option_checks.hpp"
#include "eadreg/pipeline/options.hpp"
#include "eadreg/pipeline/policy_traits.hpp"
#include "eadreg/pipeline/preprocess.hpp"
#include "eadreg/pipeline/result.hpp"
#include "eadreg/pipeline/stage_timer.hpp"
#include "eadreg/sampling/superpoints.hpp"
#include "eadreg/solver/point_to_plane_icp.hpp"

namespace eadreg {

template <class Detector = SuperpointDetector<UniformWeights>, class Descriptor = FpfhDescriptor,
          class OutlierFilter = BgmmFilter<MeanDistance>, class Predictor = CoarsePredictor,
          class Consistency = SpectralConsistency, class Refiner = AutoregressiveDdimRefiner,
          class DenseRefiner = PointToPlaneIcp, class Sampler = Preprocessor>
class Pipeline {
  static_assert(detail::PolicyRequirements<Sampler, Detector, Descriptor, OutlierFilter, Predictor, Consistency, Refiner,
                                           DenseRefiner>::met);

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
    const Transform guess = detail::rigid_guess(T_target_source_guess, "register_frames: T_target_source_guess");
    return register_frames_impl(source, target, &guess);
  }

  /// Registers `source` to `target`: the result's T_target_source maps
  /// source points into the target frame. Accepts any cloud type with
  /// cloud_traits (core/point_traits.hpp). Throws invalid_argument on an
  /// empty cloud or NaN/Inf coordinates; other problems are a status.
  /// Describes both clouds and calls register_frames.
  template <class SourceCloud, class TargetCloud>
  RegistrationResult register_pair(const SourceCloud& source, const TargetCloud& target) const {
    detail::checked_centroid(source, "register_pair (source)");
    const Eigen::Vector3d target_centroid = detail::checked_centroid(target, "register_pair (target)");
    validate_options();
    // Both clouds shift by the target's centroid (docs/pipeline.md).
    const Eigen::Vector3d offset = local_origin(target_centroid, options.input.recentre_beyond_m);
    Points3f source_points = detail::shifted_points(source, offset);
    Points3f target_points = detail::shifted_points(target, offset);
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
  template <class Cloud>
  Frame describe_frame_at(const Cloud& cloud, const double* fixed_scale) const {
    const Eigen::Vector3d centroid = detail::checked_centroid(cloud, "describe_frame");
    validate_options();
    const Eigen::Vector3d origin = local_origin(centroid, options.input.recentre_beyond_m);
    Points3f points = detail::shifted_points(cloud, origin);
    const Eigen::Vector3d stds = principal_stds(points);
    const double scale = fixed_scale ? *fixed_scale : scene_scale(stds(2), options.input.scale);
    if (scale != 1.0) points /= static_cast<float>(scale);
    return describe_local(points, origin, scale, stds);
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
    if (f.features.scene_too_small.empty()) {
      const StageTimer timer(f.lazy_ms);
      describe_levels(f.features, detector, descriptor, options);
    }
    f.levels_ready = true;
  }

  /// The target's refinement normals: once per frame, however many sources.
  void ensure_normals(Frame& f) const {
    if (f.normals_ready) return;
    {
      const StageTimer timer(f.lazy_ms);
      describe_refinement_targets(f.features, options.dense, options.threads);
    }
    f.normals_ready = true;
  }

  void require_frame(const Frame& f, const std::string& what) const { require_described(f, what, options.seed, detector.sizes); }

  /// register_frames in the frames' local coordinates (pipeline/local_frame.hpp), then back.
  RegistrationResult register_frames_impl(Frame& source, Frame& target, const Transform* guess) const {
    require_frame(source, "register_frames: the source frame");
    require_frame(target, "register_frames: the target frame");
    if (source.scale() != target.scale()) {
      throw invalid_argument("register_frames: the source frame was described at scale " + std::to_string(source.scale()) +
                             " and the target at " + std::to_string(target.scale()) +
                             "; describe both at one scale (describe_frame(cloud, scale))");
    }
    validate_options();
    const LocalFrame local{source.origin, target.origin, source.scale()};
    const Transform guess_local = guess ? local.to_local(*guess) : Transform::Identity();
    RegistrationResult r = register_local(source, target, guess ? &guess_local : nullptr);
    local.to_input(r);
    return r;
  }

  /// The stages on two frames already in local coordinates: Algorithm 1
  /// after the input checks and the motion prior (docs/pipeline.md).
  RegistrationResult register_local(Frame& source_frame, Frame& target_frame, const Transform* guess) const {
    const auto start = std::chrono::steady_clock::now();
    const CloudFeatures& src = source_frame.features;
    const CloudFeatures& tgt = target_frame.features;
    RegistrationResult r;
    if (!accept_inputs(r, src, tgt, options.input)) return finish(r, start);
    if (guess && answer_from_prior(r, source_frame, target_frame, *guess)) return finish(r, start);
    ensure_levels(target_frame);  // the source's only when it is tried as given
    StageTimes times;
    if (options.dense.enabled) {
      // Once per target frame: every coarse answer tried refines against the same target.
      const StageTimer timer(times.dense_ms);
      ensure_normals(target_frame);
    }
    // The source turned towards the target (pipeline/heading_search.hpp).
    std::vector<double> headings;
    { const StageTimer timer(times.heading_ms); headings = source_headings(src.dense, tgt.dense, options.heading); }
    RegistrationResult best = best_heading(headings, applied_heading_options(options), [&](double yaw, int) {
      if (yaw == 0.0) {
        ensure_levels(source_frame);
        return global_answer(r, src, tgt, times);
      }
      CloudFeatures turned;
      { const StageTimer timer(times.heading_ms); turned = turned_source(src, yaw, detector, descriptor, options); }
      return turned_back(global_answer(r, turned, tgt, times), yaw);
    });
    best.stage_times.push_back({"detector", src.detector_ms + tgt.detector_ms});
    best.stage_times.push_back({"descriptor", src.descriptor_ms + tgt.descriptor_ms});
    times.append_to(best.stage_times, options.dense.enabled);
    flag_unchecked_weak_normals(best, src, tgt, options);
    return finish(best, start);
  }

  /// The global stages for one heading of the source: GMM purification
  /// (eq. 1-2), then the coarse stage with the model's K and, when no answer
  /// passes the final check, with retry_k.
  RegistrationResult global_answer(const RegistrationResult& r, const CloudFeatures& src, const CloudFeatures& tgt,
                                   StageTimes& times) const {
    RegistrationResult base = r;
    SuperpointMasks masks;
    {
      const StageTimer timer(times.gmm_ms);
      masks = superpoint_masks(outlier_filter, src, tgt, descriptor.normals, options);
      masks.record(base);
    }
    const int coarse_k = options.coarse.k > 0 ? options.coarse.k : model_->hyper().coarse_k;
    if (!enough_kept(base, coarse_k)) return base;
    return best_of(coarse_ks(options.coarse, coarse_k, base.target_kept), [&](int k, int) {
      return match_and_refine(base, src, tgt, masks, k, times);
    });
  }

  /// The prior path: the dense refinement (or, without it, the fine stage)
  /// from the guess, and the final check. True, with r the answer, when it
  /// passed; else r.prior_message says why not.
  bool answer_from_prior(RegistrationResult& r, Frame& source, Frame& target, const Transform& guess) const {
    const auto start = std::chrono::steady_clock::now();
    RegistrationResult trial = r;
    trial.T_coarse = guess;
    trial.T_target_source = guess;
    if (options.dense.enabled) {
      ensure_normals(target);
      record(trial, dense_answer(dense_refiner, source.features, target.features, guess, options));
    } else {
      // Without the dense refinement the fine stage refines, and the
      // superpoint verifier checks (docs/pipeline.md).
      ensure_levels(source);
      ensure_levels(target);
      StageTimes unused;
      trial = refine_and_verify(std::move(trial), source.features, target.features, unused);
    }
    const double prior_ms = detail::elapsed_ms(start);
    if (!trial.ok()) {
      r.prior_message = std::string(to_string(trial.status)) + (trial.message.empty() ? "" : ": " + trial.message);
      r.stage_times.push_back({"prior_refine", prior_ms});
      return false;
    }
    trial.path = RegistrationPath::prior;
    trial.stage_times.push_back({"prior_refine", prior_ms});
    flag_unchecked_weak_normals(trial, source.features, target.features, options);
    r = std::move(trial);
    return true;
  }

  /// The coarse stage with K candidates, then the fine stage and the final
  /// check from each coarse answer in turn until one passes; otherwise the
  /// best supported one.
  RegistrationResult match_and_refine(const RegistrationResult& base, const CloudFeatures& src, const CloudFeatures& tgt,
                                      const SuperpointMasks& masks, int coarse_k, StageTimes& times) const {
    RegistrationResult r = base;
    r.coarse_k = coarse_k;
    CoarseAnswers coarse;
    {
      const StageTimer timer(times.coarse_ms);
      coarse = coarse_answers(predictor, consistency, src, tgt, masks, coarse_k, *model_, options);
    }
    r.coarse_confidence = coarse.confidence;
    if (coarse.answers.empty()) {
      r.status = coarse.status;
      r.message = coarse.message;
      return r;
    }
    return best_of(coarse.answers, [&](const Transform& T_coarse, int h) {
      RegistrationResult trial = r;
      trial.T_coarse = T_coarse;
      trial.coarse_hypothesis = h;
      return refine_and_verify(std::move(trial), src, tgt, times);
    });
  }

  /// Algorithm 1 on each fine level from r.T_coarse, then the final answer
  /// and check: the dense refinement and its verifier, or the superpoint verifier.
  RegistrationResult refine_and_verify(RegistrationResult r, const CloudFeatures& src, const CloudFeatures& tgt,
                                       StageTimes& times) const {
    r.T_target_source = r.T_coarse;
    if (options.fine.enabled) {
      FineAnswer fine;
      {
        const StageTimer timer(times.fine_ms);
        fine = fine_answer(refiner, src, tgt, r.T_coarse, *model_, options);
      }
      r.T_fine_steps.insert(r.T_fine_steps.end(), fine.steps.begin(), fine.steps.end());
      r.T_target_source = fine.T_target_source;
      r.fine_confidence = fine.confidence;
      if (fine.degenerate) {
        r.status = Status::degenerate;
        r.message = fine.message;
        return r;
      }
    }
    const StageTimer timer(times.dense_ms);
    if (options.dense.enabled) {
      record(r, dense_answer(dense_refiner, src, tgt, r.T_target_source, options));
    } else {
      superpoint_check(r, src, tgt, *model_, options);
    }
    return r;
  }

  static RegistrationResult& finish(RegistrationResult& r, std::chrono::steady_clock::time_point start) {
    r.total_ms = detail::elapsed_ms(start);
    return r;
  }

  void validate_options() const {
    validate_pipeline_options(options, Descriptor::type_name, detail::has_detector_sigma_power<Descriptor>::value);
    LevelDemand demand;
    if constexpr (detail::has_point_count<Sampler>::value) demand.dense_points = sampler.point_count;
    const auto& h = model_->hyper();
    demand.coarse_k = static_cast<std::size_t>(options.coarse.k > 0 ? options.coarse.k : h.coarse_k);
    demand.fine_k = static_cast<std::size_t>(options.fine.k > 0 ? options.fine.k : h.fine_k);
    demand.gmm_components = options.gmm.enabled ? static_cast<std::size_t>(options.gmm.components) : 0;
    validate_levels(detector.sizes, demand);
  }

  std::shared_ptr<const Model> model_;
};

}  // namespace eadreg
