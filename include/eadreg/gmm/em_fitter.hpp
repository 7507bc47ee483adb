#pragma once
// Full-covariance Gaussian mixture fitted by EM on a 3D cloud (eq. 1):
//   p(x | Θ) = Σ_j π_j N(x | μ_j, Σ_j).
// The EM loop follows scikit-learn's GaussianMixture (covariance_type='full')
// step for step, so that the two agree to rounding on the same start (see
// tests/test_gmm.cpp): E-step, M-step with reg_covar added to the diagonal
// and 10·eps added to every component mass, stop when the mean log-likelihood
// per point changes by less than tol. What scikit-learn does not do, and this
// fitter adds, is documented in docs/gmm.md: deterministic seeding (FPS or
// seeded k-means++), per-point weights, re-seeding or dropping of empty
// components, and a jitter fallback when a Cholesky factorisation fails.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/core/validate.hpp"

namespace eadreg {

/// How the fitter chooses its starting means. Every choice then assigns each
/// point to its nearest starting mean and runs one M-step (the same start
/// scikit-learn's 'kmeans' init makes from k-means labels).
enum class GmmInit {
  FarthestPoint,   ///< farthest-point seeds, starting from the first point with positive weight
  KMeansPlusPlus,  ///< k-means++ D² sampling driven by GmmOptions::seed
  Means,           ///< caller's GmmOptions::initial_means (3 x J)
};

/// What happens to a component whose responsibility mass vanishes.
enum class EmptyComponentPolicy {
  Reseed,  ///< move it onto the worst-explained point (bounded by max_reseeds, then Drop)
  Drop,    ///< remove it; the mixture then has fewer than J components
};

/// Options of GmmEmFitter. Defaults follow the paper (J = 8) and scikit-learn.
struct GmmOptions {
  int components = 8;         ///< J
  double reg_covar = 1e-6;    ///< added to every covariance diagonal (m²), as scikit-learn
  double tol = 1e-3;          ///< stop when |Δ mean log-likelihood per point| < tol
  int max_iter = 100;         ///< EM iterations at most (0 returns the initial mixture)
  GmmInit init = GmmInit::FarthestPoint;
  std::uint64_t seed = 0;     ///< used by KMeansPlusPlus only
  Eigen::Matrix3Xd initial_means;  ///< used by Means only; must have `components` columns
  EmptyComponentPolicy empty_policy = EmptyComponentPolicy::Reseed;
  /// A component is empty when its mass Σ_n w_n r_nj is at most this
  /// fraction of the total weight Σ_n w_n. Must be below 1/J.
  double empty_mass_fraction = 1e-6;
  int max_reseeds = 16;       ///< re-seeds allowed per fit, all components together
};

/// A fitted mixture (eq. 1) and how the fit went. Components are columns of
/// `means`; component ids are 0..size()-1.
struct GaussianMixture {
  Eigen::VectorXd weights;                   ///< π, J values summing to 1
  Eigen::Matrix3Xd means;                    ///< μ, 3 x J, same frame and units as the points
  std::vector<Eigen::Matrix3d> covariances;  ///< Σ, J symmetric positive-definite matrices
  double log_likelihood = 0.0;  ///< mean (weighted) log-density per point under the final
                                ///< parameters, as scikit-learn's score()
  int iterations = 0;           ///< EM iterations run (scikit-learn's n_iter_)
  bool converged = false;       ///< the tol test passed before max_iter
  int reseeded = 0;             ///< empty components moved onto a point
  int dropped = 0;              ///< empty components removed
  int covariance_repairs = 0;   ///< covariances that needed extra diagonal jitter

  Eigen::Index size() const { return means.cols(); }
};

/// A mixture evaluated on points.
struct GmmEvaluation {
  Eigen::MatrixXd responsibilities;  ///< J x N; column n sums to 1 (r_nj = P(j | x_n))
  std::vector<int> labels;           ///< N hard labels, argmax of each column (lowest id on ties)
  Eigen::VectorXd log_density;       ///< N values of log p(x_n | Θ)
  double mean_log_likelihood = 0.0;  ///< weighted mean of log_density
};

/// Result of GmmEmFitter::fit: the mixture, and its responsibilities and
/// labels on the fitted points (both from a final E-step on the final
/// parameters, as scikit-learn's fit_predict).
struct GmmFit {
  GaussianMixture mixture;
  Eigen::MatrixXd responsibilities;  ///< J x N (one column per point)
  std::vector<int> labels;           ///< N hard labels (argmax component)
};

namespace detail {

constexpr double kLog2Pi = 1.8378770664093454836;  // log(2π)

/// Cholesky factors of a mixture, prepared once per E-step.
struct GmmFactors {
  std::vector<Eigen::Matrix3d> lower;          // Σ_j = L Lᵀ
  std::vector<Eigen::Matrix3d> inverse_lower;  // L⁻¹, so (x−μ)ᵀΣ⁻¹(x−μ) = ‖L⁻¹x − L⁻¹μ‖²
  Eigen::VectorXd log_norm;                    // log π_j − ½(3 log 2π + log det Σ_j)
};

/// Factorises Σ; when LLT fails (a cluster so flat that rounding beats
/// reg_covar, or reg_covar = 0), adds growing diagonal jitter to Σ itself so
/// that the stored covariance is the one actually used. Returns false when
/// even 1e8 times the starting jitter does not help.
inline bool factorise_covariance(Eigen::Matrix3d& covariance, double reg_covar, Eigen::Matrix3d& lower,
                                 bool& repaired) {
  repaired = false;
  if (!covariance.allFinite()) return false;
  Eigen::LLT<Eigen::Matrix3d> llt(covariance);
  auto ok = [&]() {
    if (llt.info() != Eigen::Success) return false;
    const Eigen::Matrix3d L = llt.matrixL();
    return L.allFinite() && (L.diagonal().array() > 0.0).all();
  };
  if (ok()) {
    lower = llt.matrixL();
    return true;
  }
  const double scale = std::max(covariance.diagonal().cwiseAbs().maxCoeff(), 1.0);
  double jitter = std::max(reg_covar, 1e-12 * scale);
  for (int attempt = 0; attempt < 9; ++attempt, jitter *= 10.0) {
    Eigen::Matrix3d trial = covariance;
    trial.diagonal().array() += jitter;
    llt.compute(trial);
    if (ok()) {
      covariance = trial;
      lower = llt.matrixL();
      repaired = true;
      return true;
    }
  }
  return false;
}

inline GmmFactors factorise_mixture(GaussianMixture& mixture, double reg_covar, const char* what) {
  const Eigen::Index J = mixture.size();
  GmmFactors f;
  f.lower.resize(static_cast<std::size_t>(J));
  f.inverse_lower.resize(static_cast<std::size_t>(J));
  f.log_norm.resize(J);
  for (Eigen::Index j = 0; j < J; ++j) {
    bool repaired = false;
    auto& cov = mixture.covariances[static_cast<std::size_t>(j)];
    if (!factorise_covariance(cov, reg_covar, f.lower[static_cast<std::size_t>(j)], repaired)) {
      throw invalid_argument(std::string(what) + ": covariance of component " + std::to_string(j) +
                             " is not positive definite even with added jitter (non-finite input, or "
                             "coordinates too large for double precision?)");
    }
    if (repaired) ++mixture.covariance_repairs;
    f.inverse_lower[static_cast<std::size_t>(j)] =
        f.lower[static_cast<std::size_t>(j)].triangularView<Eigen::Lower>().solve(Eigen::Matrix3d::Identity());
    const double log_det = 2.0 * f.lower[static_cast<std::size_t>(j)].diagonal().array().log().sum();
    f.log_norm(j) = std::log(mixture.weights(j)) - 0.5 * (3.0 * kLog2Pi + log_det);
  }
  return f;
}

/// Points as N x 3 (column-major): each coordinate is contiguous, so the
/// per-component loops below are plain vectorised array operations.
using PointRows = Eigen::Matrix<double, Eigen::Dynamic, 3>;

/// E-step: fills R (N x J, scikit-learn's layout) with responsibilities and
/// returns per-point log-densities. Mahalanobis terms are ‖L⁻¹(x − μ)‖² with
/// L⁻¹ lower triangular, written out per coordinate.
inline Eigen::VectorXd e_step(const GaussianMixture& mixture, const GmmFactors& f, const PointRows& X,
                              Eigen::MatrixXd& R) {
  const Eigen::Index J = mixture.size(), N = X.rows();
  R.resize(N, J);
  for (Eigen::Index j = 0; j < J; ++j) {
    const Eigen::Matrix3d& P = f.inverse_lower[static_cast<std::size_t>(j)];
    const auto dx = X.col(0).array() - mixture.means(0, j);
    const auto dy = X.col(1).array() - mixture.means(1, j);
    const auto dz = X.col(2).array() - mixture.means(2, j);
    R.col(j) = (f.log_norm(j) - 0.5 * ((P(0, 0) * dx).square() + (P(1, 0) * dx + P(1, 1) * dy).square() +
                                       (P(2, 0) * dx + P(2, 1) * dy + P(2, 2) * dz).square()))
                   .matrix();
  }
  // log-sum-exp over components, per point, in place. exp() dominates the
  // cost, so it runs only on terms that can matter: below exp(-40) ≈ 4e-18 of
  // the peak term a responsibility is set to 0 (each such term is under half
  // an ulp of the sum, whose peak term is 1).
  const Eigen::VectorXd peak = R.rowwise().maxCoeff();
  R.colwise() -= peak;
  const Eigen::Index entries = R.size();
  std::vector<double> kept_values(static_cast<std::size_t>(entries));
  std::vector<Eigen::Index> kept_at(static_cast<std::size_t>(entries));
  double* r = R.data();
  Eigen::Index kept = 0;
  for (Eigen::Index e = 0; e < entries; ++e) {  // branch-free compaction
    kept_values[static_cast<std::size_t>(kept)] = r[e];
    kept_at[static_cast<std::size_t>(kept)] = e;
    kept += r[e] > -40.0 ? 1 : 0;
    r[e] = 0.0;
  }
  Eigen::Map<Eigen::ArrayXd> values(kept_values.data(), kept);
  values = values.exp();
  for (Eigen::Index i = 0; i < kept; ++i) r[kept_at[static_cast<std::size_t>(i)]] = values(i);
  const Eigen::VectorXd total = R.rowwise().sum();
  R.array().colwise() *= total.array().inverse();
  return (peak.array() + total.array().log()).matrix();
}

/// Labels = argmax per row of R (N x J), lowest id on ties.
inline std::vector<int> argmax_labels(const Eigen::MatrixXd& R) {
  std::vector<int> labels(static_cast<std::size_t>(R.rows()));
  for (Eigen::Index n = 0; n < R.rows(); ++n) {
    Eigen::Index best = 0;
    for (Eigen::Index j = 1; j < R.cols(); ++j)
      if (R(n, j) > R(n, best)) best = j;
    labels[static_cast<std::size_t>(n)] = static_cast<int>(best);
  }
  return labels;
}

inline double weighted_mean(const Eigen::VectorXd& values, const Eigen::VectorXd& w, double w_sum) {
  return values.dot(w) / w_sum;
}

/// Seeds for the initial means, as point indices.
inline std::vector<Eigen::Index> farthest_point_seeds(const Points3d& X, const Eigen::VectorXd& w, Eigen::Index J) {
  const Eigen::Index N = X.cols();
  std::vector<Eigen::Index> seeds;
  Eigen::Index first = 0;
  while (w(first) <= 0.0) ++first;  // the caller made sure one exists
  seeds.push_back(first);
  // Points with zero weight may never be seeds: give them distance −1.
  Eigen::VectorXd d2 = (X.colwise() - X.col(first)).colwise().squaredNorm().transpose();
  for (Eigen::Index n = 0; n < N; ++n) if (w(n) <= 0.0) d2(n) = -1.0;
  d2(first) = -1.0;
  while (static_cast<Eigen::Index>(seeds.size()) < J) {
    Eigen::Index best = 0;
    d2.maxCoeff(&best);  // first maximum: lowest index on ties
    seeds.push_back(best);
    const Eigen::VectorXd to_new = (X.colwise() - X.col(best)).colwise().squaredNorm().transpose();
    for (Eigen::Index n = 0; n < N; ++n) if (d2(n) >= 0.0) d2(n) = std::min(d2(n), to_new(n));
    d2(best) = -1.0;
  }
  return seeds;
}

/// Uniform double in [0, 1) from the top 53 bits of mt19937_64, so the
/// stream is the same with every standard library.
inline double uniform01(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

/// Picks an index with probability proportional to `mass` (all >= 0), among
/// those not yet taken; falls back to the lowest free index with positive
/// weight when all mass is zero (duplicate points).
inline Eigen::Index sample_by_mass(const Eigen::VectorXd& mass, const std::vector<char>& taken,
                                   const Eigen::VectorXd& w, std::mt19937_64& rng) {
  const Eigen::Index N = mass.size();
  double total = 0.0;
  for (Eigen::Index n = 0; n < N; ++n) if (!taken[static_cast<std::size_t>(n)]) total += mass(n);
  if (total > 0.0) {
    const double target = uniform01(rng) * total;
    double acc = 0.0;
    Eigen::Index last = -1;
    for (Eigen::Index n = 0; n < N; ++n) {
      if (taken[static_cast<std::size_t>(n)] || mass(n) <= 0.0) continue;
      acc += mass(n);
      last = n;
      if (acc > target) return n;
    }
    return last;  // rounding left target at the very end
  }
  for (Eigen::Index n = 0; n < N; ++n) if (!taken[static_cast<std::size_t>(n)] && w(n) > 0.0) return n;
  for (Eigen::Index n = 0; n < N; ++n) if (!taken[static_cast<std::size_t>(n)]) return n;
  return 0;
}

/// Plain k-means++ (Arthur & Vassilvitskii): first seed ∝ w, then ∝ w·D².
inline std::vector<Eigen::Index> kmeanspp_seeds(const Points3d& X, const Eigen::VectorXd& w, Eigen::Index J,
                                                std::uint64_t seed) {
  const Eigen::Index N = X.cols();
  std::mt19937_64 rng(seed);
  std::vector<char> taken(static_cast<std::size_t>(N), 0);
  std::vector<Eigen::Index> seeds;
  seeds.push_back(sample_by_mass(w, taken, w, rng));
  taken[static_cast<std::size_t>(seeds.back())] = 1;
  Eigen::VectorXd d2 = (X.colwise() - X.col(seeds.back())).colwise().squaredNorm().transpose();
  while (static_cast<Eigen::Index>(seeds.size()) < J) {
    const Eigen::VectorXd mass = d2.cwiseProduct(w);
    seeds.push_back(sample_by_mass(mass, taken, w, rng));
    taken[static_cast<std::size_t>(seeds.back())] = 1;
    d2 = d2.cwiseMin((X.colwise() - X.col(seeds.back())).colwise().squaredNorm().transpose());
  }
  return seeds;
}

}  // namespace detail

/// Evaluates a mixture on points: responsibilities, labels, log-densities.
/// `point_weights` (optional, length N, >= 0, positive sum) weights the mean.
inline GmmEvaluation evaluate_mixture(const GaussianMixture& mixture, const Points3f& points,
                                      const Eigen::VectorXf* point_weights = nullptr) {
  require_finite_cloud(points, 1, "evaluate_mixture");
  const Eigen::Index J = mixture.size();
  if (J < 1 || mixture.weights.size() != J || static_cast<Eigen::Index>(mixture.covariances.size()) != J) {
    throw invalid_argument("evaluate_mixture: malformed mixture (" + std::to_string(J) + " means, " +
                           std::to_string(mixture.weights.size()) + " weights, " +
                           std::to_string(mixture.covariances.size()) + " covariances)");
  }
  if (!mixture.means.allFinite() || !mixture.weights.allFinite() || (mixture.weights.array() <= 0.0).any()) {
    throw invalid_argument("evaluate_mixture: mixture has non-finite means or non-positive weights");
  }
  Eigen::VectorXd w = Eigen::VectorXd::Ones(points.cols());
  if (point_weights) {
    if (point_weights->size() != points.cols() || !point_weights->allFinite() ||
        (point_weights->array() < 0.0f).any() || point_weights->sum() <= 0.0f) {
      throw invalid_argument("evaluate_mixture: point weights must be N finite values >= 0 with a positive sum");
    }
    w = point_weights->cast<double>();
  }
  GaussianMixture copy = mixture;  // factorisation may add jitter; never alter the caller's mixture
  const detail::GmmFactors f = detail::factorise_mixture(copy, 0.0, "evaluate_mixture");
  GmmEvaluation out;
  Eigen::MatrixXd R;
  out.log_density = detail::e_step(copy, f, points.cast<double>().transpose(), R);
  out.mean_log_likelihood = detail::weighted_mean(out.log_density, w, w.sum());
  out.labels = detail::argmax_labels(R);
  out.responsibilities = R.transpose();
  return out;
}

/// EM fitter for eq. 1. Holds its options as a public member; fit() is const
/// and deterministic (the same points, weights and options give bit-identical
/// results).
class GmmEmFitter {
 public:
  GmmOptions options;

  GmmEmFitter() = default;
  explicit GmmEmFitter(GmmOptions opts) : options(std::move(opts)) {}

  /// Fits the mixture to the 3xN points (all weights 1).
  GmmFit fit(const Points3f& points) const { return fit_impl(points, nullptr); }

  /// Weighted fit: point n counts w_n times (w_n >= 0, positive sum). With
  /// integer weights this equals fitting the cloud with points repeated.
  GmmFit fit(const Points3f& points, const Eigen::VectorXf& point_weights) const {
    return fit_impl(points, &point_weights);
  }

 private:
  GmmFit fit_impl(const Points3f& points, const Eigen::VectorXf* point_weights) const {
    const GmmOptions& o = options;
    const char* what = "GmmEmFitter::fit";
    if (o.components < 1) {
      throw invalid_argument(std::string(what) + ": components (J) must be >= 1, found " + std::to_string(o.components));
    }
    if (!(o.reg_covar >= 0.0) || !std::isfinite(o.reg_covar)) {
      throw invalid_argument(std::string(what) + ": reg_covar must be finite and >= 0");
    }
    if (!(o.tol >= 0.0) || o.max_iter < 0 || o.max_reseeds < 0 || !(o.empty_mass_fraction >= 0.0) ||
        !(o.empty_mass_fraction < 1.0)) {
      throw invalid_argument(std::string(what) +
                             ": need tol >= 0, max_iter >= 0, max_reseeds >= 0 and empty_mass_fraction in [0, 1)");
    }
    const Eigen::Index J = o.components, N = points.cols();
    // Some component always holds at least 1/J of the mass; it must never count as empty.
    if (o.empty_mass_fraction * static_cast<double>(J) >= 1.0) {
      throw invalid_argument(std::string(what) + ": empty_mass_fraction must be below 1/J");
    }
    if (N < J) {
      throw invalid_argument(std::string(what) + ": J=" + std::to_string(J) +
                             " components need at least J points, found " + std::to_string(N));
    }
    require_finite_cloud(points, 1, what);
    Eigen::VectorXd w = Eigen::VectorXd::Ones(N);
    if (point_weights) {
      if (point_weights->size() != N) {
        throw invalid_argument(std::string(what) + ": " + std::to_string(point_weights->size()) +
                               " point weights for " + std::to_string(N) + " points");
      }
      if (!point_weights->allFinite() || (point_weights->array() < 0.0f).any()) {
        throw invalid_argument(std::string(what) + ": point weights must be finite and >= 0");
      }
      w = point_weights->cast<double>();
      const Eigen::Index positive = (w.array() > 0.0).count();
      if (positive < J) {
        throw invalid_argument(std::string(what) + ": J=" + std::to_string(J) +
                               " components need at least J points with positive weight, found " +
                               std::to_string(positive));
      }
    }
    if (o.init == GmmInit::Means && (o.initial_means.cols() != J || !o.initial_means.allFinite())) {
      throw invalid_argument(std::string(what) + ": GmmInit::Means needs " + std::to_string(J) +
                             " finite initial means, found " + std::to_string(o.initial_means.cols()) +
                             (o.initial_means.allFinite() ? "" : " (with NaN/Inf)"));
    }
    const double w_sum = w.sum();
    const Points3d X = points.cast<double>();

    // Initial means, then hard assignment to the nearest one (lowest id on ties).
    Eigen::Matrix3Xd seeds(3, J);
    if (o.init == GmmInit::Means) {
      seeds = o.initial_means;
    } else {
      const std::vector<Eigen::Index> ids = o.init == GmmInit::FarthestPoint
                                                ? detail::farthest_point_seeds(X, w, J)
                                                : detail::kmeanspp_seeds(X, w, J, o.seed);
      for (Eigen::Index j = 0; j < J; ++j) seeds.col(j) = X.col(ids[static_cast<std::size_t>(j)]);
    }
    Eigen::MatrixXd R = Eigen::MatrixXd::Zero(N, J);  // N x J inside, like scikit-learn
    Eigen::VectorXd badness(N);  // how badly each point is explained, for re-seeding
    for (Eigen::Index n = 0; n < N; ++n) {
      Eigen::Index best = 0;
      badness(n) = (seeds.colwise() - X.col(n)).colwise().squaredNorm().minCoeff(&best);
      R(n, best) = 1.0;
    }
    const detail::PointRows Xr = X.transpose();

    GmmFit out;
    GaussianMixture& mix = out.mixture;
    int reseeds_left = o.max_reseeds;
    m_step(Xr, w, w_sum, R, badness, mix, reseeds_left);

    double lower_bound = -std::numeric_limits<double>::infinity();
    Eigen::VectorXd log_density;
    for (int iter = 1; iter <= o.max_iter; ++iter) {
      const double previous = lower_bound;
      const detail::GmmFactors f = detail::factorise_mixture(mix, o.reg_covar, what);
      log_density = detail::e_step(mix, f, Xr, R);
      lower_bound = detail::weighted_mean(log_density, w, w_sum);
      const bool structure_changed = m_step(Xr, w, w_sum, R, -log_density, mix, reseeds_left);
      mix.iterations = iter;
      if (std::abs(lower_bound - previous) < o.tol) {
        mix.converged = true;
        break;
      }
      // A re-seed or drop changes the model: the next change is not a convergence signal.
      if (structure_changed) lower_bound = -std::numeric_limits<double>::infinity();
    }
    // Final E-step on the final parameters (scikit-learn's score and labels).
    const detail::GmmFactors f = detail::factorise_mixture(mix, o.reg_covar, what);
    log_density = detail::e_step(mix, f, Xr, R);
    mix.log_likelihood = detail::weighted_mean(log_density, w, w_sum);
    out.labels = detail::argmax_labels(R);
    out.responsibilities = R.transpose();
    return out;
  }

  /// M-step from responsibilities R (N x J). Empty components are re-seeded
  /// on the points with the largest `badness` (negative log-density, or
  /// squared distance to the nearest seed at init) or dropped. Returns true
  /// when it re-seeded or dropped a component.
  bool m_step(const detail::PointRows& X, const Eigen::VectorXd& w, double w_sum, const Eigen::MatrixXd& R,
              const Eigen::VectorXd& badness, GaussianMixture& mix, int& reseeds_left) const {
    const GmmOptions& o = options;
    const Eigen::Index J = R.cols(), N = X.rows();
    const Eigen::MatrixXd WR = R.array().colwise() * w.array();
    const Eigen::VectorXd mass = WR.colwise().sum().transpose();
    // scikit-learn adds 10·eps to every mass so that an empty component cannot divide by zero.
    const Eigen::VectorXd nk = mass.array() + 10.0 * std::numeric_limits<double>::epsilon();
    mix.means.resize(3, J);
    mix.covariances.resize(static_cast<std::size_t>(J));
    for (Eigen::Index j = 0; j < J; ++j) {
      const auto r = WR.col(j).array();
      for (int a = 0; a < 3; ++a) mix.means(a, j) = (r * X.col(a).array()).sum() / nk(j);
      const auto dx = X.col(0).array() - mix.means(0, j);
      const auto dy = X.col(1).array() - mix.means(1, j);
      const auto dz = X.col(2).array() - mix.means(2, j);
      Eigen::Matrix3d cov;
      cov(0, 0) = (r * dx * dx).sum();
      cov(0, 1) = cov(1, 0) = (r * dx * dy).sum();
      cov(0, 2) = cov(2, 0) = (r * dx * dz).sum();
      cov(1, 1) = (r * dy * dy).sum();
      cov(1, 2) = cov(2, 1) = (r * dy * dz).sum();
      cov(2, 2) = (r * dz * dz).sum();
      cov /= nk(j);
      cov.diagonal().array() += o.reg_covar;
      mix.covariances[static_cast<std::size_t>(j)] = cov;
    }
    mix.weights = nk / nk.sum();

    const double empty_mass = o.empty_mass_fraction * w_sum;
    std::vector<Eigen::Index> empty, full;
    for (Eigen::Index j = 0; j < J; ++j) (mass(j) <= empty_mass ? empty : full).push_back(j);
    if (empty.empty()) return false;

    // Mean covariance of the healthy components: a shape at the scene's scale.
    Eigen::Matrix3d shared = Eigen::Matrix3d::Zero();
    for (Eigen::Index j : full) shared += mix.covariances[static_cast<std::size_t>(j)];
    shared /= static_cast<double>(full.size());
    std::vector<char> used(static_cast<std::size_t>(N), 0);
    std::vector<Eigen::Index> drop;
    for (Eigen::Index j : empty) {
      if (o.empty_policy == EmptyComponentPolicy::Reseed && reseeds_left > 0) {
        Eigen::Index worst = -1;
        for (Eigen::Index n = 0; n < N; ++n) {
          if (w(n) <= 0.0 || used[static_cast<std::size_t>(n)]) continue;
          if (worst < 0 || badness(n) > badness(worst)) worst = n;
        }
        if (worst >= 0) {
          used[static_cast<std::size_t>(worst)] = 1;
          mix.means.col(j) = X.row(worst).transpose();
          mix.covariances[static_cast<std::size_t>(j)] = shared;
          mix.weights(j) = w(worst) / w_sum;  // one point's share
          --reseeds_left;
          ++mix.reseeded;
          continue;
        }
      }
      drop.push_back(j);
    }
    if (!drop.empty()) {
      const Eigen::Index kept = J - static_cast<Eigen::Index>(drop.size());
      Eigen::Matrix3Xd means(3, kept);
      Eigen::VectorXd weights(kept);
      std::vector<Eigen::Matrix3d> covs;
      Eigen::Index c = 0;
      for (Eigen::Index j = 0; j < J; ++j) {
        if (std::find(drop.begin(), drop.end(), j) != drop.end()) continue;
        means.col(c) = mix.means.col(j);
        weights(c) = mix.weights(j);
        covs.push_back(mix.covariances[static_cast<std::size_t>(j)]);
        ++c;
      }
      mix.means = means;
      mix.weights = weights;
      mix.covariances = covs;
      mix.dropped += static_cast<int>(drop.size());
    }
    mix.weights /= mix.weights.sum();
    return true;
  }
};

}  // namespace eadreg
