// Tests of the WFPS detector (sampling/wfps.hpp) and the nested superpoint
// levels (sampling/superpoints.hpp).
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <random>
#include <set>
#include <vector>

#include <eadreg/sampling/superpoints.hpp>
#include <eadreg/sampling/wfps.hpp>
#include <eadreg/search/kdtree.hpp>

namespace {

eadreg::Points3f random_cloud(Eigen::Index n, std::uint64_t seed, float extent = 20.0f) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(-extent, extent);
  eadreg::Points3f p(3, n);
  for (Eigen::Index i = 0; i < n; ++i) p.col(i) = Eigen::Vector3f(u(rng), u(rng), 0.2f * u(rng));
  return p;
}

// Straightforward reference of the documented semantics.
std::vector<std::uint32_t> reference_wfps(const eadreg::Points3f& p, const Eigen::VectorXf& w, std::size_t count) {
  const auto n = static_cast<std::size_t>(p.cols());
  std::vector<float> d(n, std::numeric_limits<float>::max());
  std::vector<bool> picked(n, false);
  std::vector<std::uint32_t> out{0};
  picked[0] = true;
  while (out.size() < count) {
    const Eigen::Vector3f last = p.col(out.back());
    std::size_t best = n;
    for (std::size_t i = 0; i < n; ++i) {
      if (picked[i]) continue;
      const Eigen::Vector3f diff = p.col(static_cast<Eigen::Index>(i)) - last;
      const float dx = diff.x(), dy = diff.y(), dz = diff.z();
      d[i] = std::min(d[i], w(static_cast<Eigen::Index>(i)) * (dx * dx + dy * dy + dz * dz));
      if (best == n || d[i] > d[best]) best = i;
    }
    picked[best] = true;
    out.push_back(static_cast<std::uint32_t>(best));
  }
  return out;
}

float min_distance_to(const eadreg::Points3f& p, Eigen::Index i, const std::vector<std::uint32_t>& set) {
  float best = std::numeric_limits<float>::max();
  for (auto j : set) best = std::min(best, (p.col(i) - p.col(j)).norm());
  return best;
}

}  // namespace

TEST_CASE("plain FPS equals the reference and starts at index 0", "[wfps]") {
  const eadreg::Points3f p = random_cloud(3000, 1);
  const auto picks = eadreg::Wfps<>{}(p, 200);
  REQUIRE(picks.size() == 200);
  CHECK(picks.front() == 0);
  CHECK(picks == reference_wfps(p, Eigen::VectorXf::Ones(p.cols()), 200));
  CHECK(std::set<std::uint32_t>(picks.begin(), picks.end()).size() == picks.size());
}

TEST_CASE("WFPS equals the reference on grids full of ties and on large clouds", "[wfps]") {
  // A regular grid: many exactly equal distances, so tie-breaking is tested
  // through the block skipping.
  eadreg::Points3f grid(3, 800);
  for (int i = 0; i < 800; ++i)
    grid.col(i) = Eigen::Vector3f(static_cast<float>(i % 20), static_cast<float>((i / 20) % 20), static_cast<float>(i / 400));
  CHECK(eadreg::Wfps<>{}(grid, 300) == reference_wfps(grid, Eigen::VectorXf::Ones(800), 300));
  Eigen::VectorXf sigma(800);
  for (int i = 0; i < 800; ++i) sigma(i) = static_cast<float>(i % 3) * 0.5f;  // three weight levels, still ties
  const Eigen::VectorXf w = eadreg::wfps_weights_from_sigma(sigma);
  CHECK(eadreg::Wfps<eadreg::GivenWeights>{{sigma}}(grid, 300) == reference_wfps(grid, w, 300));

  const eadreg::Points3f big = random_cloud(20000, 21, 60.0f);
  CHECK(eadreg::Wfps<>{}(big, 1024) == reference_wfps(big, Eigen::VectorXf::Ones(big.cols()), 1024));
}

TEST_CASE("WFPS of spatially ordered points skips the block sort and picks the same", "[wfps]") {
  // The order only changes which points share a block; PointOrder::spatial
  // on points in leaf order, or even on shuffled ones, gives the same picks.
  const eadreg::Points3f big = random_cloud(20000, 22, 60.0f);
  eadreg::KdTree3f tree(big);
  tree.reorder_by_leaves();
  const eadreg::Points3f& leaves = tree.points();
  const Eigen::VectorXf ones = Eigen::VectorXf::Ones(big.cols());
  const auto reference = reference_wfps(leaves, ones, 1024);
  CHECK(eadreg::weighted_farthest_point_sampling(leaves, nullptr, 1024, eadreg::PointOrder::spatial) == reference);
  CHECK(eadreg::weighted_farthest_point_sampling(leaves, nullptr, 1024) == reference);
  Eigen::VectorXf w(big.cols());
  for (Eigen::Index i = 0; i < w.size(); ++i) w(i) = 0.5f + static_cast<float>(i % 7) * 0.1f;
  CHECK(eadreg::weighted_farthest_point_sampling(leaves, &w, 512, eadreg::PointOrder::spatial) == reference_wfps(leaves, w, 512));
  CHECK(eadreg::weighted_farthest_point_sampling(big, nullptr, 512, eadreg::PointOrder::spatial) ==
        reference_wfps(big, ones, 512));
}

TEST_CASE("plain FPS covers the cloud: covering radius <= separation of the picks", "[wfps]") {
  const eadreg::Points3f p = random_cloud(2000, 2);
  const auto picks = eadreg::Wfps<>{}(p, 64);
  float separation = std::numeric_limits<float>::max();
  for (std::size_t a = 0; a < picks.size(); ++a)
    for (std::size_t b = a + 1; b < picks.size(); ++b)
      separation = std::min(separation, (p.col(picks[a]) - p.col(picks[b])).norm());
  float covering = 0.0f;
  for (Eigen::Index i = 0; i < p.cols(); ++i) covering = std::max(covering, min_distance_to(p, i, picks));
  CHECK(covering <= separation * (1.0f + 1e-5f));
  CHECK(covering > 0.0f);
}

TEST_CASE("weighted FPS follows HRegNet's weights", "[wfps]") {
  const eadreg::Points3f p = random_cloud(2500, 3);
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<float> u(0.001f, 2.0f);
  Eigen::VectorXf sigma(p.cols());
  for (Eigen::Index i = 0; i < sigma.size(); ++i) sigma(i) = u(rng);

  const Eigen::VectorXf w = eadreg::wfps_weights_from_sigma(sigma);
  CHECK(w.mean() == Approx(1.0f).epsilon(1e-5));
  CHECK(w(5) / w(9) == Approx((sigma(9) + 1e-5f) / (sigma(5) + 1e-5f)).epsilon(1e-5));

  const eadreg::Wfps<eadreg::GivenWeights> wfps{{sigma}};
  const auto picks = wfps(p, 150);
  CHECK(picks.front() == 0);
  CHECK(picks == reference_wfps(p, w, 150));
  CHECK(picks != eadreg::Wfps<>{}(p, 150));

  // Low σ means high weight: such points are picked more often than by plain FPS.
  auto mean_sigma = [&](const std::vector<std::uint32_t>& idx) {
    double s = 0;
    for (auto i : idx) s += sigma(i);
    return s / static_cast<double>(idx.size());
  };
  CHECK(mean_sigma(picks) < 0.8 * mean_sigma(eadreg::Wfps<>{}(p, 150)));
}

TEST_CASE("duplicate points: distinct positions first, then terminate deterministically", "[wfps]") {
  // 12 distinct positions, each repeated 6 times, shuffled.
  const eadreg::Points3f distinct = random_cloud(12, 5);
  std::vector<Eigen::Index> order;
  for (int r = 0; r < 6; ++r)
    for (Eigen::Index i = 0; i < 12; ++i) order.push_back(i);
  std::shuffle(order.begin(), order.end(), std::mt19937_64(6));
  eadreg::Points3f p(3, static_cast<Eigen::Index>(order.size()));
  for (std::size_t j = 0; j < order.size(); ++j) p.col(static_cast<Eigen::Index>(j)) = distinct.col(order[j]);

  auto positions = [&](const std::vector<std::uint32_t>& idx, std::size_t first) {
    std::set<Eigen::Index> s;
    for (std::size_t j = 0; j < first; ++j) s.insert(order[idx[j]]);
    return s.size();
  };
  const auto twelve = eadreg::Wfps<>{}(p, 12);
  CHECK(positions(twelve, 12) == 12);

  const auto many = eadreg::Wfps<>{}(p, 40);
  REQUIRE(many.size() == 40);
  CHECK(std::set<std::uint32_t>(many.begin(), many.end()).size() == 40);  // never the same index twice
  CHECK(positions(many, 12) == 12);
  CHECK(many == eadreg::Wfps<>{}(p, 40));

  // Every point identical: all distances are 0, picks are the lowest unpicked indices.
  const eadreg::Points3f same = eadreg::Points3f::Constant(3, 20, 1.5f);
  std::vector<std::uint32_t> expected(20);
  std::iota(expected.begin(), expected.end(), 0u);
  CHECK(eadreg::Wfps<>{}(same, 20) == expected);
  std::vector<std::uint32_t> expected_all_dupes = expected;
  Eigen::VectorXf sigma = Eigen::VectorXf::LinSpaced(20, 0.1f, 2.0f);
  CHECK(eadreg::Wfps<eadreg::GivenWeights>{{sigma}}(same, 20) == expected_all_dupes);
}

TEST_CASE("WFPS rejects bad input", "[wfps]") {
  const eadreg::Points3f p = random_cloud(100, 7);
  CHECK_THROWS_AS(eadreg::Wfps<>{}(p, 101), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::Wfps<>{}(p, 0), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::Wfps<>{}(eadreg::Points3f(3, 0), 1), eadreg::invalid_argument);
  eadreg::Points3f bad = p;
  bad(1, 42) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS(eadreg::Wfps<>{}(bad, 10), eadreg::invalid_argument);
  bad(1, 42) = std::numeric_limits<float>::infinity();
  CHECK_THROWS_AS(eadreg::Wfps<>{}(bad, 10), eadreg::invalid_argument);

  Eigen::VectorXf sigma = Eigen::VectorXf::Ones(100);
  CHECK_THROWS_AS((eadreg::Wfps<eadreg::GivenWeights>{{Eigen::VectorXf::Ones(99)}}(p, 10)), eadreg::invalid_argument);
  sigma(3) = -0.5f;
  CHECK_THROWS_AS((eadreg::Wfps<eadreg::GivenWeights>{{sigma}}(p, 10)), eadreg::invalid_argument);
  sigma(3) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS((eadreg::Wfps<eadreg::GivenWeights>{{sigma}}(p, 10)), eadreg::invalid_argument);
  Eigen::VectorXf zero_weight = Eigen::VectorXf::Ones(100);
  zero_weight(0) = 0.0f;
  CHECK_THROWS_AS(eadreg::weighted_farthest_point_sampling(p, &zero_weight, 5), eadreg::invalid_argument);
  CHECK_THROWS_AS((eadreg::Wfps<eadreg::GeometricSaliencyWeights>{{2, 0.25f, 1}}(p, 10)), eadreg::invalid_argument);
}

TEST_CASE("geometric saliency: planes get high sigma, poles low, and WFPS favours poles", "[wfps]") {
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<float> u(-10.0f, 10.0f), h(0.0f, 3.0f), a(0.0f, 6.2831853f);
  eadreg::Points3f p(3, 2200);
  for (Eigen::Index i = 0; i < 2000; ++i) p.col(i) = Eigen::Vector3f(u(rng), u(rng), -1.7f);  // ground
  for (Eigen::Index i = 2000; i < 2200; ++i) {  // 4 poles of radius 0.1 m
    const int pole = static_cast<int>(i % 4);
    const float t = a(rng);
    p.col(i) = Eigen::Vector3f(-6.0f + 4.0f * static_cast<float>(pole) + 0.1f * std::cos(t), 3.0f + 0.1f * std::sin(t),
                               -1.7f + 0.2f + h(rng));
  }
  const eadreg::GeometricSaliencyWeights saliency{};
  const Eigen::VectorXf sigma = saliency.sigma(p);
  INFO("ground " << sigma.head(2000).mean() << " poles " << sigma.tail(200).mean());
  // Random kNN patches are elongated, so ground planarity averages ~0.55, poles ~0.05.
  CHECK(sigma.head(2000).mean() > 0.7f);
  CHECK(sigma.tail(200).mean() < 0.45f);
  CHECK(sigma.minCoeff() >= saliency.floor);
  CHECK(sigma.maxCoeff() <= saliency.floor + 1.0f);

  auto pole_picks = [](const std::vector<std::uint32_t>& idx) {
    return std::count_if(idx.begin(), idx.end(), [](std::uint32_t i) { return i >= 2000; });
  };
  const auto salient = eadreg::Wfps<eadreg::GeometricSaliencyWeights>{}(p, 100);
  const auto plain = eadreg::Wfps<>{}(p, 100);
  CHECK(pole_picks(salient) > pole_picks(plain));
}

TEST_CASE("geometric saliency of a regular grid is fully planar", "[wfps]") {
  eadreg::Points3f grid(3, 100);
  for (int i = 0; i < 10; ++i)
    for (int j = 0; j < 10; ++j) grid.col(i * 10 + j) = Eigen::Vector3f(0.3f * static_cast<float>(i), 0.3f * static_cast<float>(j), 2.0f);
  // 9 neighbours of an interior point form its symmetric 3x3 block: λ1 = λ2, λ0 = 0.
  const Eigen::VectorXf sigma = eadreg::GeometricSaliencyWeights{9, 0.25f, 1}.sigma(grid);
  for (int i = 1; i < 9; ++i)
    for (int j = 1; j < 9; ++j) CHECK(sigma(i * 10 + j) == Approx(1.25f).epsilon(1e-4));
}

TEST_CASE("superpoint levels are nested like HRegNet's", "[wfps][superpoints]") {
  const eadreg::Points3f dense = random_cloud(5000, 9);
  const eadreg::SuperpointDetector<> detector{};  // 256, 512, 1024
  const auto levels = detector(dense);
  REQUIRE(levels.size() == 3);
  CHECK(levels[0].indices.size() == 256);
  CHECK(levels[1].indices.size() == 512);
  CHECK(levels[2].indices.size() == 1024);
  for (const auto& level : levels) {
    for (std::size_t j = 0; j < level.indices.size(); ++j) {
      REQUIRE(level.points.col(static_cast<Eigen::Index>(j)) == dense.col(level.indices[j]));
    }
  }
  // 1024 from dense, 512 from those 1024, 256 from those 512.
  CHECK(levels[2].indices == eadreg::Wfps<>{}(dense, 1024));
  std::vector<std::uint32_t> l1_local = eadreg::Wfps<>{}(levels[2].points, 512);
  for (auto& i : l1_local) i = levels[2].indices[i];
  CHECK(levels[1].indices == l1_local);
  const std::set<std::uint32_t> l1(levels[2].indices.begin(), levels[2].indices.end());
  const std::set<std::uint32_t> l2(levels[1].indices.begin(), levels[1].indices.end());
  for (auto i : levels[1].indices) CHECK(l1.count(i) == 1);
  for (auto i : levels[0].indices) CHECK(l2.count(i) == 1);

  // Sizes in any order give the same levels.
  const eadreg::SuperpointDetector<> reversed{{1024, 256, 512}, {}};
  const auto again = reversed(dense);
  CHECK(again[0].indices == levels[2].indices);
  CHECK(again[1].indices == levels[0].indices);
}

TEST_CASE("superpoints with given sigma reuse the dense sigma on every level", "[wfps][superpoints]") {
  const eadreg::Points3f dense = random_cloud(3000, 10);
  Eigen::VectorXf sigma = Eigen::VectorXf::LinSpaced(3000, 2.0f, 0.01f);
  const eadreg::SuperpointDetector<eadreg::GivenWeights> detector{{300, 100}, {{sigma}}};
  const auto levels = detector(dense);
  Eigen::VectorXf sigma_l1(300);
  for (Eigen::Index j = 0; j < 300; ++j) sigma_l1(j) = sigma(levels[0].indices[static_cast<std::size_t>(j)]);
  std::vector<std::uint32_t> local = detector.wfps.sample_with_sigma(levels[0].points, sigma_l1, 100);
  for (auto& i : local) i = levels[0].indices[i];
  CHECK(levels[1].indices == local);
}

TEST_CASE("superpoints reject bad input", "[wfps][superpoints]") {
  const eadreg::Points3f small = random_cloud(1000, 11);
  CHECK_THROWS_AS(eadreg::SuperpointDetector<>{}(small), eadreg::invalid_argument);  // 1024 > 1000
  CHECK_NOTHROW(eadreg::SuperpointDetector<>{{256, 512, 1000}, {}}(small));
  CHECK_THROWS_AS((eadreg::SuperpointDetector<>{{256, 0}, {}}(small)), eadreg::invalid_argument);
  CHECK_THROWS_AS((eadreg::SuperpointDetector<>{{}, {}}(small)), eadreg::invalid_argument);
  eadreg::Points3f bad = small;
  bad(0, 999) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS((eadreg::SuperpointDetector<>{{10}, {}}(bad)), eadreg::invalid_argument);
}
