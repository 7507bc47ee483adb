#pragma once
// The coarse stage (eq. 1-9) as functions of values: the superpoints it may
// match (GMM purification and the ground mask), then its answers with K
// candidates, best supported first (docs/pipeline.md).
#include <algorithm>
#include <cstddef>
#include <numeric>
#include <string>
#include <utility>
#include <vector>

#include "eadreg/core/parallel.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/correspondence/coarse_predictor.hpp"
#include "eadreg/correspondence/geometric_consistency.hpp"
#include "eadreg/gmm/bgmm_filter.hpp"
#include "eadreg/pipeline/describe.hpp"
#include "eadreg/pipeline/frame.hpp"
#include "eadreg/pipeline/model.hpp"
#include "eadreg/pipeline/options.hpp"
#include "eadreg/pipeline/policy_traits.hpp"
#include "eadreg/pipeline/result.hpp"
#include "eadreg/search/kdtree.hpp"
#include "eadreg/solver/support.hpp"
#include "eadreg/solver/upright_prior.hpp"
#include "eadreg/solver/weighted_kabsch.hpp"

namespace eadreg {

/// Which coarse superpoints the coarse stage may match: kept by the outlier
/// filter (eq. 2) and off the ground.
struct SuperpointMasks {
  std::vector<bool> source, target;
  int source_ground = 0, target_ground = 0;  ///< on the ground (GmmStageOptions::mask_ground)

  static int count(const std::vector<bool>& mask) { return static_cast<int>(std::count(mask.begin(), mask.end(), true)); }
  /// The counts of RegistrationResult (source_kept, ..., target_ground).
  void record(RegistrationResult& r) const {
    r.source_ground = source_ground;
    r.target_ground = target_ground;
    r.source_kept = count(source);
    r.target_kept = count(target);
    r.source_filtered = static_cast<int>(source.size()) - r.source_kept;
    r.target_filtered = static_cast<int>(target.size()) - r.target_kept;
  }
};

/// GMM purification (eq. 1-2) of the coarse superpoints, then the ground
/// mask; `normals` are the descriptor's, for a cloud described without the mask.
template <class OutlierFilter>
SuperpointMasks superpoint_masks(const OutlierFilter& outlier_filter, const CloudFeatures& src, const CloudFeatures& tgt,
                                 const NormalOptions& normals, const PipelineOptions& options) {
  const LevelFeatures& sc = src.levels.front();
  const LevelFeatures& tc = tgt.levels.front();
  SuperpointMasks m;
  m.source.assign(static_cast<std::size_t>(sc.points.cols()), true);
  m.target.assign(static_cast<std::size_t>(tc.points.cols()), true);
  if (options.gmm.enabled) {
    OutlierFilter filter = detail::with_threads(outlier_filter, options.threads);
    if constexpr (detail::has_gmm_fitter<OutlierFilter>::value) filter.fitter.options.components = options.gmm.components;
    OutlierFilterResult kept = filter.filter(sc.points, tc.points);
    m.source = std::move(kept.source_mask);
    m.target = std::move(kept.target_mask);
  }
  if (options.gmm.mask_ground) {
    std::vector<bool> ground[2];
    parallel_for(options.threads, 2, [&](std::ptrdiff_t c) {
      ground[c] = coarse_ground(c == 0 ? src : tgt, normals, options.gmm.ground);
    });
    m.source_ground = SuperpointMasks::count(ground[0]);
    m.target_ground = SuperpointMasks::count(ground[1]);
    for (std::size_t i = 0; i < m.source.size(); ++i) m.source[i] = m.source[i] && !ground[0][i];
    for (std::size_t i = 0; i < m.target.size(); ++i) m.target[i] = m.target[i] && !ground[1][i];
  }
  return m;
}

/// Whether the outlier filter left enough superpoints (r's counts, from
/// SuperpointMasks::record) for K = coarse_k; else r is too_few_points.
inline bool enough_kept(RegistrationResult& r, int coarse_k) {
  if (r.source_kept >= 3 && r.target_kept >= coarse_k) return true;
  r.status = Status::too_few_points;
  r.message = "the outlier filter kept " + std::to_string(r.source_kept) + " source and " + std::to_string(r.target_kept) +
              " target superpoints";
  return false;
}

/// The coarse stage's answers with K candidates, best supported first;
/// none, with the status and message why, when it found no answer.
struct CoarseAnswers {
  double confidence = 0.0;  ///< mean predicted confidence w_i (eq. 8)
  std::vector<Transform> answers;
  Status status = Status::ok;
  std::string message;
};

namespace detail {

/// Every coarse candidate (not only the fused point) with score w_ik * c_i,
/// so the consistency gate can pick the right one of the K.
inline ScoredCorrespondences candidate_correspondences(const CoarsePrediction& p, const LevelFeatures& target) {
  const Eigen::Index n = p.candidates.size(), K = p.candidates.k();
  ScoredCorrespondences c;
  c.source.resize(3, n * K);
  c.target.resize(3, n * K);
  c.score.resize(n * K);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index k = 0; k < K; ++k) {
      c.source.col(i * K + k) = p.source_points.col(i);
      c.target.col(i * K + k) = target.points.col(p.candidates.target_indices(k, i));
      c.score(i * K + k) = p.net.weights(k, i) * p.net.confidence(i);
    }
  }
  return c;
}

/// Orders coarse answers by the product of answer_support()'s two
/// fractions for the fine superpoints, highest first, then by structure
/// support; stable, so ties keep the clique order.
inline std::vector<Transform> ranked_by_support(const std::vector<Transform>& answers, const Points3f& source_superpoints,
                                                const CloudFeatures& tgt, const PipelineOptions& options) {
  // The superpoints in FPS order jump across the scene; in 1 m cells their
  // searches walk the tree in turn. The supports are counts, the same in any order.
  const Points3f walked = source_superpoints(Eigen::all, spatial_order(source_superpoints, 1.0f));
  std::vector<std::pair<double, double>> key(answers.size());
  parallel_for(options.threads, static_cast<std::ptrdiff_t>(answers.size()), [&](std::ptrdiff_t h) {
    const AnswerSupport s = answer_support(walked, answers[static_cast<std::size_t>(h)], tgt.refinement_tree(),
                                           tgt.refinement_normals, tgt.weak_direction, options.coarse.support_gate_m);
    key[static_cast<std::size_t>(h)] = {s.structure * s.weak_direction, s.structure};
  });
  std::vector<std::size_t> order(answers.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(), [&key](std::size_t a, std::size_t b) { return key[a] > key[b]; });
  std::vector<Transform> ranked;
  ranked.reserve(answers.size());
  for (std::size_t h : order) ranked.push_back(answers[h]);
  return ranked;
}

/// The answers of the consistency cliques with min_consistent inliers that
/// keep the vertical upright, ranked (with the dense refinement on) and cut
/// to CoarseStageOptions::hypotheses.
template <class Consistency>
void consistent_answers(CoarseAnswers& out, const Consistency& consistency, const CoarsePrediction& coarse,
                        const CloudFeatures& src, const CloudFeatures& tgt, const PipelineOptions& options) {
  const std::vector<ConsistencyResult> found =
      with_threads(consistency, options.threads)
          .hypotheses(candidate_correspondences(coarse, tgt.levels.front()), options.coarse.cliques);
  for (const ConsistencyResult& h : found) {
    if (h.inliers >= options.coarse.min_consistent) out.answers.push_back(h.T_target_source);
  }
  out.answers = upright_answers(out.answers, options.coarse.upright);
  if (out.answers.empty()) {
    out.status = Status::low_confidence;
    out.message = "no upright coarse answer is supported by " + std::to_string(options.coarse.min_consistent) +
                  " mutually consistent correspondences";
    return;
  }
  if (options.dense.enabled) out.answers = ranked_by_support(out.answers, src.levels.back().points, tgt, options);
  if (out.answers.size() > static_cast<std::size_t>(options.coarse.hypotheses)) {
    out.answers.resize(static_cast<std::size_t>(options.coarse.hypotheses));
  }
}

}  // namespace detail

/// The coarse K to try in turn: the model's `coarse_k`, then retry_k (with
/// the consistency gate, when the target kept that many superpoints).
inline std::vector<int> coarse_ks(const CoarseStageOptions& coarse, int coarse_k, int target_kept) {
  std::vector<int> ks{coarse_k};
  if (coarse.use_consistency && coarse.retry_k > coarse_k && target_kept >= coarse.retry_k) ks.push_back(coarse.retry_k);
  return ks;
}

/// The coarse stage with `coarse_k` candidates: predictor (eq. 3-8), then the
/// consistency cliques or, without the gate, eq. 9's weighted solve.
template <class Predictor, class Consistency>
CoarseAnswers coarse_answers(const Predictor& predictor, const Consistency& consistency, const CloudFeatures& src,
                             const CloudFeatures& tgt, const SuperpointMasks& masks, int coarse_k, const Model& model,
                             const PipelineOptions& options) {
  const CoarsePrediction coarse = detail::with_threads(predictor, options.threads)
                                      .predict(src.levels.front().ref(), tgt.levels.front().ref(), masks.source,
                                               masks.target, static_cast<std::size_t>(coarse_k), model.coarse());
  CoarseAnswers out;
  out.confidence = coarse.net.confidence.mean();
  if (options.coarse.use_consistency) {
    detail::consistent_answers(out, consistency, coarse, src, tgt, options);
    return out;
  }
  const WeightedKabschResult solved =
      weighted_kabsch(coarse.source_points, coarse.fused_points, coarse.net.confidence.cast<double>());
  if (!solved.ok()) {
    out.status = Status::degenerate;
    out.message = std::string("coarse solver: ") + to_string(solved.status);
    return out;
  }
  out.answers.push_back(solved.T_target_source);
  return out;
}

}  // namespace eadreg
