#pragma once
// What the pipeline asks of its policy types beyond their stage call: each
// detector is true when a policy offers the member it names, and the
// pipeline then uses it (pipeline/pipeline.hpp).
#include <type_traits>
#include <utility>
#include <vector>

#include "eadreg/core/types.hpp"
#include "eadreg/nn/weights_file.hpp"
#include "eadreg/search/kdtree.hpp"

namespace eadreg {
namespace detail {
template <class T, class = void>
struct has_gmm_fitter : std::false_type {};
template <class T>
struct has_gmm_fitter<T, std::void_t<decltype(std::declval<T&>().fitter.options.components)>> : std::true_type {};
template <class T, class = void>
struct has_point_count : std::false_type {};
template <class T>
struct has_point_count<T, std::void_t<decltype(std::size_t{std::declval<const T&>().point_count})>> : std::true_type {};
template <class T, class = void>
struct has_detector_sigma_power : std::false_type {};
template <class T>
struct has_detector_sigma_power<T, std::void_t<decltype(std::declval<T&>().detector_sigma_power = 1.0f)>> : std::true_type {};
template <class T, class = void>
struct has_detect_and_describe : std::false_type {};
template <class T>
struct has_detect_and_describe<T, std::void_t<decltype(std::declval<const T&>().detect_and_describe(
                                      std::declval<const Points3f&>(), std::declval<const KdTree3f&>(),
                                      std::declval<const std::vector<std::size_t>&>()))>> : std::true_type {};
template <class T, class = void>
struct has_bind : std::false_type {};
template <class T>
struct has_bind<T, std::void_t<decltype(std::declval<T&>().bind(std::declval<const WeightsFile&>()))>> : std::true_type {};
/// Policies with an OpenMP thread count in their options (PointToPlaneIcp)
/// or as a member (BgmmFilter).
template <class T, class = void>
struct has_threads_option : std::false_type {};
template <class T>
struct has_threads_option<T, std::void_t<decltype(std::declval<T&>().options.threads)>> : std::true_type {};
template <class T, class = void>
struct has_threads_member : std::false_type {};
template <class T>
struct has_threads_member<T, std::void_t<decltype(std::declval<T&>().threads)>> : std::true_type {};

/// A copy of `policy` that runs on `threads` threads, where it can.
template <class Policy>
Policy with_threads(const Policy& policy, int threads) {
  Policy copy = policy;
  if constexpr (has_threads_option<Policy>::value) copy.options.threads = threads;
  if constexpr (has_threads_member<Policy>::value) copy.threads = threads;
  return copy;
}

template <class T, class = void>
struct has_compute_levels : std::false_type {};
template <class T>
struct has_compute_levels<T, std::void_t<decltype(std::declval<const T&>().compute_levels(
                                 std::declval<const Points3f&>(), std::declval<const KdTree3f&>(),
                                 std::declval<const std::vector<Points3f>&>(), std::declval<const std::vector<float>&>()))>>
    : std::true_type {};
}  // namespace detail
}  // namespace eadreg
