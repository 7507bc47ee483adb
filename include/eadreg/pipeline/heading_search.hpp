#pragma once
// The heading search: the source turned towards the target before the
// global stages. Not part of the paper. The learned backbone and the
// correspondence networks were trained on sources turned by up to +-30
// degrees, so a source seen from another direction (a loop closure driven
// the other way) gets no right correspondences as it is. Its heading
// relative to the target is estimated from the two scans' yaw profiles
// (features/yaw_profile.hpp); the source is turned by it, described again,
// registered, and the answer turned back. Headings are tried in order until
// one passes the final check with support to spare; answers of different
// headings about as well supported are ambiguous (docs/pipeline.md).
#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Geometry>

#include "eadreg/core/error.hpp"
#include "eadreg/core/metrics.hpp"
#include "eadreg/core/transform.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/features/yaw_profile.hpp"
#include "eadreg/pipeline/describe.hpp"
#include "eadreg/pipeline/final_check.hpp"
#include "eadreg/pipeline/frame.hpp"
#include "eadreg/pipeline/options.hpp"
#include "eadreg/pipeline/preprocess.hpp"
#include "eadreg/pipeline/result.hpp"

namespace eadreg {

/// The headings (radians, counter-clockwise about the source's z) to turn
/// the source by, in the order tried: the `estimated_headings` best local
/// maxima of yaw_agreement(), each within as_given_within_deg of 0 taken as
/// 0, none within min_separation_deg of one before; then 0 (the source as
/// given) when `then_as_given` and it is not in the list yet.
inline std::vector<double> source_headings(const Points3f& source, const Points3f& target, const HeadingSearchOptions& o) {
  if (!o.enabled) return {0.0};
  const std::vector<double> agreement = yaw_agreement(yaw_profile(source, o.profile), yaw_profile(target, o.profile));
  const auto sectors = static_cast<int>(agreement.size());
  std::vector<std::pair<double, int>> peaks;  // (-agreement, sector): best first, ties by sector
  for (int k = 0; k < sectors; ++k) {
    const double a = agreement[static_cast<std::size_t>(k)];
    if (a >= agreement[static_cast<std::size_t>((k + sectors - 1) % sectors)] &&
        a >= agreement[static_cast<std::size_t>((k + 1) % sectors)]) {
      peaks.emplace_back(-a, k);
    }
  }
  std::sort(peaks.begin(), peaks.end());
  constexpr double pi = detail::kPi;
  const auto separated = [&](const std::vector<double>& list, double yaw) {
    return std::none_of(list.begin(), list.end(), [&](double y) {
      return std::abs(std::remainder(y - yaw, 2.0 * pi)) < detail::degrees_to_radians(o.min_separation_deg);
    });
  };
  std::vector<double> headings;
  for (const auto& peak : peaks) {
    if (static_cast<int>(headings.size()) >= o.estimated_headings) break;
    double yaw = std::remainder(2.0 * pi * peak.second / sectors, 2.0 * pi);
    if (std::abs(yaw) <= detail::degrees_to_radians(o.as_given_within_deg)) yaw = 0.0;
    if (separated(headings, yaw)) headings.push_back(yaw);
  }
  if (o.then_as_given && separated(headings, 0.0)) headings.push_back(0.0);
  if (headings.empty()) headings.push_back(0.0);
  return headings;
}

/// The heading options as the search applies them: without the dense
/// refinement every ok answer is settled (the superpoint verifier's
/// weak-direction share is another measure than the dense verifier's).
inline HeadingSearchOptions applied_heading_options(const PipelineOptions& options) {
  HeadingSearchOptions heading = options.heading;
  if (!options.dense.enabled) heading.settled_weak_direction_support = 0.0;
  return heading;
}

/// R_z(yaw) as a transform.
inline Transform heading_turn(double yaw) {
  Transform T = Transform::Identity();
  T.topLeftCorner<3, 3>() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return T;
}

/// The described source turned by `yaw` about its z axis: its dense points
/// turned (not sampled again), a new tree, and superpoints and descriptors
/// computed on the turned cloud.
template <class Detector, class Descriptor>
CloudFeatures turned_source(const CloudFeatures& src, double yaw, const Detector& detector, const Descriptor& descriptor,
                            const PipelineOptions& options) {
  const Eigen::Matrix3d R = heading_turn(yaw).topLeftCorner<3, 3>();
  CloudFeatures f;
  f.scale = src.scale;
  f.voxels = src.voxels;
  f.degeneracy = src.degeneracy;
  f.degeneracy.weakest_direction = R * src.degeneracy.weakest_direction;
  f.scene_too_small = src.scene_too_small;
  f.dense_tree = spatially_ordered_tree(R.cast<float>() * src.dense);
  f.dense = f.dense_tree->points();
  describe_levels(f, detector, descriptor, options);
  return f;
}

/// `answer_for(heading, index)` for each heading in turn, until an answer
/// is ok and settled: of the source as given (heading 0, what the learned
/// stages were trained on), or with a weak-direction support of at least
/// settled_weak_direction_support. The winner is the ok answer with the
/// most structure support, else the best() failed one. An ok winner that
/// another heading's different answer (10 degrees or 1 m apart) comes within
/// min_structure_gain of, in structure support, is `ambiguous`: a scene that
/// looks alike from two directions.
template <class AnswerFor>
RegistrationResult best_heading(const std::vector<double>& headings, const HeadingSearchOptions& o, AnswerFor&& answer_for) {
  std::vector<RegistrationResult> trials;
  std::size_t winner = 0;
  for (std::size_t i = 0; i < headings.size(); ++i) {
    trials.push_back(answer_for(headings[i], static_cast<int>(i)));
    const RegistrationResult& trial = trials.back();
    const RegistrationResult& best = trials[winner];
    const bool wins = best.ok() ? trial.ok() && trial.structure_ratio > best.structure_ratio : better(trial, best);
    if (i > 0 && wins) winner = i;
    const bool settled = headings[winner] == 0.0 || trials[winner].weak_direction_support >= o.settled_weak_direction_support;
    if (trials[winner].ok() && settled) break;
  }
  RegistrationResult best = std::move(trials[winner]);
  if (!best.ok()) return best;
  for (std::size_t i = 0; i < trials.size(); ++i) {
    const RegistrationResult& other = trials[i];
    if (i == winner || other.status == Status::too_few_points) continue;
    const bool apart = relative_rotation_error_deg(other.T_target_source, best.T_target_source) > 10.0 ||
                       relative_translation_error_m(other.T_target_source, best.T_target_source) > 1.0;
    if (apart && o.min_structure_gain * other.structure_ratio > best.structure_ratio) {
      best.status = Status::ambiguous;
      best.message = "ambiguous: the source turned by another heading gives another answer about as well supported off "
                     "the ground (" + std::to_string(100.0 * other.structure_ratio) + "% of the points against " +
                     std::to_string(100.0 * best.structure_ratio) + "%): a scene that looks alike from two directions?";
      break;
    }
  }
  return best;
}

/// A result for the source turned by `yaw`, for the source as given.
inline RegistrationResult turned_back(RegistrationResult r, double yaw) {
  const Transform turn = heading_turn(yaw);
  r.T_target_source = r.T_target_source * turn;
  r.T_coarse = r.T_coarse * turn;
  for (Transform& T : r.T_fine_steps) T = T * turn;
  return r;
}

}  // namespace eadreg
