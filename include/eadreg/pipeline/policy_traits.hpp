#pragma once
// What the pipeline asks of its policy types (pipeline/pipeline.hpp): each
// slot's required call, the one its stage makes, checked when a Pipeline is
// instantiated (PolicyRequirements), and the optional members it uses where
// a policy has them.
#include <cstddef>
#include <cstdint>
#include <random>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "eadreg/core/types.hpp"
#include "eadreg/correspondence/coarse_predictor.hpp"
#include "eadreg/correspondence/features.hpp"
#include "eadreg/correspondence/geometric_consistency.hpp"
#include "eadreg/diffusion/autoregressive_refiner.hpp"
#include "eadreg/diffusion/ddim.hpp"
#include "eadreg/features/fpfh.hpp"
#include "eadreg/features/normals.hpp"
#include "eadreg/gmm/bgmm_filter.hpp"
#include "eadreg/nn/weights_file.hpp"
#include "eadreg/pipeline/preprocess.hpp"
#include "eadreg/sampling/superpoints.hpp"
#include "eadreg/search/kdtree.hpp"
#include "eadreg/solver/point_to_plane_icp.hpp"

namespace eadreg {
namespace detail {

/// True when Expression<T> is well formed for the policy type T.
template <class T, template <class> class Expression, class = void>
struct policy_has : std::false_type {};
template <class T, template <class> class Expression>
struct policy_has<T, Expression, std::void_t<Expression<T>>> : std::true_type {};

/// Well formed when `Call` converts to `Result`.
template <class Call, class Result>
using returns = std::enable_if_t<std::is_convertible_v<Call, Result>>;

// Optional members, used where a policy has them.
/// A learned detector and descriptor in one (features/learned_backbone.hpp):
/// it picks the superpoints itself, the Detector policy gives only the sizes.
template <class T>
using detect_and_describe_call = decltype(std::declval<const T&>().detect_and_describe(
    std::declval<const Points3f&>(), std::declval<const KdTree3f&>(), std::declval<const std::vector<std::size_t>&>()));
template <class T>
using has_detect_and_describe = policy_has<T, detect_and_describe_call>;
/// Descriptors of every level in one call, sharing normals and SPFH (FPFH).
template <class T>
using compute_levels_call = decltype(std::declval<const T&>().compute_levels(
    std::declval<const Points3f&>(), std::declval<const KdTree3f&>(), std::declval<const std::vector<Points3f>&>(),
    std::declval<const std::vector<float>&>()));
template <class T>
using has_compute_levels = policy_has<T, compute_levels_call>;
/// A descriptor with weights in the model file.
template <class T>
using bind_call = decltype(std::declval<T&>().bind(std::declval<const WeightsFile&>()));
template <class T>
using has_bind = policy_has<T, bind_call>;
/// A learned detector's p in w = 1/(sigma^p + 1e-5) (PipelineOptions::detector_sigma_power).
template <class T>
using sigma_power_member = decltype(std::declval<T&>().detector_sigma_power = 1.0f);
template <class T>
using has_detector_sigma_power = policy_has<T, sigma_power_member>;
/// A GMM outlier filter whose J the options set (GmmStageOptions::components).
template <class T>
using gmm_components_member = decltype(std::declval<T&>().fitter.options.components);
template <class T>
using has_gmm_fitter = policy_has<T, gmm_components_member>;
/// A sampler of a fixed point count, which the levels must not exceed.
template <class T>
using point_count_member = decltype(std::size_t{std::declval<const T&>().point_count});
template <class T>
using has_point_count = policy_has<T, point_count_member>;
/// An OpenMP thread count in the policy's options (PointToPlaneIcp) or as a member (BgmmFilter).
template <class T>
using threads_option = decltype(std::declval<T&>().options.threads);
template <class T>
using threads_member = decltype(std::declval<T&>().threads);

/// A copy of `policy` that runs on `threads` threads, where it can.
template <class Policy>
Policy with_threads(const Policy& policy, int threads) {
  Policy copy = policy;
  if constexpr (policy_has<Policy, threads_option>::value) copy.options.threads = threads;
  if constexpr (policy_has<Policy, threads_member>::value) copy.threads = threads;
  return copy;
}

// Required: the call each slot's stage makes, as the default policy has it.
/// Sampler (Preprocessor): PreprocessResult operator()(const Points3f&, std::uint64_t seed) const.
template <class T>
using sampler_call = returns<decltype(std::declval<const T&>()(std::declval<const Points3f&>(), std::uint64_t{})),
                             PreprocessResult>;
/// Detector (SuperpointDetector): a std::vector<std::size_t> sizes member and, unless the
/// Descriptor detects, std::vector<SuperpointLevel> operator()(const Points3f& dense) const.
template <class T>
using detector_sizes = decltype(std::declval<T&>().sizes = std::vector<std::size_t>{});
template <class T>
using detector_call = returns<decltype(std::declval<const T&>()(std::declval<const Points3f&>())), std::vector<SuperpointLevel>>;
/// Descriptor (FpfhDescriptor, LearnedDescriptor): NormalOptions normals (the ground
/// mask's), a type_name, and DescriptorSet compute(dense, tree, superpoints, radius) const
/// unless it has compute_levels or detect_and_describe.
template <class T>
using descriptor_identity = std::void_t<returns<decltype(std::declval<const T&>().normals), NormalOptions>,
                                        returns<decltype(T::type_name), std::string>>;
template <class T>
using descriptor_compute = returns<decltype(std::declval<const T&>().compute(
                                       std::declval<const Points3f&>(), std::declval<const KdTree3f&>(),
                                       std::declval<const Points3f&>(), 1.0f)),
                                   DescriptorSet>;
/// OutlierFilter (BgmmFilter): OutlierFilterResult filter(source, target) const.
template <class T>
using outlier_filter_call = returns<decltype(std::declval<const T&>().filter(std::declval<const Points3f&>(),
                                                                             std::declval<const Points3f&>())),
                                    OutlierFilterResult>;
/// Predictor (CoarsePredictor): CoarsePrediction predict(source, target, source_mask,
/// target_mask, K, net) const.
template <class T>
using predictor_call = returns<decltype(std::declval<const T&>().predict(
                                   std::declval<const SuperpointsRef&>(), std::declval<const SuperpointsRef&>(),
                                   std::declval<const std::vector<bool>&>(), std::declval<const std::vector<bool>&>(),
                                   std::size_t{}, std::declval<const CorrespondenceNet&>())),
                               CoarsePrediction>;
/// Consistency (SpectralConsistency): std::vector<ConsistencyResult> hypotheses(correspondences, count) const.
template <class T>
using consistency_call = returns<decltype(std::declval<const T&>().hypotheses(std::declval<const ScoredCorrespondences&>(), 1)),
                                 std::vector<ConsistencyResult>>;
/// Refiner (AutoregressiveDdimRefiner): FineLevelResult refine_level(source, target,
/// target_tree, T_initial, denoiser, scheduler, settings, rng) const.
template <class T>
using refiner_call = returns<decltype(std::declval<const T&>().refine_level(
                                 std::declval<const SuperpointsRef&>(), std::declval<const SuperpointsRef&>(),
                                 std::declval<const KdTree3f&>(), std::declval<const Transform&>(),
                                 std::declval<const CorrespondenceNet&>(), std::declval<const DdimScheduler&>(),
                                 std::declval<const FineStepSettings&>(), std::declval<std::mt19937_64&>())),
                             FineLevelResult>;
/// DenseRefiner (PointToPlaneIcp): PointToPlaneIcpResult refine(source, target_tree,
/// target_normals, T_start) const.
template <class T>
using dense_refiner_call = returns<decltype(std::declval<const T&>().refine(
                                       std::declval<const Points3f&>(), std::declval<const KdTree3f&>(),
                                       std::declval<const Points3f&>(), std::declval<const Transform&>())),
                                   PointToPlaneIcpResult>;

/// Every slot's requirement, checked where a Pipeline is instantiated; on
/// failure the compiler's note names the term that is false.
template <class Sampler, class Detector, class Descriptor, class OutlierFilter, class Predictor, class Consistency,
          class Refiner, class DenseRefiner>
struct PolicyRequirements {
  static constexpr bool detects = has_detect_and_describe<Descriptor>::value;
  static_assert(policy_has<Sampler, sampler_call>::value && policy_has<Detector, detector_sizes>::value &&
                    (detects || policy_has<Detector, detector_call>::value) &&
                    policy_has<Descriptor, descriptor_identity>::value &&
                    (detects || has_compute_levels<Descriptor>::value || policy_has<Descriptor, descriptor_compute>::value) &&
                    policy_has<OutlierFilter, outlier_filter_call>::value && policy_has<Predictor, predictor_call>::value &&
                    policy_has<Consistency, consistency_call>::value && policy_has<Refiner, refiner_call>::value &&
                    policy_has<DenseRefiner, dense_refiner_call>::value,
                "Pipeline: a policy lacks the call its stage makes (each slot's call: pipeline/policy_traits.hpp)");
  static constexpr bool met = true;
};

}  // namespace detail
}  // namespace eadreg
