#pragma once
// Bidirectional GMM outlier filter (eq. 2). Each cloud gets its own mixture
// (eq. 1, gmm/em_fitter.hpp); a source component i is an outlier when it is
// not among the k source components nearest to its nearest target component:
//   G_out^S = { Θ_i^S | Θ_i^S ∉ N_k(Θ_j^T), Θ_j^T = N_1(Θ_i^S) },
// and the same with the roles swapped for the target. A point is dropped with
// its hard (argmax) component. k = 1 is mutual nearest neighbours; k >= the
// number of components keeps everything.
//
// The two mixtures live in different frames. Distances between them only
// mean something when the frames are close (consecutive LiDAR scans), or
// after the caller's guess T_target_source is applied to the source mixture;
// see docs/gmm.md. NullOutlierFilter is the paper's "w/o GMM" ablation.
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "eadreg/core/error.hpp"
#include "eadreg/core/parallel.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/core/validate.hpp"
#include "eadreg/gmm/em_fitter.hpp"

namespace eadreg {

/// Component distance of the paper: Euclidean distance between the means (m).
struct MeanDistance {
  double operator()(const Eigen::Vector3d& mean_a, const Eigen::Matrix3d& /*cov_a*/, const Eigen::Vector3d& mean_b,
                    const Eigen::Matrix3d& /*cov_b*/) const {
    return (mean_a - mean_b).norm();
  }
};

/// Shape-aware component distance: the Bhattacharyya distance between two
/// Gaussians, 1/8 dᵀ Σ⁻¹ d + 1/2 ln(det Σ / sqrt(det Σa det Σb)) with
/// d = μa − μb and Σ = (Σa + Σb)/2. Zero only for identical Gaussians.
struct BhattacharyyaDistance {
  double operator()(const Eigen::Vector3d& mean_a, const Eigen::Matrix3d& cov_a, const Eigen::Vector3d& mean_b,
                    const Eigen::Matrix3d& cov_b) const {
    const Eigen::Matrix3d avg = 0.5 * (cov_a + cov_b);
    const double log_det = log_det_spd(avg), log_det_a = log_det_spd(cov_a), log_det_b = log_det_spd(cov_b);
    const Eigen::Vector3d d = mean_a - mean_b;
    const double mahalanobis = d.dot(Eigen::LLT<Eigen::Matrix3d>(avg).solve(d));
    return 0.125 * mahalanobis + 0.5 * (log_det - 0.5 * (log_det_a + log_det_b));
  }

 private:
  static double log_det_spd(const Eigen::Matrix3d& m) {
    Eigen::LLT<Eigen::Matrix3d> llt(m);
    const Eigen::Matrix3d L = llt.matrixL();
    if (llt.info() != Eigen::Success || !L.allFinite() || (L.diagonal().array() <= 0.0).any()) {
      throw invalid_argument("BhattacharyyaDistance: a covariance is not symmetric positive definite");
    }
    return 2.0 * L.diagonal().array().log().sum();
  }
};

/// Outcome of an outlier filter on a source and a target cloud. Masks are
/// per point of the clouds given to the filter: true = kept (purified).
struct OutlierFilterResult {
  std::vector<bool> source_mask;
  std::vector<bool> target_mask;
  /// Kept component ids, ascending (empty for NullOutlierFilter, which fits none).
  std::vector<int> kept_source_components;
  std::vector<int> kept_target_components;
  /// N_1 of eq. 2: nearest target component of each source component, and back.
  std::vector<int> nearest_target_of_source;
  std::vector<int> nearest_source_of_target;
  /// The mixtures the decision was made on (empty for NullOutlierFilter).
  /// Their frames are the input clouds' frames: the guess is not baked in.
  GmmFit source_gmm;
  GmmFit target_gmm;

  Eigen::Index kept_source_points() const { return count(source_mask); }
  Eigen::Index kept_target_points() const { return count(target_mask); }

 private:
  static Eigen::Index count(const std::vector<bool>& mask) {
    Eigen::Index n = 0;
    for (bool b : mask) n += b ? 1 : 0;
    return n;
  }
};

/// Kept flags per component, from eq. 2 applied both ways.
struct BgmmComponentSelection {
  std::vector<bool> source_kept, target_kept;
  std::vector<int> nearest_target_of_source, nearest_source_of_target;
  Eigen::MatrixXd distances;  ///< Js x Jt component distances after the guess
};

namespace detail {

inline void require_rigid_guess(const Transform& T, const char* what) {
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
  const bool ok = T.allFinite() && T.row(3).isApprox(Eigen::RowVector4d(0, 0, 0, 1), 0.0) &&
                  (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < 1e-6 &&
                  R.determinant() > 0.0;
  if (!ok) throw invalid_argument(std::string(what) + ": T_target_source is not a finite rigid transform");
}

inline void require_mixture(const GaussianMixture& m, const char* what, const char* side) {
  const Eigen::Index J = m.size();
  if (J < 1 || m.weights.size() != J || static_cast<Eigen::Index>(m.covariances.size()) != J ||
      !m.means.allFinite()) {
    throw invalid_argument(std::string(what) + ": malformed " + side + " mixture (" + std::to_string(J) +
                           " means, " + std::to_string(m.covariances.size()) + " covariances)");
  }
  for (const auto& c : m.covariances) {
    if (!c.allFinite()) throw invalid_argument(std::string(what) + ": " + side + " covariance has NaN/Inf");
  }
}

/// Position of `id` among `values` sorted ascending, ties by lower index.
inline Eigen::Index rank_of(const Eigen::VectorXd& values, Eigen::Index id) {
  Eigen::Index rank = 0;
  for (Eigen::Index i = 0; i < values.size(); ++i) {
    if (values(i) < values(id) || (values(i) == values(id) && i < id)) ++rank;
  }
  return rank;
}

}  // namespace detail

/// Eq. 2 on two mixtures. The source mixture is moved by T_target_source
/// (μ ← Rμ + t, Σ ← RΣRᵀ) before distances are taken; the identity is the
/// paper's setting. Ties are broken by the lower component id.
template <typename Distance = MeanDistance>
BgmmComponentSelection bgmm_select_components(const GaussianMixture& source, const GaussianMixture& target, int k,
                                              const Distance& distance = Distance{},
                                              const Transform& T_target_source = Transform::Identity()) {
  const char* what = "bgmm_select_components";
  if (k < 1) throw invalid_argument(std::string(what) + ": k must be >= 1, found " + std::to_string(k));
  detail::require_mixture(source, what, "source");
  detail::require_mixture(target, what, "target");
  detail::require_rigid_guess(T_target_source, what);
  const Eigen::Matrix3d R = T_target_source.topLeftCorner<3, 3>();
  const Eigen::Vector3d t = T_target_source.topRightCorner<3, 1>();
  const Eigen::Index Js = source.size(), Jt = target.size();

  BgmmComponentSelection sel;
  sel.distances.resize(Js, Jt);
  for (Eigen::Index i = 0; i < Js; ++i) {
    const Eigen::Vector3d mean_i = R * source.means.col(i) + t;
    const Eigen::Matrix3d cov_i = R * source.covariances[static_cast<std::size_t>(i)] * R.transpose();
    for (Eigen::Index j = 0; j < Jt; ++j) {
      sel.distances(i, j) = distance(mean_i, cov_i, target.means.col(j), target.covariances[static_cast<std::size_t>(j)]);
    }
  }
  if (!sel.distances.allFinite()) throw invalid_argument(std::string(what) + ": a component distance is NaN/Inf");

  sel.source_kept.assign(static_cast<std::size_t>(Js), false);
  sel.target_kept.assign(static_cast<std::size_t>(Jt), false);
  sel.nearest_target_of_source.resize(static_cast<std::size_t>(Js));
  sel.nearest_source_of_target.resize(static_cast<std::size_t>(Jt));
  for (Eigen::Index i = 0; i < Js; ++i) {
    Eigen::Index j = 0;
    sel.distances.row(i).minCoeff(&j);  // N_1(Θ_i^S)
    sel.nearest_target_of_source[static_cast<std::size_t>(i)] = static_cast<int>(j);
    // i is kept when it ranks among the k source components nearest to j.
    sel.source_kept[static_cast<std::size_t>(i)] = detail::rank_of(sel.distances.col(j), i) < k;
  }
  for (Eigen::Index j = 0; j < Jt; ++j) {
    Eigen::Index i = 0;
    sel.distances.col(j).minCoeff(&i);  // N_1(Θ_j^T)
    sel.nearest_source_of_target[static_cast<std::size_t>(j)] = static_cast<int>(i);
    sel.target_kept[static_cast<std::size_t>(j)] = detail::rank_of(sel.distances.row(i).transpose(), j) < k;
  }
  return sel;
}

/// The BGMM filter as a pipeline stage: fits a mixture per cloud with
/// `fitter`, applies eq. 2 with `k` and `distance`, and drops the points of
/// outlier components. Policies are public members.
template <typename Distance = MeanDistance>
class BgmmFilter {
 public:
  GmmEmFitter fitter;  ///< J = 8 by default (the paper)
  int k = 3;           ///< top-k of eq. 2 (not given in the paper; tune it, docs/gmm.md)
  Distance distance;
  int threads = 1;     ///< OpenMP threads: the two clouds are fitted side by side (the same fits)

  /// Fits both clouds and filters. `T_target_source` is an optional prior
  /// applied to the source mixture before matching (identity = eq. 2 as written).
  OutlierFilterResult filter(const Points3f& source, const Points3f& target,
                             const Transform& T_target_source = Transform::Identity()) const {
    require_finite_cloud(source, 1, "BgmmFilter::filter (source)");
    require_finite_cloud(target, 1, "BgmmFilter::filter (target)");
    const Points3f* clouds[2] = {&source, &target};
    GmmFit fits[2];
    parallel_for(threads, 2, [&](std::ptrdiff_t c) { fits[c] = fitter.fit(*clouds[c]); });
    return filter_fits(std::move(fits[0]), std::move(fits[1]), T_target_source);
  }

  /// Filters mixtures the caller already fitted (labels give the masks).
  OutlierFilterResult filter_fits(GmmFit source, GmmFit target,
                                  const Transform& T_target_source = Transform::Identity()) const {
    check_labels(source, "source");
    check_labels(target, "target");
    const BgmmComponentSelection sel =
        bgmm_select_components(source.mixture, target.mixture, k, distance, T_target_source);
    OutlierFilterResult out;
    out.nearest_target_of_source = sel.nearest_target_of_source;
    out.nearest_source_of_target = sel.nearest_source_of_target;
    for (std::size_t i = 0; i < sel.source_kept.size(); ++i)
      if (sel.source_kept[i]) out.kept_source_components.push_back(static_cast<int>(i));
    for (std::size_t j = 0; j < sel.target_kept.size(); ++j)
      if (sel.target_kept[j]) out.kept_target_components.push_back(static_cast<int>(j));
    out.source_mask.resize(source.labels.size());
    for (std::size_t n = 0; n < source.labels.size(); ++n)
      out.source_mask[n] = sel.source_kept[static_cast<std::size_t>(source.labels[n])];
    out.target_mask.resize(target.labels.size());
    for (std::size_t n = 0; n < target.labels.size(); ++n)
      out.target_mask[n] = sel.target_kept[static_cast<std::size_t>(target.labels[n])];
    out.source_gmm = std::move(source);
    out.target_gmm = std::move(target);
    return out;
  }

 private:
  static void check_labels(const GmmFit& fit, const char* side) {
    const Eigen::Index J = fit.mixture.size();
    if (fit.labels.empty()) {
      throw invalid_argument(std::string("BgmmFilter::filter_fits: the ") + side + " fit has no points");
    }
    for (int l : fit.labels) {
      if (l < 0 || l >= J) {
        throw invalid_argument(std::string("BgmmFilter::filter_fits: ") + side + " label " + std::to_string(l) +
                               " is not a component id in [0, " + std::to_string(J) + ")");
      }
    }
  }
};

/// Keeps every point and fits nothing: the paper's "w/o GMM" ablation, with
/// BgmmFilter's interface.
struct NullOutlierFilter {
  OutlierFilterResult filter(const Points3f& source, const Points3f& target,
                             const Transform& /*T_target_source*/ = Transform::Identity()) const {
    require_finite_cloud(source, 1, "NullOutlierFilter::filter (source)");
    require_finite_cloud(target, 1, "NullOutlierFilter::filter (target)");
    OutlierFilterResult out;
    out.source_mask.assign(static_cast<std::size_t>(source.cols()), true);
    out.target_mask.assign(static_cast<std::size_t>(target.cols()), true);
    return out;
  }
};

}  // namespace eadreg
