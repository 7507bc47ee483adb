// GMM EM fitter (eq. 1) and the bidirectional GMM filter (eq. 2).
#include <catch2/catch.hpp>

#include <sys/wait.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "eadreg/gmm/bgmm_filter.hpp"
#include "eadreg/gmm/em_fitter.hpp"

using namespace eadreg;

namespace {

struct TrueComponent {
  double weight;
  Eigen::Vector3d mean;
  Eigen::Matrix3d covariance;
};

// Samples N points from a known mixture (test-only randomness).
Points3f sample_mixture(const std::vector<TrueComponent>& comps, int n, std::uint64_t seed,
                        std::vector<int>* truth = nullptr) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<double> w;
  for (const auto& c : comps) w.push_back(c.weight);
  std::discrete_distribution<int> pick(w.begin(), w.end());
  Points3f pts(3, n);
  for (int i = 0; i < n; ++i) {
    const int c = pick(rng);
    if (truth) truth->push_back(c);
    const Eigen::Matrix3d L = comps[static_cast<std::size_t>(c)].covariance.llt().matrixL();
    const Eigen::Vector3d z(normal(rng), normal(rng), normal(rng));
    pts.col(i) = (comps[static_cast<std::size_t>(c)].mean + L * z).cast<float>();
  }
  return pts;
}

std::vector<TrueComponent> three_clusters() {
  Eigen::Matrix3d a, b, c;
  a << 4.0, 1.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.25;  // elongated, like a wall
  b << 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0;
  c << 0.5, 0.0, 0.2, 0.0, 2.0, 0.0, 0.2, 0.0, 0.5;
  return {{0.5, {0, 0, 0}, a}, {0.3, {25, 5, 0}, b}, {0.2, {5, 30, 3}, c}};
}

// Index of the fitted component nearest to a true mean.
Eigen::Index nearest_component(const GaussianMixture& m, const Eigen::Vector3d& mean) {
  Eigen::Index best = 0;
  (m.means.colwise() - mean).colwise().squaredNorm().minCoeff(&best);
  return best;
}

void check_recovers(const GaussianMixture& fit, const std::vector<TrueComponent>& truth) {
  REQUIRE(fit.size() == static_cast<Eigen::Index>(truth.size()));
  std::vector<int> used(truth.size(), 0);
  for (const auto& t : truth) {
    const Eigen::Index j = nearest_component(fit, t.mean);
    ++used[static_cast<std::size_t>(j)];
    CHECK((fit.means.col(j) - t.mean).norm() < 0.15);
    CHECK(std::abs(fit.weights(j) - t.weight) < 0.03);
    const double rel = (fit.covariances[static_cast<std::size_t>(j)] - t.covariance).norm() / t.covariance.norm();
    CHECK(rel < 0.12);
  }
  for (int u : used) CHECK(u == 1);  // one fitted component per true one
}

bool is_spd(const Eigen::Matrix3d& m) {
  Eigen::LLT<Eigen::Matrix3d> llt(m);
  return llt.info() == Eigen::Success && m.isApprox(m.transpose());
}

std::filesystem::path temp_path(const std::string& stem) {
  const auto ticks = std::chrono::steady_clock::now().time_since_epoch().count();
  return std::filesystem::temp_directory_path() / (stem + "_" + std::to_string(ticks) + ".txt");
}

struct SklearnResult {
  bool available = false;
  double score = 0, lower_bound = 0;
  int n_iter = 0;
  bool converged = false;
  Eigen::VectorXd weights;
  Eigen::Matrix3Xd means;
  std::vector<Eigen::Matrix3d> covariances;
};

// Runs tests/python/gmm_sklearn.py; available = false when sklearn is missing.
SklearnResult run_sklearn(const Points3f& pts, const Eigen::Matrix3Xd& means_init, int max_iter, double tol,
                          double reg_covar) {
  const auto in = temp_path("eadreg_gmm_in"), out = temp_path("eadreg_gmm_out");
  {
    std::ofstream f(in);
    f.precision(17);
    f << pts.cols() << ' ' << means_init.cols() << ' ' << max_iter << ' ' << tol << ' ' << reg_covar << '\n';
    for (Eigen::Index i = 0; i < pts.cols(); ++i)
      f << double(pts(0, i)) << ' ' << double(pts(1, i)) << ' ' << double(pts(2, i)) << '\n';
    for (Eigen::Index j = 0; j < means_init.cols(); ++j)
      f << means_init(0, j) << ' ' << means_init(1, j) << ' ' << means_init(2, j) << '\n';
  }
  const std::string script = std::string(EADREG_SOURCE_DIR) + "/tests/python/gmm_sklearn.py";
  const std::string cmd = std::string("\"") + EADREG_PYTHON + "\" \"" + script + "\" \"" + in.string() + "\" \"" +
                          out.string() + "\"";
  const int status = std::system(cmd.c_str());
  std::filesystem::remove(in);
  SklearnResult r;
  if (status != -1 && WIFEXITED(status) && WEXITSTATUS(status) == 3) return r;  // no sklearn
  REQUIRE(status != -1);
  REQUIRE(WIFEXITED(status));
  REQUIRE(WEXITSTATUS(status) == 0);
  std::ifstream f(out);
  REQUIRE(f.good());
  const Eigen::Index J = means_init.cols();
  int converged = 0;
  f >> r.score >> r.lower_bound >> r.n_iter >> converged;
  r.converged = converged != 0;
  r.weights.resize(J);
  r.means.resize(3, J);
  r.covariances.resize(static_cast<std::size_t>(J));
  for (Eigen::Index j = 0; j < J; ++j) f >> r.weights(j);
  for (Eigen::Index j = 0; j < J; ++j) f >> r.means(0, j) >> r.means(1, j) >> r.means(2, j);
  for (auto& c : r.covariances)
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) f >> c(a, b);
  REQUIRE(!f.fail());
  f.close();
  std::filesystem::remove(out);
  r.available = true;
  return r;
}

}  // namespace

TEST_CASE("GMM EM recovers the parameters of a known mixture", "[gmm]") {
  const auto truth = three_clusters();
  const Points3f pts = sample_mixture(truth, 4000, 7);

  SECTION("farthest-point seeds") {
    GmmOptions o;
    o.components = 3;
    const GmmFit fit = GmmEmFitter(o).fit(pts);
    CHECK(fit.mixture.converged);
    CHECK(fit.mixture.iterations >= 2);
    check_recovers(fit.mixture, truth);
  }
  SECTION("k-means++ seeds, several seeds") {
    for (std::uint64_t seed : {1u, 2u, 3u}) {
      GmmOptions o;
      o.components = 3;
      o.init = GmmInit::KMeansPlusPlus;
      o.seed = seed;
      o.tol = 1e-6;
      check_recovers(GmmEmFitter(o).fit(pts).mixture, truth);
    }
  }
}

TEST_CASE("GMM EM outputs are consistent and deterministic", "[gmm]") {
  const Points3f pts = sample_mixture(three_clusters(), 500, 11);
  GmmOptions o;
  o.components = 5;
  o.init = GmmInit::KMeansPlusPlus;
  o.seed = 42;
  const GmmFit a = GmmEmFitter(o).fit(pts);
  const GmmFit b = GmmEmFitter(o).fit(pts);
  // Bit-identical for the same input and seed.
  CHECK(a.mixture.log_likelihood == b.mixture.log_likelihood);
  CHECK(a.mixture.means == b.mixture.means);
  CHECK(a.labels == b.labels);

  const GaussianMixture& m = a.mixture;
  REQUIRE(m.size() == 5);
  CHECK(std::abs(m.weights.sum() - 1.0) < 1e-12);
  for (const auto& c : m.covariances) CHECK(is_spd(c));
  // Responsibilities are J x N, columns sum to one, labels are their argmax.
  REQUIRE(a.responsibilities.rows() == 5);
  REQUIRE(a.responsibilities.cols() == pts.cols());
  CHECK((a.responsibilities.colwise().sum().array() - 1.0).abs().maxCoeff() < 1e-12);
  for (Eigen::Index n = 0; n < pts.cols(); ++n) {
    Eigen::Index best = 0;
    a.responsibilities.col(n).maxCoeff(&best);
    CHECK(a.labels[static_cast<std::size_t>(n)] == best);
  }
  // Evaluating the fitted mixture again gives the reported score.
  const GmmEvaluation e = evaluate_mixture(m, pts);
  CHECK(e.mean_log_likelihood == Approx(m.log_likelihood).epsilon(1e-12));
  CHECK(e.labels == a.labels);

  // A different seed starts elsewhere (the fit may land in the same optimum).
  o.seed = 43;
  const GmmFit c = GmmEmFitter(o).fit(pts);
  CHECK(std::isfinite(c.mixture.log_likelihood));
}

TEST_CASE("GMM EM matches scikit-learn's GaussianMixture", "[gmm][external]") {
  // Four overlapping clusters, so that EM needs a real trajectory.
  Eigen::Matrix3d a = Eigen::Matrix3d::Identity() * 2.0, b, c, d;
  b << 3.0, 0.8, 0.0, 0.8, 1.0, 0.1, 0.0, 0.1, 0.3;
  c << 0.5, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 4.0;
  d << 6.0, 0.0, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 0.2;
  const std::vector<TrueComponent> truth = {
      {0.3, {0, 0, 0}, a}, {0.3, {4, 1, 0}, b}, {0.2, {1, 5, 1}, c}, {0.2, {6, 6, -1}, d}};
  const Points3f pts = sample_mixture(truth, 400, 123);
  Eigen::Matrix3Xd means_init(3, 4);
  means_init << 1, 3, 0, 5, 1, 0, 4, 5, 0, 0, 0, 0;

  struct Case {
    int max_iter;
    double tol;
  };
  for (const Case cs : {Case{25, 0.0}, Case{100, 1e-3}, Case{200, 1e-8}}) {
    const SklearnResult ref = run_sklearn(pts, means_init, cs.max_iter, cs.tol, 1e-6);
    if (!ref.available) {
      WARN("scikit-learn cannot be imported by " << EADREG_PYTHON << "; skipping the comparison");
      return;
    }
    GmmOptions o;
    o.components = 4;
    o.init = GmmInit::Means;
    o.initial_means = means_init;
    o.max_iter = cs.max_iter;
    o.tol = cs.tol;
    const GaussianMixture m = GmmEmFitter(o).fit(pts).mixture;
    INFO("max_iter " << cs.max_iter << " tol " << cs.tol);
    CHECK(m.iterations == ref.n_iter);
    CHECK(m.converged == ref.converged);
    CHECK(std::abs(m.log_likelihood - ref.score) <= 1e-6 * std::abs(ref.score));
    for (Eigen::Index j = 0; j < 4; ++j) {
      CHECK(std::abs(m.weights(j) - ref.weights(j)) < 1e-6);
      CHECK((m.means.col(j) - ref.means.col(j)).norm() < 1e-6);
      CHECK((m.covariances[static_cast<std::size_t>(j)] - ref.covariances[static_cast<std::size_t>(j)]).norm() < 1e-6);
    }
  }
}

TEST_CASE("GMM EM per-point weights equal repeated points", "[gmm]") {
  const Points3f base = sample_mixture(three_clusters(), 200, 5);
  Eigen::VectorXf w(base.cols());
  std::vector<int> reps;
  Points3f repeated(3, 0);
  for (Eigen::Index i = 0; i < base.cols(); ++i) {
    const int r = 1 + static_cast<int>(i % 3);
    w(i) = static_cast<float>(r);
    repeated.conservativeResize(3, repeated.cols() + r);
    for (int k = 0; k < r; ++k) repeated.col(repeated.cols() - 1 - k) = base.col(i);
  }
  GmmOptions o;
  o.components = 3;
  o.init = GmmInit::Means;
  o.initial_means = base.leftCols(3).cast<double>();
  o.initial_means.col(1) = Eigen::Vector3d(25, 5, 0);
  o.initial_means.col(2) = Eigen::Vector3d(5, 30, 3);
  o.tol = 0.0;
  o.max_iter = 30;
  const GmmFit weighted = GmmEmFitter(o).fit(base, w);
  const GmmFit plain = GmmEmFitter(o).fit(repeated);
  CHECK(weighted.mixture.log_likelihood == Approx(plain.mixture.log_likelihood).epsilon(1e-10));
  CHECK((weighted.mixture.means - plain.mixture.means).norm() < 1e-8);
  CHECK((weighted.mixture.weights - plain.mixture.weights).norm() < 1e-10);

  // Zero weights: those points do not move the fit (a far outlier with weight 0).
  Points3f with_outlier(3, base.cols() + 1);
  with_outlier << base, Eigen::Vector3f(1000, 1000, 1000);
  Eigen::VectorXf w0 = Eigen::VectorXf::Ones(with_outlier.cols());
  w0(base.cols()) = 0.0f;
  o.initial_means = plain.mixture.means;
  const GmmFit a = GmmEmFitter(o).fit(base);
  const GmmFit b = GmmEmFitter(o).fit(with_outlier, w0);
  CHECK((a.mixture.means - b.mixture.means).norm() < 1e-9);
  CHECK(b.mixture.log_likelihood == Approx(a.mixture.log_likelihood).epsilon(1e-10));
}

TEST_CASE("GMM EM stays positive definite on collinear and coplanar clusters", "[gmm]") {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<float> u(-5.0f, 5.0f);
  Points3f pts(3, 300);
  for (int i = 0; i < 150; ++i) pts.col(i) = Eigen::Vector3f(u(rng), u(rng), 0.0f);               // ground plane
  for (int i = 150; i < 300; ++i) pts.col(i) = Eigen::Vector3f(20.0f, 3.0f, 2.0f + u(rng) * 0.5f);  // a pole
  SECTION("default regularisation") {
    GmmOptions o;
    o.components = 2;
    const GmmFit fit = GmmEmFitter(o).fit(pts);
    REQUIRE(fit.mixture.size() == 2);
    for (const auto& c : fit.mixture.covariances) {
      CHECK(is_spd(c));
      CHECK(Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(c).eigenvalues().minCoeff() >= 1e-6 * 0.999);  // reg_covar floor
    }
    CHECK(std::isfinite(fit.mixture.log_likelihood));
    // The pole and the plane are separated exactly.
    for (int i = 0; i < 150; ++i) CHECK(fit.labels[static_cast<std::size_t>(i)] == fit.labels[0]);
    for (int i = 150; i < 300; ++i) CHECK(fit.labels[static_cast<std::size_t>(i)] != fit.labels[0]);
  }
  SECTION("reg_covar = 0 falls back to jitter instead of failing") {
    GmmOptions o;
    o.components = 2;
    o.reg_covar = 0.0;
    const GmmFit fit = GmmEmFitter(o).fit(pts);
    CHECK(fit.mixture.covariance_repairs > 0);
    for (const auto& c : fit.mixture.covariances) CHECK(is_spd(c));
    CHECK(std::isfinite(fit.mixture.log_likelihood));
  }
}

TEST_CASE("GMM EM handles components that become empty", "[gmm]") {
  const Points3f pts = sample_mixture(three_clusters(), 4000, 9);
  GmmOptions o;
  o.components = 4;
  o.init = GmmInit::Means;
  o.initial_means.resize(3, 4);
  o.initial_means << 0, 25, 5, 1e4, 0, 5, 30, 1e4, 0, 0, 3, 1e4;  // the last mean is far from every point
  SECTION("re-seed on the worst-explained point") {
    const GmmFit fit = GmmEmFitter(o).fit(pts);
    REQUIRE(fit.mixture.size() == 4);
    CHECK(fit.mixture.reseeded >= 1);
    CHECK(fit.mixture.dropped == 0);
    CHECK((fit.mixture.weights.array() > 1e-4).all());
    CHECK(fit.mixture.means.cwiseAbs().maxCoeff() < 100.0);  // nothing left near 1e4
    CHECK(std::isfinite(fit.mixture.log_likelihood));
  }
  SECTION("drop") {
    o.empty_policy = EmptyComponentPolicy::Drop;
    const GmmFit fit = GmmEmFitter(o).fit(pts);
    REQUIRE(fit.mixture.size() == 3);
    CHECK(fit.mixture.dropped == 1);
    CHECK(fit.responsibilities.rows() == 3);
    for (int l : fit.labels) CHECK((l >= 0 && l < 3));
    check_recovers(fit.mixture, three_clusters());
  }
  SECTION("re-seed budget exhausted: drop") {
    o.max_reseeds = 0;
    const GmmFit fit = GmmEmFitter(o).fit(pts);
    CHECK(fit.mixture.size() == 3);
    CHECK(fit.mixture.dropped == 1);
  }
}

TEST_CASE("GMM EM on duplicate points", "[gmm][bad-input]") {
  SECTION("three sites, each repeated") {
    Points3f pts(3, 150);
    const Eigen::Vector3f sites[3] = {{0, 0, 0}, {10, 0, 0}, {0, 10, 5}};
    for (int i = 0; i < 150; ++i) pts.col(i) = sites[i % 3];
    GmmOptions o;
    o.components = 3;
    const GmmFit fit = GmmEmFitter(o).fit(pts);
    REQUIRE(fit.mixture.size() == 3);
    for (const auto& s : sites) {
      const Eigen::Index j = nearest_component(fit.mixture, s.cast<double>());
      CHECK((fit.mixture.means.col(j) - s.cast<double>()).norm() < 1e-9);
      CHECK(fit.mixture.weights(j) == Approx(1.0 / 3.0).epsilon(1e-9));
      CHECK((fit.mixture.covariances[static_cast<std::size_t>(j)] - 1e-6 * Eigen::Matrix3d::Identity()).norm() < 1e-12);
    }
  }
  SECTION("all points identical, more components than sites") {
    Points3f pts = Eigen::Vector3f(1, 2, 3).replicate(1, 20);
    for (GmmInit init : {GmmInit::FarthestPoint, GmmInit::KMeansPlusPlus}) {
      GmmOptions o;
      o.components = 4;
      o.init = init;
      const GmmFit fit = GmmEmFitter(o).fit(pts);
      REQUIRE(fit.mixture.size() >= 1);
      CHECK(std::abs(fit.mixture.weights.sum() - 1.0) < 1e-12);
      CHECK(std::isfinite(fit.mixture.log_likelihood));
      for (Eigen::Index j = 0; j < fit.mixture.size(); ++j)
        CHECK((fit.mixture.means.col(j) - Eigen::Vector3d(1, 2, 3)).norm() < 1e-6);
    }
  }
}

TEST_CASE("GMM EM rejects bad input", "[gmm][bad-input]") {
  const Points3f pts = sample_mixture(three_clusters(), 50, 1);
  GmmOptions o;
  SECTION("J larger than the number of points") {
    o.components = 8;
    CHECK_THROWS_AS(GmmEmFitter(o).fit(pts.leftCols(5)), invalid_argument);
    CHECK_THROWS_WITH(GmmEmFitter(o).fit(pts.leftCols(5)), Catch::Contains("at least J points"));
    o.components = 5;
    CHECK_NOTHROW(GmmEmFitter(o).fit(pts.leftCols(5)));
  }
  SECTION("empty cloud") { CHECK_THROWS_AS(GmmEmFitter(o).fit(Points3f(3, 0)), invalid_argument); }
  SECTION("NaN and Inf coordinates") {
    Points3f bad = pts;
    bad(1, 7) = std::numeric_limits<float>::quiet_NaN();
    CHECK_THROWS_AS(GmmEmFitter(o).fit(bad), invalid_argument);
    bad(1, 7) = std::numeric_limits<float>::infinity();
    CHECK_THROWS_AS(GmmEmFitter(o).fit(bad), invalid_argument);
  }
  SECTION("bad options") {
    o.components = 0;
    CHECK_THROWS_AS(GmmEmFitter(o).fit(pts), invalid_argument);
    o.components = 3;
    o.reg_covar = -1.0;
    CHECK_THROWS_AS(GmmEmFitter(o).fit(pts), invalid_argument);
    o.reg_covar = 1e-6;
    o.tol = -1.0;
    CHECK_THROWS_AS(GmmEmFitter(o).fit(pts), invalid_argument);
    o.tol = 1e-3;
    o.empty_mass_fraction = 0.5;  // J = 3: every component could count as empty
    CHECK_THROWS_AS(GmmEmFitter(o).fit(pts), invalid_argument);
    o.empty_mass_fraction = 1e-6;
    o.init = GmmInit::Means;
    o.initial_means = Eigen::Matrix3Xd::Zero(3, 2);  // J = 3
    CHECK_THROWS_AS(GmmEmFitter(o).fit(pts), invalid_argument);
    o.initial_means = Eigen::Matrix3Xd::Zero(3, 3);
    o.initial_means(0, 0) = std::numeric_limits<double>::quiet_NaN();
    CHECK_THROWS_AS(GmmEmFitter(o).fit(pts), invalid_argument);
  }
  SECTION("bad weights") {
    o.components = 3;
    CHECK_THROWS_AS(GmmEmFitter(o).fit(pts, Eigen::VectorXf::Ones(49)), invalid_argument);
    Eigen::VectorXf w = Eigen::VectorXf::Ones(50);
    w(3) = -1.0f;
    CHECK_THROWS_AS(GmmEmFitter(o).fit(pts, w), invalid_argument);
    w(3) = std::numeric_limits<float>::quiet_NaN();
    CHECK_THROWS_AS(GmmEmFitter(o).fit(pts, w), invalid_argument);
    w = Eigen::VectorXf::Zero(50);
    w(0) = w(1) = 1.0f;  // two positive weights for three components
    CHECK_THROWS_AS(GmmEmFitter(o).fit(pts, w), invalid_argument);
  }
  SECTION("malformed mixture for evaluate_mixture") {
    GaussianMixture m;
    CHECK_THROWS_AS(evaluate_mixture(m, pts), invalid_argument);
  }
}

// ---------------------------------------------------------------------------
// Bidirectional GMM filter (eq. 2)

namespace {

GaussianMixture mixture_at(const std::vector<Eigen::Vector3d>& means, double variance = 1.0) {
  GaussianMixture m;
  const auto J = static_cast<Eigen::Index>(means.size());
  m.means.resize(3, J);
  m.weights = Eigen::VectorXd::Constant(J, 1.0 / static_cast<double>(J));
  for (Eigen::Index j = 0; j < J; ++j) {
    m.means.col(j) = means[static_cast<std::size_t>(j)];
    m.covariances.push_back(variance * Eigen::Matrix3d::Identity());
  }
  return m;
}

// Eq. 2 by sorting, independent of the library's rank counting.
std::vector<bool> brute_force_kept(const Eigen::MatrixXd& d /* this side x other side */, int k) {
  std::vector<bool> kept(static_cast<std::size_t>(d.rows()));
  for (Eigen::Index i = 0; i < d.rows(); ++i) {
    std::vector<std::pair<double, Eigen::Index>> row;
    for (Eigen::Index j = 0; j < d.cols(); ++j) row.push_back({d(i, j), j});
    const Eigen::Index j = std::min_element(row.begin(), row.end())->second;  // N_1
    std::vector<std::pair<double, Eigen::Index>> col;
    for (Eigen::Index s = 0; s < d.rows(); ++s) col.push_back({d(s, j), s});
    std::sort(col.begin(), col.end());
    bool in = false;
    for (int r = 0; r < k && r < static_cast<int>(col.size()); ++r) in = in || col[static_cast<std::size_t>(r)].second == i;
    kept[static_cast<std::size_t>(i)] = in;
  }
  return kept;
}

}  // namespace

TEST_CASE("BGMM eq. 2 on hand-made mixtures", "[bgmm]") {
  const GaussianMixture target = mixture_at({{0, 0, 0}, {10, 0, 0}, {20, 0, 0}, {-60, 0, 0}});
  const GaussianMixture source = mixture_at({{0.1, 0, 0}, {10.1, 0, 0}, {20.1, 0, 0}, {50, 0, 0}});
  // Source 3 (x=50): N_1 is target 2, whose sources by distance are 2, 1, 0, 3.
  // Target 3 (x=-60): N_1 is source 0, whose targets by distance are 0, 1, 2, 3.
  for (int k : {1, 2, 3}) {
    const auto sel = bgmm_select_components(source, target, k);
    CHECK(sel.source_kept == std::vector<bool>{true, true, true, false});
    CHECK(sel.target_kept == std::vector<bool>{true, true, true, false});
    CHECK(sel.nearest_target_of_source == std::vector<int>{0, 1, 2, 2});
    CHECK(sel.nearest_source_of_target == std::vector<int>{0, 1, 2, 0});
  }
  const auto all = bgmm_select_components(source, target, 4);
  CHECK(all.source_kept == std::vector<bool>(4, true));
  CHECK(all.target_kept == std::vector<bool>(4, true));
  CHECK(all.distances(3, 2) == Approx(30.0));
}

TEST_CASE("BGMM selection matches a brute-force eq. 2", "[bgmm]") {
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> u(-30.0, 30.0);
  for (int trial = 0; trial < 50; ++trial) {
    std::vector<Eigen::Vector3d> ms, mt;
    const int Js = 2 + trial % 9, Jt = 1 + (trial * 7) % 10;
    for (int i = 0; i < Js; ++i) ms.emplace_back(u(rng), u(rng), u(rng) * 0.1);
    for (int j = 0; j < Jt; ++j) mt.emplace_back(u(rng), u(rng), u(rng) * 0.1);
    const GaussianMixture s = mixture_at(ms), t = mixture_at(mt);
    for (int k = 1; k <= 9; ++k) {
      const auto sel = bgmm_select_components(s, t, k);
      REQUIRE(sel.distances.rows() == Js);
      CHECK(sel.source_kept == brute_force_kept(sel.distances, k));
      CHECK(sel.target_kept == brute_force_kept(sel.distances.transpose(), k));
      // The globally closest pair always survives, so no side is ever emptied.
      CHECK(std::count(sel.source_kept.begin(), sel.source_kept.end(), true) >= 1);
      CHECK(std::count(sel.target_kept.begin(), sel.target_kept.end(), true) >= 1);
    }
  }
}

TEST_CASE("BGMM with a transform guess", "[bgmm]") {
  // Target = source moved by a large motion, plus one extra source component.
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = Eigen::AngleAxisd(1.2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.topRightCorner<3, 1>() = Eigen::Vector3d(30, -12, 1);
  const std::vector<Eigen::Vector3d> base = {{0, 0, 0}, {12, 0, 0}, {0, 15, 0}, {-9, -7, 2}, {20, 20, 0}};
  std::vector<Eigen::Vector3d> moved;
  for (const auto& p : base) moved.push_back(T.topLeftCorner<3, 3>() * p + T.topRightCorner<3, 1>());
  std::vector<Eigen::Vector3d> with_extra = base;
  with_extra.push_back({-40, 35, 0});
  const GaussianMixture source = mixture_at(with_extra), target = mixture_at(moved);
  const auto guided = bgmm_select_components(source, target, 1, MeanDistance{}, T);
  CHECK(guided.source_kept == std::vector<bool>{true, true, true, true, true, false});
  CHECK(guided.target_kept == std::vector<bool>(5, true));
  for (int i = 0; i < 5; ++i) CHECK(guided.nearest_target_of_source[static_cast<std::size_t>(i)] == i);
  // Without the guess the frames are 30 m apart and the mutual test breaks the true pairs.
  const auto blind = bgmm_select_components(source, target, 1);
  int true_pairs = 0;
  for (int i = 0; i < 5; ++i) true_pairs += blind.nearest_target_of_source[static_cast<std::size_t>(i)] == i;
  CHECK(true_pairs < 5);
}

TEST_CASE("Bhattacharyya component distance", "[bgmm]") {
  const BhattacharyyaDistance bd;
  Eigen::Matrix3d a, b;
  a << 4, 1, 0, 1, 2, 0, 0, 0, 0.5;
  b << 1, 0, 0, 0, 3, 0.5, 0, 0.5, 1;
  const Eigen::Vector3d ma(1, 2, 3), mb(-2, 0, 4);
  CHECK(bd(ma, a, ma, a) == Approx(0.0).margin(1e-12));
  CHECK(bd(ma, a, mb, b) == Approx(bd(mb, b, ma, a)).epsilon(1e-12));
  // Equal covariances: 1/8 Mahalanobis².
  const Eigen::Vector3d d = ma - mb;
  CHECK(bd(ma, a, mb, a) == Approx(0.125 * d.dot(a.inverse() * d)).epsilon(1e-12));
  // Equal means: the log-determinant term only.
  const double expected = 0.5 * std::log((0.5 * (a + b)).determinant() / std::sqrt(a.determinant() * b.determinant()));
  CHECK(bd(ma, a, ma, b) == Approx(expected).epsilon(1e-12));
  CHECK_THROWS_AS(bd(ma, -a, mb, b), invalid_argument);

  // Shape decides where the means tie: a wall-like source component matches the
  // target component with the same orientation, not the lower id.
  GaussianMixture s = mixture_at({{0, 0, 0}}), t = mixture_at({{2, 0, 0}, {-2, 0, 0}});
  s.covariances[0] = Eigen::Vector3d(9, 0.1, 1).asDiagonal();
  t.covariances[0] = Eigen::Vector3d(0.1, 9, 1).asDiagonal();
  t.covariances[1] = Eigen::Vector3d(9, 0.1, 1).asDiagonal();
  CHECK(bgmm_select_components(s, t, 1, MeanDistance{}).nearest_target_of_source[0] == 0);
  CHECK(bgmm_select_components(s, t, 1, BhattacharyyaDistance{}).nearest_target_of_source[0] == 1);
}

TEST_CASE("BGMM filter drops the points of an unmatched cluster", "[bgmm]") {
  const auto truth = three_clusters();
  std::vector<int> source_truth;
  auto source_parts = truth;
  source_parts.push_back({0.25, {60, 60, 0}, Eigen::Matrix3d::Identity()});  // seen in the source only
  const Points3f source = sample_mixture(source_parts, 800, 21, &source_truth);
  const Points3f target = sample_mixture(truth, 700, 22);
  BgmmFilter<> f;
  f.fitter.options.components = 4;
  f.k = 3;
  const OutlierFilterResult r = f.filter(source, target);
  REQUIRE(r.source_mask.size() == static_cast<std::size_t>(source.cols()));
  REQUIRE(r.target_mask.size() == static_cast<std::size_t>(target.cols()));
  for (std::size_t n = 0; n < source_truth.size(); ++n) CHECK(r.source_mask[n] == (source_truth[n] != 3));
  CHECK(r.kept_target_points() == target.cols());
  CHECK(r.kept_source_components.size() == 3);
  CHECK(r.kept_target_components.size() == 4);
  CHECK(r.source_gmm.mixture.size() == 4);
  // The masks follow the labels: a point is kept exactly when its component is.
  for (std::size_t n = 0; n < r.source_mask.size(); ++n) {
    const int l = r.source_gmm.labels[n];
    const bool kept = std::find(r.kept_source_components.begin(), r.kept_source_components.end(), l) !=
                      r.kept_source_components.end();
    CHECK(r.source_mask[n] == kept);
  }
  // The shape-aware distance reaches the same decision here.
  BgmmFilter<BhattacharyyaDistance> fb;
  fb.fitter.options.components = 4;
  const OutlierFilterResult rb = fb.filter(source, target);
  CHECK(rb.source_mask == r.source_mask);
}

TEST_CASE("NullOutlierFilter keeps everything", "[bgmm]") {
  const Points3f a = sample_mixture(three_clusters(), 40, 1), b = sample_mixture(three_clusters(), 30, 2);
  const OutlierFilterResult r = NullOutlierFilter{}.filter(a, b);
  CHECK(r.source_mask == std::vector<bool>(40, true));
  CHECK(r.target_mask == std::vector<bool>(30, true));
  CHECK(r.kept_source_components.empty());
  CHECK(r.source_gmm.mixture.size() == 0);
  Points3f bad = a;
  bad(0, 0) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS(NullOutlierFilter{}.filter(bad, b), invalid_argument);
  CHECK_THROWS_AS(NullOutlierFilter{}.filter(a, Points3f(3, 0)), invalid_argument);
}

TEST_CASE("BGMM filter rejects bad input", "[bgmm][bad-input]") {
  const GaussianMixture s = mixture_at({{0, 0, 0}, {5, 0, 0}}), t = mixture_at({{0, 1, 0}});
  CHECK_THROWS_AS(bgmm_select_components(s, t, 0), invalid_argument);
  Transform scaled = Transform::Identity() * 2.0;
  scaled(3, 3) = 1.0;
  CHECK_THROWS_AS(bgmm_select_components(s, t, 1, MeanDistance{}, scaled), invalid_argument);
  Transform nan = Transform::Identity();
  nan(0, 3) = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(bgmm_select_components(s, t, 1, MeanDistance{}, nan), invalid_argument);
  CHECK_THROWS_AS(bgmm_select_components(s, GaussianMixture{}, 1), invalid_argument);

  const Points3f pts = sample_mixture(three_clusters(), 60, 4);
  BgmmFilter<> f;
  f.fitter.options.components = 3;
  GmmFit a = f.fitter.fit(pts), b = f.fitter.fit(pts);
  b.labels[5] = 7;  // not a component id
  CHECK_THROWS_AS(f.filter_fits(a, b), invalid_argument);
  b.labels.clear();
  CHECK_THROWS_AS(f.filter_fits(a, b), invalid_argument);
  // Fewer points than components, NaN points, empty clouds.
  f.fitter.options.components = 8;
  CHECK_THROWS_AS(f.filter(pts.leftCols(4), pts), invalid_argument);
  Points3f bad = pts;
  bad(2, 3) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS(f.filter(pts, bad), invalid_argument);
  CHECK_THROWS_AS(f.filter(Points3f(3, 0), pts), invalid_argument);
}
