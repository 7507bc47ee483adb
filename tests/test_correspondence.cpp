// Top-K candidates and per-candidate feature tensors (eq. 3-5, 11-12).
#include <catch2/catch.hpp>

#include <sys/wait.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <string>
#include <random>
#include <utility>
#include <vector>

#include "eadreg/correspondence/candidates.hpp"
#include "eadreg/correspondence/features.hpp"
#include "eadreg/correspondence/geometric_consistency.hpp"

using namespace eadreg;

namespace {

Descriptors random_descriptors(Eigen::Index d, Eigen::Index n, std::uint64_t seed, bool non_negative = true) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(non_negative ? 0.0f : -1.0f, 1.0f);
  Descriptors out(d, n);
  for (Eigen::Index j = 0; j < n; ++j)
    for (Eigen::Index i = 0; i < d; ++i) out(i, j) = u(rng);
  return out;
}

Points3f random_points(Eigen::Index n, std::uint64_t seed, float extent = 40.0f) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(-extent, extent);
  Points3f out(3, n);
  for (Eigen::Index j = 0; j < n; ++j) out.col(j) = Eigen::Vector3f(u(rng), u(rng), 0.1f * u(rng));
  return out;
}

Eigen::VectorXf random_uncertainties(Eigen::Index n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(0.001f, 2.0f);
  Eigen::VectorXf out(n);
  for (Eigen::Index j = 0; j < n; ++j) out(j) = u(rng);
  return out;
}

std::vector<bool> random_mask(std::size_t n, double keep, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::bernoulli_distribution b(keep);
  std::vector<bool> m(n);
  for (std::size_t i = 0; i < n; ++i) m[i] = b(rng);
  return m;
}

// Squared L2 distances from one column to every column of another matrix, in double.
std::vector<std::pair<double, std::uint32_t>> sorted_distances(const Eigen::VectorXf& q, const Eigen::MatrixXf& refs,
                                                                const std::vector<bool>* mask = nullptr) {
  std::vector<std::pair<double, std::uint32_t>> d;
  for (Eigen::Index j = 0; j < refs.cols(); ++j) {
    if (mask && !(*mask)[static_cast<std::size_t>(j)]) continue;
    d.push_back({(q.cast<double>() - refs.col(j).cast<double>()).squaredNorm(), static_cast<std::uint32_t>(j)});
  }
  std::sort(d.begin(), d.end());
  return d;
}

double cosine(const Eigen::VectorXf& a, const Eigen::VectorXf& b) {
  const double na = std::max(a.cast<double>().norm(), 1e-12), nb = std::max(b.cast<double>().norm(), 1e-12);
  return a.cast<double>().dot(b.cast<double>()) / (na * nb);
}

}  // namespace

TEST_CASE("mask_indices lists the kept ids", "[candidates]") {
  CHECK(mask_indices({true, false, false, true, true}) == std::vector<std::uint32_t>{0, 3, 4});
  CHECK(mask_indices({false, false}).empty());
}

TEST_CASE("descriptor candidates match brute force on the kept points", "[candidates]") {
  const Descriptors src = random_descriptors(33, 60, 1), tgt = random_descriptors(33, 50, 2);
  const auto sm = random_mask(60, 0.7, 3), tm = random_mask(50, 0.6, 4);
  const std::size_t K = 8;
  const Candidates c = descriptor_candidates(src, tgt, K, sm, tm);
  CHECK(c.source_indices == mask_indices(sm));
  CHECK(c.kept_target_indices == mask_indices(tm));
  REQUIRE(c.k() == 8);
  REQUIRE(c.size() == static_cast<Eigen::Index>(mask_indices(sm).size()));
  for (Eigen::Index i = 0; i < c.size(); ++i) {
    const auto ref = sorted_distances(src.col(c.source_indices[static_cast<std::size_t>(i)]), tgt, &tm);
    for (Eigen::Index k = 0; k < c.k(); ++k) {
      const std::uint32_t t = c.target_indices(k, i);
      CHECK(tm[t]);  // only kept targets
      // By distance, not index (ties): the k-th candidate is as far as the k-th true neighbour.
      CHECK(c.squared_distances(k, i) == Approx(ref[static_cast<std::size_t>(k)].first).epsilon(1e-4));
      CHECK(c.squared_distances(k, i) ==
            Approx((src.col(c.source_indices[static_cast<std::size_t>(i)]) - tgt.col(t)).squaredNorm()).epsilon(1e-4));
      if (k > 0) CHECK(c.squared_distances(k, i) >= c.squared_distances(k - 1, i));
    }
  }
}

TEST_CASE("descriptor candidates find planted matches, and without masks use every point", "[candidates]") {
  const Descriptors tgt = random_descriptors(33, 40, 5);
  std::vector<int> perm(40);
  for (int i = 0; i < 40; ++i) perm[static_cast<std::size_t>(i)] = (i * 7 + 3) % 40;
  Descriptors src(33, 40);
  const Descriptors noise = random_descriptors(33, 40, 6, false) * 1e-3f;
  for (int i = 0; i < 40; ++i) src.col(i) = tgt.col(perm[static_cast<std::size_t>(i)]) + noise.col(i);
  const Candidates c = descriptor_candidates(src, tgt, 3);
  REQUIRE(c.size() == 40);
  CHECK(c.kept_target_indices.size() == 40);
  for (int i = 0; i < 40; ++i) CHECK(c.target_indices(0, i) == static_cast<std::uint32_t>(perm[static_cast<std::size_t>(i)]));
  // Masking out the true match makes it disappear from the candidates.
  std::vector<bool> tm(40, true);
  tm[static_cast<std::size_t>(perm[0])] = false;
  const Candidates m = descriptor_candidates(src, tgt, 3, std::vector<bool>(40, true), tm);
  for (Eigen::Index k = 0; k < 3; ++k) CHECK(m.target_indices(k, 0) != static_cast<std::uint32_t>(perm[0]));
}

TEST_CASE("descriptor candidates reject bad input", "[candidates][bad-input]") {
  const Descriptors src = random_descriptors(33, 10, 1), tgt = random_descriptors(33, 12, 2);
  const std::vector<bool> all_s(10, true), all_t(12, true);
  std::vector<bool> three(12, false);
  three[1] = three[5] = three[9] = true;
  CHECK_THROWS_AS(descriptor_candidates(src, tgt, 4, all_s, three), invalid_argument);  // K > kept targets
  CHECK_THROWS_WITH(descriptor_candidates(src, tgt, 4, all_s, three), Catch::Contains("kept target"));
  CHECK_NOTHROW(descriptor_candidates(src, tgt, 3, all_s, three));
  CHECK_THROWS_AS(descriptor_candidates(src, tgt, 0, all_s, all_t), invalid_argument);
  CHECK_THROWS_AS(descriptor_candidates(src, tgt, 2, std::vector<bool>(10, false), all_t), invalid_argument);
  CHECK_THROWS_AS(descriptor_candidates(src, tgt, 2, all_s, std::vector<bool>(12, false)), invalid_argument);
  CHECK_THROWS_AS(descriptor_candidates(src, tgt, 2, std::vector<bool>(9, true), all_t), invalid_argument);
  CHECK_THROWS_AS(descriptor_candidates(src, random_descriptors(32, 12, 3), 2), invalid_argument);
  Descriptors bad = src;
  bad(4, 4) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS(descriptor_candidates(bad, tgt, 2), invalid_argument);
}

TEST_CASE("spatial candidates match brute force", "[candidates]") {
  const Points3f tgt = random_points(300, 7), src = random_points(120, 8);
  const KdTree3f tree(tgt);
  const Candidates c = spatial_candidates(src, tree, 3);
  REQUIRE(c.k() == 3);
  REQUIRE(c.size() == 120);
  CHECK(c.source_indices.front() == 0);
  CHECK(c.source_indices.back() == 119);
  CHECK(c.kept_target_indices.size() == 300);
  for (Eigen::Index i = 0; i < 120; ++i) {
    const auto ref = sorted_distances(src.col(i), tgt);
    for (Eigen::Index k = 0; k < 3; ++k) {
      CHECK(c.squared_distances(k, i) == Approx(ref[static_cast<std::size_t>(k)].first).epsilon(1e-5));
      CHECK((src.col(i) - tgt.col(c.target_indices(k, i))).squaredNorm() == Approx(c.squared_distances(k, i)).epsilon(1e-5));
    }
  }
  const Candidates same = spatial_candidates(src, tgt, 3);
  CHECK(same.target_indices == c.target_indices);

  CHECK_THROWS_AS(spatial_candidates(src, tree, 301), invalid_argument);
  CHECK_THROWS_AS(spatial_candidates(src, tree, 0), invalid_argument);
  Points3f bad = src;
  bad(0, 3) = std::numeric_limits<float>::infinity();
  CHECK_THROWS_AS(spatial_candidates(bad, tree, 3), invalid_argument);
  CHECK_THROWS_AS(spatial_candidates(Points3f(3, 0), tree, 3), invalid_argument);
  CHECK_THROWS_AS(spatial_candidates(src, Points3f(3, 0), 3), invalid_argument);
}

TEST_CASE("feature layout constants", "[features]") {
  static_assert(kFeatureLayoutVersion == 1, "docs/features.md describes version 1");
  static_assert(coarse_feature_channels(33) == 81, "2*33 + 15");
  static_assert(fine_feature_channels(33) == 78, "2*33 + 12");
  static_assert(feature_layout::cosine_over_source_max(33) == coarse_feature_channels(33) - 1, "S is last");
  static_assert(feature_layout::candidate_uncertainty(33) == fine_feature_channels(33) - 1, "u_c is last");
  CHECK(coarse_feature_channels(256) == 527);
}

TEST_CASE("coarse features follow eq. 3-5 channel by channel", "[features]") {
  const Eigen::Index D = 33, Ns = 30, Nt = 25;
  const Points3f sp = random_points(Ns, 11), tp = random_points(Nt, 12);
  Descriptors sd = random_descriptors(D, Ns, 13), td = random_descriptors(D, Nt, 14);
  const Eigen::VectorXf su = random_uncertainties(Ns, 15), tu = random_uncertainties(Nt, 16);
  auto sm = random_mask(Ns, 0.8, 17), tm = random_mask(Nt, 0.8, 18);
  // A masked-out target identical to a kept source: it must not enter the maxima.
  const std::uint32_t probe_source = mask_indices(sm)[0];
  td.col(0) = sd.col(probe_source);
  tm[0] = false;
  const Eigen::Index K = 4;
  const Candidates c = descriptor_candidates(sd, td, K, sm, tm);
  const Eigen::MatrixXf F = coarse_features({sp, sd, su}, {tp, td, tu}, c);
  REQUIRE(F.rows() == coarse_feature_channels(D));
  REQUIRE(F.cols() == c.size() * K);
  const auto kept_s = mask_indices(sm), kept_t = mask_indices(tm);
  namespace L = feature_layout;
  for (Eigen::Index i = 0; i < c.size(); ++i) {
    const std::uint32_t s = kept_s[static_cast<std::size_t>(i)];
    double max_t = -2.0;
    for (std::uint32_t t : kept_t) max_t = std::max(max_t, cosine(sd.col(s), td.col(t)));
    for (Eigen::Index k = 0; k < K; ++k) {
      const std::uint32_t t = c.target_indices(k, i);
      const Eigen::VectorXf col = F.col(i * K + k);
      CHECK(col.segment<3>(0) == sp.col(s));
      CHECK(col.segment<3>(3) == tp.col(t));
      CHECK((col.segment<3>(6) - (sp.col(s) - tp.col(t))).norm() < 1e-6f);
      CHECK(col(9) == Approx((sp.col(s) - tp.col(t)).norm()).epsilon(1e-6));
      CHECK(col.segment(10, D) == sd.col(s));
      CHECK(col.segment(10 + D, D) == td.col(t));
      CHECK(col(10 + 2 * D) == su(s));
      CHECK(col(11 + 2 * D) == tu(t));
      double max_s = -2.0;
      for (std::uint32_t s2 : kept_s) max_s = std::max(max_s, cosine(sd.col(s2), td.col(t)));
      const double cs = cosine(sd.col(s), td.col(t));
      CHECK(col(L::cosine(D)) == Approx(cs).epsilon(1e-5));
      CHECK(col(L::cosine_over_target_max(D)) == Approx(cs / max_t).epsilon(1e-5));
      CHECK(col(L::cosine_over_source_max(D)) == Approx(cs / max_s).epsilon(1e-5));
      CHECK(col(L::cosine_over_target_max(D)) <= 1.0f + 1e-6f);  // the max runs over a superset of the candidates
    }
  }
}

TEST_CASE("coarse features over several blocks of targets and threads keep the maxima of all kept points", "[features][parallel]") {
  const Eigen::Index D = 16, Ns = 200, Nt = 300;  // three blocks of 128 targets, the last cut short
  const Points3f sp = random_points(Ns, 21), tp = random_points(Nt, 22);
  const Descriptors sd = random_descriptors(D, Ns, 23), td = random_descriptors(D, Nt, 24);
  const Eigen::VectorXf su = random_uncertainties(Ns, 25), tu = random_uncertainties(Nt, 26);
  const auto sm = random_mask(Ns, 0.9, 27), tm = random_mask(Nt, 0.9, 28);
  const Candidates c = descriptor_candidates(sd, td, 3, sm, tm);
  const Eigen::MatrixXf F = coarse_features({sp, sd, su}, {tp, td, tu}, c);
  CHECK(coarse_features({sp, sd, su}, {tp, td, tu}, c, 3) == F);
  CHECK_THROWS_AS(coarse_features({sp, sd, su}, {tp, td, tu}, c, 0), invalid_argument);
  namespace L = feature_layout;
  const auto kept_s = mask_indices(sm), kept_t = mask_indices(tm);
  for (Eigen::Index i = 0; i < c.size(); i += 17) {
    double max_t = -2.0;
    for (std::uint32_t t : kept_t) max_t = std::max(max_t, cosine(sd.col(kept_s[static_cast<std::size_t>(i)]), td.col(t)));
    const Eigen::Index col = i * 3;
    CHECK(F(L::cosine_over_target_max(D), col) ==
          Approx(F(L::cosine(D), col) / std::max(max_t, static_cast<double>(L::kMaxCosineFloor))).epsilon(1e-4));
  }
}

TEST_CASE("coarse features guard zero descriptors and negative cosines", "[features]") {
  const Eigen::Index D = 8;
  const Points3f sp = random_points(6, 1), tp = random_points(5, 2);
  Descriptors sd = random_descriptors(D, 6, 3, false), td = random_descriptors(D, 5, 4, false);
  sd.col(2).setZero();
  td = -sd.leftCols(5).cwiseAbs();                 // make every cosine of source 0 negative:
  sd.col(0) = sd.col(0).cwiseAbs();                // s0 >= 0 and all targets <= 0
  const Eigen::VectorXf su = random_uncertainties(6, 5), tu = random_uncertainties(5, 6);
  const Candidates c = descriptor_candidates(sd, td, 2);
  const Eigen::MatrixXf F = coarse_features({sp, sd, su}, {tp, td, tu}, c);
  CHECK(F.allFinite());
  namespace L = feature_layout;
  for (Eigen::Index k = 0; k < 2; ++k) {
    CHECK(F(L::cosine(D), 2 * 2 + k) == 0.0f);  // zero descriptor: cosine 0, not NaN
    CHECK(F(L::cosine(D), 0 * 2 + k) <= 0.0f);
    // max over targets of source 0 is <= 0, so the floor 1e-6 divides.
    CHECK(F(L::cosine_over_target_max(D), k) == Approx(F(L::cosine(D), k) / L::kMaxCosineFloor).epsilon(1e-5));
  }
}

TEST_CASE("fine features follow eq. 11-12", "[features]") {
  const Eigen::Index D = 16;
  const Points3f src = random_points(40, 21), tgt = random_points(60, 22);
  const Descriptors sd = random_descriptors(D, 40, 23), td = random_descriptors(D, 60, 24);
  const Eigen::VectorXf su = random_uncertainties(40, 25), tu = random_uncertainties(60, 26);
  Transform T = Transform::Identity();
  T.topLeftCorner<3, 3>() = Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.topRightCorner<3, 1>() = Eigen::Vector3d(2, -1, 0.5);
  const Points3f warped = transform_points(T, src);
  const Candidates c = spatial_candidates(warped, tgt, 3);
  const Eigen::MatrixXf F = fine_features({warped, sd, su}, {tgt, td, tu}, c);
  REQUIRE(F.rows() == fine_feature_channels(D));
  REQUIRE(F.cols() == 40 * 3);
  for (Eigen::Index i = 0; i < 40; ++i) {
    for (Eigen::Index k = 0; k < 3; ++k) {
      const std::uint32_t t = c.target_indices(k, i);
      const Eigen::VectorXf col = F.col(i * 3 + k);
      CHECK(col.segment<3>(0) == warped.col(i));
      CHECK(col.segment<3>(3) == tgt.col(t));
      CHECK(col(9) * col(9) == Approx(c.squared_distances(k, i)).epsilon(1e-4));
      CHECK(col.segment(10, D) == sd.col(i));
      CHECK(col.segment(10 + D, D) == td.col(t));
      CHECK(col(10 + 2 * D) == su(i));
      CHECK(col(11 + 2 * D) == tu(t));
    }
  }
}

TEST_CASE("feature builders reject bad input", "[features][bad-input]") {
  const Eigen::Index D = 8;
  const Points3f sp = random_points(10, 1), tp = random_points(12, 2);
  const Descriptors sd = random_descriptors(D, 10, 3), td = random_descriptors(D, 12, 4);
  const Eigen::VectorXf su = random_uncertainties(10, 5), tu = random_uncertainties(12, 6);
  const Candidates c = descriptor_candidates(sd, td, 3);
  CHECK_NOTHROW(coarse_features({sp, sd, su}, {tp, td, tu}, c));

  SECTION("mismatched sizes") {
    const Eigen::VectorXf short_u = su.head(9);
    CHECK_THROWS_AS(coarse_features({sp, sd, short_u}, {tp, td, tu}, c), invalid_argument);
    const Points3f short_p = sp.leftCols(9);
    CHECK_THROWS_AS(coarse_features({short_p, sd, su}, {tp, td, tu}, c), invalid_argument);
    const Descriptors other_d = random_descriptors(D + 1, 12, 7);
    CHECK_THROWS_AS(coarse_features({sp, sd, su}, {tp, other_d, tu}, c), invalid_argument);
    CHECK_THROWS_AS(fine_features({sp, sd, su}, {tp, other_d, tu}, c), invalid_argument);
  }
  SECTION("non-positive uncertainties and NaN") {
    Eigen::VectorXf bad_u = su;
    bad_u(3) = 0.0f;
    CHECK_THROWS_AS(coarse_features({sp, sd, bad_u}, {tp, td, tu}, c), invalid_argument);
    Points3f bad_p = tp;
    bad_p(1, 1) = std::numeric_limits<float>::quiet_NaN();
    CHECK_THROWS_AS(fine_features({sp, sd, su}, {bad_p, td, tu}, c), invalid_argument);
  }
  SECTION("candidates that do not fit the superpoints") {
    // Candidates built for larger clouds point past the end.
    const Candidates big = descriptor_candidates(random_descriptors(D, 10, 8), random_descriptors(D, 20, 9), 3);
    bool out_of_range = false;
    for (Eigen::Index i = 0; i < big.size(); ++i)
      for (Eigen::Index k = 0; k < 3; ++k) out_of_range = out_of_range || big.target_indices(k, i) >= 12;
    REQUIRE(out_of_range);
    CHECK_THROWS_AS(coarse_features({sp, sd, su}, {tp, td, tu}, big), invalid_argument);
    Candidates not_kept = c;
    not_kept.kept_target_indices = {0};
    CHECK_THROWS_AS(coarse_features({sp, sd, su}, {tp, td, tu}, not_kept), invalid_argument);
    Candidates malformed = c;
    malformed.source_indices.pop_back();
    CHECK_THROWS_AS(coarse_features({sp, sd, su}, {tp, td, tu}, malformed), invalid_argument);
    CHECK_THROWS_AS(fine_features({sp, sd, su}, {tp, td, tu}, Candidates{}), invalid_argument);
  }
}

TEST_CASE("candidates with duplicate points and descriptors", "[candidates][bad-input]") {
  // Targets repeated three times: candidates are distinct ids, equally far,
  // and in descriptor space ties go to the lower id.
  const Points3f base = random_points(10, 31);
  Points3f tgt(3, 30);
  tgt << base, base, base;
  const Points3f src = base.leftCols(4);
  const Candidates c = spatial_candidates(src, tgt, 3);
  for (Eigen::Index i = 0; i < 4; ++i) {
    std::vector<std::uint32_t> ids = {c.target_indices(0, i), c.target_indices(1, i), c.target_indices(2, i)};
    std::sort(ids.begin(), ids.end());
    CHECK(ids == std::vector<std::uint32_t>{static_cast<std::uint32_t>(i), static_cast<std::uint32_t>(i + 10),
                                            static_cast<std::uint32_t>(i + 20)});
    CHECK(c.squared_distances.col(i).maxCoeff() == 0.0f);
  }
  const Descriptors d = random_descriptors(33, 10, 32);
  Descriptors td(33, 30);
  td << d, d, d;
  const Candidates dc = descriptor_candidates(d.leftCols(4), td, 3);
  for (Eigen::Index i = 0; i < 4; ++i) {
    CHECK(dc.target_indices(0, i) == static_cast<std::uint32_t>(i));
    CHECK(dc.target_indices(1, i) == static_cast<std::uint32_t>(i + 10));
    CHECK(dc.target_indices(2, i) == static_cast<std::uint32_t>(i + 20));
  }
  // Duplicated candidates give identical feature columns.
  const Eigen::VectorXf su = random_uncertainties(4, 33), tu = Eigen::VectorXf::Ones(30);
  const Points3f sp = src;
  const Descriptors sd = d.leftCols(4);
  const Eigen::MatrixXf F = coarse_features({sp, sd, su}, {tgt, td, tu}, dc);
  CHECK(F.col(0) == F.col(1));
  CHECK(F(feature_layout::kDistance, 0) == 0.0f);
  CHECK(F(feature_layout::cosine_over_target_max(33), 0) == Approx(1.0f).epsilon(1e-6));
}

// ---------------------------------------------------------------------------
// docs/features.md is the contract with the Python training code: run the
// numpy recipe printed there on the same inputs and compare.

namespace {

const char* const kRecipeHarness = R"PY(
import sys
try:
    import numpy as np
except ImportError:
    sys.exit(3)
exec(open(sys.argv[1]).read())            # the recipe from docs/features.md
toks = open(sys.argv[2]).read().split()
pos = 0
def mat():
    global pos
    r, c = int(toks[pos]), int(toks[pos + 1]); pos += 2
    v = np.array(toks[pos:pos + r * c], dtype=np.float64).astype(np.float32).reshape(r, c); pos += r * c
    return v
sp, sd, su, tp, td, tu = [mat() for _ in range(6)]
ids = mat().astype(int)[0]; kept = mat().astype(int)[0]; cand = mat().astype(int).T; F = mat()
candf = mat().astype(int).T; G = mat()
sp, sd, tp, td, su, tu = sp.T, sd.T, tp.T, td.T, su[:, 0], tu[:, 0]
Fp = coarse(sp, sd, su, tp, td, tu, ids, kept, cand)
Gp = np.concatenate(common(sp, sd, su, tp, td, tu, np.arange(len(sp)), candf), axis=2)
ok = Fp.shape == (F.shape[1] // cand.shape[1], cand.shape[1], F.shape[0]) and \
     Gp.shape == (G.shape[1] // candf.shape[1], candf.shape[1], G.shape[0])
def err(a, b):  # relative to max(1, |b|): float32 rounding of coordinates up to 40 m
    return (np.abs(a - b) / np.maximum(1.0, np.abs(b))).max()
ef = err(Fp, F.T.reshape(Fp.shape)) if ok else np.inf
eg = err(Gp, G.T.reshape(Gp.shape)) if ok else np.inf
print(f"recipe: coarse max relative error {ef:.3g}, fine {eg:.3g}")
sys.exit(0 if ef < 1e-5 and eg < 1e-5 else 1)
)PY";

template <typename M>
void dump_matrix(std::ofstream& f, const M& m) {
  f << m.rows() << ' ' << m.cols() << '\n';
  for (Eigen::Index r = 0; r < m.rows(); ++r)
    for (Eigen::Index c = 0; c < m.cols(); ++c) f << double(m(r, c)) << (c + 1 == m.cols() ? '\n' : ' ');
}

}  // namespace

TEST_CASE("the numpy recipe of docs/features.md builds the same tensors", "[features][external]") {
  std::ifstream doc(std::string(EADREG_SOURCE_DIR) + "/docs/features.md");
  REQUIRE(doc.good());
  const std::string text((std::istreambuf_iterator<char>(doc)), std::istreambuf_iterator<char>());
  const auto begin = text.find("```python\n");
  REQUIRE(begin != std::string::npos);
  const auto end = text.find("```", begin + 10);
  REQUIRE(end != std::string::npos);

  const Eigen::Index D = 7, Ns = 24, Nt = 19, K = 3;
  const Points3f sp = random_points(Ns, 41), tp = random_points(Nt, 42);
  const Descriptors sd = random_descriptors(D, Ns, 43, false), td = random_descriptors(D, Nt, 44, false);
  const Eigen::VectorXf su = random_uncertainties(Ns, 45), tu = random_uncertainties(Nt, 46);
  const auto sm = random_mask(Ns, 0.8, 47), tm = random_mask(Nt, 0.8, 48);
  const Candidates c = descriptor_candidates(sd, td, K, sm, tm);
  const Eigen::MatrixXf F = coarse_features({sp, sd, su}, {tp, td, tu}, c);
  const Candidates cf = spatial_candidates(sp, tp, K);
  const Eigen::MatrixXf G = fine_features({sp, sd, su}, {tp, td, tu}, cf);

  const auto stamp = std::to_string(std::chrono::steady_clock::now().time_since_epoch().count());
  const auto dir = std::filesystem::temp_directory_path();
  const auto recipe = dir / ("eadreg_recipe_" + stamp + ".py"), harness = dir / ("eadreg_harness_" + stamp + ".py"),
             data = dir / ("eadreg_features_" + stamp + ".txt");
  std::ofstream(recipe) << text.substr(begin + 10, end - begin - 10);
  std::ofstream(harness) << kRecipeHarness;
  {
    std::ofstream f(data);
    f.precision(17);
    dump_matrix(f, sp), dump_matrix(f, sd), dump_matrix(f, su), dump_matrix(f, tp), dump_matrix(f, td), dump_matrix(f, tu);
    Eigen::RowVectorXd ids(static_cast<Eigen::Index>(c.source_indices.size())),
        kept(static_cast<Eigen::Index>(c.kept_target_indices.size()));
    for (std::size_t i = 0; i < c.source_indices.size(); ++i) ids(static_cast<Eigen::Index>(i)) = c.source_indices[i];
    for (std::size_t i = 0; i < c.kept_target_indices.size(); ++i)
      kept(static_cast<Eigen::Index>(i)) = c.kept_target_indices[i];
    dump_matrix(f, ids), dump_matrix(f, kept), dump_matrix(f, c.target_indices), dump_matrix(f, F);
    dump_matrix(f, cf.target_indices), dump_matrix(f, G);
  }
  const std::string cmd = std::string("\"") + EADREG_PYTHON + "\" \"" + harness.string() + "\" \"" + recipe.string() +
                          "\" \"" + data.string() + "\"";
  const int status = std::system(cmd.c_str());
  for (const auto& p : {recipe, harness, data}) std::filesystem::remove(p);
  if (status != -1 && WIFEXITED(status) && WEXITSTATUS(status) == 3) {
    WARN("numpy cannot be imported by " << EADREG_PYTHON << "; skipping the recipe check");
    return;
  }
  REQUIRE(status != -1);
  REQUIRE(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 0);
}

TEST_CASE("SpectralConsistency::hypotheses: the largest consistent set first, then the one it does not explain",
          "[consistency]") {
  // 40 matches at the identity (scan rings, rows of parked cars), 25 under the
  // true motion, 60 random: the true motion must come second.
  const Points3f source = random_points(125, 11);
  Transform T_true = Transform::Identity();
  T_true.topLeftCorner<3, 3>() = Eigen::AngleAxisd(0.17, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T_true.topRightCorner<3, 1>() = Eigen::Vector3d(6.0, 1.5, 0.2);
  ScoredCorrespondences c;
  c.source = source;
  c.target = random_points(125, 12);
  c.target.leftCols(40) = source.leftCols(40);
  c.target.middleCols(40, 25) = transform_points(T_true, source.middleCols(40, 25));
  c.score = Eigen::VectorXf::Ones(125);

  const SpectralConsistency gate;
  const std::vector<ConsistencyResult> found = gate.hypotheses(c, 3);
  REQUIRE(found.size() >= 2);
  CHECK((found[0].T_target_source - Transform::Identity()).norm() < 1e-4);
  CHECK(found[0].inliers >= 40);
  CHECK((found[1].T_target_source - T_true).norm() < 1e-4);
  CHECK(found[1].inliers >= 25);
  CHECK(found[1].weights.segment(40, 25).minCoeff() > 0.0f);
  CHECK(found[1].weights.head(40).maxCoeff() == 0.0f);

  const ConsistencyResult best = gate.filter(c);
  REQUIRE(best.valid);
  CHECK(best.T_target_source.isApprox(found[0].T_target_source));
  CHECK_THROWS_AS(gate.hypotheses(c, 0), invalid_argument);
  c.score(3) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS(gate.hypotheses(c, 2), invalid_argument);
}
