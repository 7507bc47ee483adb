#pragma once
// Pairwise geometric consistency over scored correspondences. Not part of the
// paper: rigid motion preserves distances, so true matches agree pairwise while
// wrong ones rarely do. The default preset runs it between the coarse
// predictor (eq. 6-8) and the weighted solver (eq. 9) so that a handful of
// gross outliers cannot drag the least-squares answer; the `paper` preset
// turns it off (PipelineOptions::coarse.use_consistency).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/parallel.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/solver/weighted_kabsch.hpp"

namespace eadreg {

/// Correspondence candidates: column i of `source` (source frame) matches
/// column i of `target` (target frame) with a score >= 0.
struct ScoredCorrespondences {
  Points3f source;
  Points3f target;
  Eigen::VectorXf score;
};

struct ConsistencyResult {
  Eigen::VectorXf weights;  ///< per input correspondence; 0 for rejected ones
  int inliers = 0;          ///< correspondences kept
  Transform T_target_source = Transform::Identity();  ///< fit to the kept set
  bool valid = false;       ///< false when no consistent set of at least min_inliers exists
};

struct SpectralConsistencyOptions {
  int max_candidates = 600;        ///< highest-scored correspondences considered
  float distance_tolerance = 1.0f; ///< metres; |d_source - d_target| for two matches to agree
  int seeds = 12;                  ///< clique seeds taken from the leading eigenvector
  int power_iterations = 20;
  float inlier_distance = 1.2f;    ///< metres; residual gate when re-collecting inliers
  int min_inliers = 4;
  int threads = 1;  ///< OpenMP threads for the pair scores and the clique seeds; any count gives the same answer
};

/// Spectral seeding (leading eigenvector of the compatibility matrix) plus a
/// greedy clique per seed; the largest clique gives a transform, and every
/// candidate within `inlier_distance` of it is kept with its score as weight.
class SpectralConsistency {
 public:
  SpectralConsistencyOptions options;

  /// The best consistent set; `valid` is false when there is none.
  ConsistencyResult filter(const ScoredCorrespondences& c) const {
    std::vector<ConsistencyResult> found = hypotheses(c, 1);
    if (found.empty()) {
      ConsistencyResult none;
      none.weights = Eigen::VectorXf::Zero(c.score.size());
      return none;
    }
    return std::move(found.front());
  }

  /// Up to `count` valid answers, best first: each next one is searched among
  /// the candidates that no earlier answer explains. Repetitive scenes (rows
  /// of parked cars, scan rings) give a wrong clique that outvotes the true
  /// motion; the true one is then usually the second.
  std::vector<ConsistencyResult> hypotheses(const ScoredCorrespondences& c, int count) const {
    const Eigen::Index n_all = c.source.cols();
    if (c.target.cols() != n_all || c.score.size() != n_all) {
      throw invalid_argument("SpectralConsistency: source, target and score sizes differ");
    }
    if (!c.score.allFinite() || (n_all > 0 && c.score.minCoeff() < 0)) {
      throw invalid_argument("SpectralConsistency: scores must be finite and >= 0");
    }
    if (count < 1) throw invalid_argument("SpectralConsistency: count must be >= 1");
    if (options.threads < 1) throw invalid_argument("SpectralConsistency: threads must be >= 1");
    std::vector<ConsistencyResult> found;
    if (n_all < options.min_inliers) return found;

    // Highest scores first; ties by index for determinism.
    std::vector<int> order(static_cast<std::size_t>(n_all));
    std::iota(order.begin(), order.end(), 0);
    const auto m = static_cast<int>(std::min<Eigen::Index>(n_all, options.max_candidates));
    std::partial_sort(order.begin(), order.begin() + m, order.end(), [&](int a, int b) {
      return c.score(a) > c.score(b) || (c.score(a) == c.score(b) && a < b);
    });
    order.resize(static_cast<std::size_t>(m));

    const float tol2 = options.distance_tolerance * options.distance_tolerance;
    Eigen::MatrixXf compat = Eigen::MatrixXf::Zero(m, m);
    constexpr int kRows = 32;  // rows per item
    parallel_for(options.threads, (m + kRows - 1) / kRows, [&](std::ptrdiff_t item) {
      const int last = std::min(m, static_cast<int>(item + 1) * kRows);
      for (int a = static_cast<int>(item) * kRows; a < last; ++a) {
        for (int b = a + 1; b < m; ++b) {
          const float ds = (c.source.col(order[a]) - c.source.col(order[b])).norm();
          const float dt = (c.target.col(order[a]) - c.target.col(order[b])).norm();
          const float e = ds - dt;
          const float v = std::max(0.0f, 1.0f - e * e / tol2);
          compat(a, b) = compat(b, a) = v;
        }
      }
    });
    const float gate2 = options.inlier_distance * options.inlier_distance;
    Eigen::VectorXf active = Eigen::VectorXf::Ones(m);  // 1 for candidates no answer explains yet
    while (static_cast<int>(found.size()) < count) {
      const std::vector<int> best = largest_clique(compat, active);
      if (static_cast<int>(best.size()) < options.min_inliers) break;
      Points3f src(3, static_cast<Eigen::Index>(best.size())), tgt(3, static_cast<Eigen::Index>(best.size()));
      for (std::size_t i = 0; i < best.size(); ++i) {
        src.col(static_cast<Eigen::Index>(i)) = c.source.col(order[static_cast<std::size_t>(best[i])]);
        tgt.col(static_cast<Eigen::Index>(i)) = c.target.col(order[static_cast<std::size_t>(best[i])]);
      }
      const auto fit = weighted_kabsch(src, tgt, Eigen::VectorXd::Ones(src.cols()));
      if (!fit.ok()) break;

      ConsistencyResult result;
      result.weights = Eigen::VectorXf::Zero(n_all);
      const Points3f warped = transform_points(fit.T_target_source, c.source);
      for (Eigen::Index i = 0; i < n_all; ++i) {
        if ((warped.col(i) - c.target.col(i)).squaredNorm() <= gate2) {
          result.weights(i) = std::max(c.score(i), 1e-6f);
          ++result.inliers;
        }
      }
      for (int a = 0; a < m; ++a) {
        if (result.weights(order[static_cast<std::size_t>(a)]) > 0.0f) active(a) = 0.0f;
      }
      for (int member : best) active(member) = 0.0f;  // so the loop always shrinks the pool
      result.T_target_source = fit.T_target_source;
      result.valid = result.inliers >= options.min_inliers;
      if (!result.valid) break;
      found.push_back(std::move(result));
    }
    return found;
  }

 private:
  /// Indices (into `compat`) of the largest greedy clique among active candidates.
  std::vector<int> largest_clique(const Eigen::MatrixXf& compat, const Eigen::VectorXf& active) const {
    const auto m = static_cast<int>(compat.rows());
    std::vector<int> by_eigen;
    for (int a = 0; a < m; ++a) {
      if (active(a) > 0.0f) by_eigen.push_back(a);
    }
    // Power iteration on the active candidates only (inactive ones have
    // v = 0): each next clique works on a smaller matrix. The matrix is
    // symmetric, so one triangle is read.
    const auto n_active = static_cast<Eigen::Index>(by_eigen.size());
    const bool all_active = n_active == m;
    const Eigen::MatrixXf active_compat = all_active ? Eigen::MatrixXf() : Eigen::MatrixXf(compat(by_eigen, by_eigen));
    const Eigen::MatrixXf& a_compat = all_active ? compat : active_compat;
    Eigen::VectorXf v_active = Eigen::VectorXf::Constant(n_active, 1.0f / std::sqrt(std::max(1.0f, static_cast<float>(n_active))));
    for (int it = 0; it < options.power_iterations; ++it) {
      Eigen::VectorXf next = a_compat.selfadjointView<Eigen::Upper>() * v_active;
      const float norm = next.norm();
      if (norm <= 0.0f) break;
      v_active = next / norm;
    }
    Eigen::VectorXf v = Eigen::VectorXf::Zero(m);
    for (Eigen::Index i = 0; i < n_active; ++i) v(by_eigen[static_cast<std::size_t>(i)]) = v_active(i);
    std::stable_sort(by_eigen.begin(), by_eigen.end(), [&](int a, int b) { return v(a) > v(b); });

    const int seeds = std::min(options.seeds, static_cast<int>(by_eigen.size()));
    std::vector<std::vector<int>> cliques(static_cast<std::size_t>(seeds));
    parallel_for(options.threads, seeds, [&](std::ptrdiff_t s) {
      std::vector<int>& clique = cliques[static_cast<std::size_t>(s)];
      clique.assign(1, by_eigen[static_cast<std::size_t>(s)]);
      for (int cand : by_eigen) {
        if (cand == clique.front()) continue;
        bool agrees = true;
        for (int member : clique) {
          if (compat(cand, member) <= 0.0f) {
            agrees = false;
            break;
          }
        }
        if (agrees) clique.push_back(cand);
      }
    });
    std::vector<int> best;  // the first of the largest
    for (std::vector<int>& clique : cliques) {
      if (clique.size() > best.size()) best = std::move(clique);
    }
    return best;
  }
};

}  // namespace eadreg
