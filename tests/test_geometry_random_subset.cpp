#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>
#include <vector>

#include <eadreg/sampling/random_subset.hpp>

namespace {
eadreg::Points3f indexed_cloud(Eigen::Index n) {
  // Point i is (i, 2i, -i), so a returned point tells which input it was.
  eadreg::Points3f p(3, n);
  for (Eigen::Index i = 0; i < n; ++i) p.col(i) = Eigen::Vector3f(float(i), 2.0f * float(i), -float(i));
  return p;
}

void check_points_match_indices(const eadreg::Points3f& cloud, const eadreg::SubsetResult& got) {
  REQUIRE(static_cast<std::size_t>(got.points.cols()) == got.indices.size());
  for (std::size_t j = 0; j < got.indices.size(); ++j) {
    REQUIRE(static_cast<Eigen::Index>(got.indices[j]) < cloud.cols());
    REQUIRE(got.points.col(static_cast<Eigen::Index>(j)) == cloud.col(got.indices[j]));
  }
}
}  // namespace

TEST_CASE("random_subset draws distinct points when the cloud is large enough", "[geometry][subset]") {
  const eadreg::Points3f cloud = indexed_cloud(1000);
  const auto got = eadreg::random_subset(cloud, 300, 42);
  REQUIRE(got.indices.size() == 300);
  check_points_match_indices(cloud, got);
  std::vector<std::uint32_t> sorted = got.indices;
  std::sort(sorted.begin(), sorted.end());
  CHECK(std::adjacent_find(sorted.begin(), sorted.end()) == sorted.end());
  // Random order, not the input order.
  CHECK_FALSE(std::is_sorted(got.indices.begin(), got.indices.end()));
}

TEST_CASE("random_subset is deterministic for a seed and varies with it", "[geometry][subset]") {
  const eadreg::Points3f cloud = indexed_cloud(500);
  const auto a = eadreg::random_subset(cloud, 100, 7);
  const auto b = eadreg::random_subset(cloud, 100, 7);
  const auto c = eadreg::random_subset(cloud, 100, 8);
  CHECK(a.indices == b.indices);
  CHECK(a.points == b.points);
  CHECK(a.indices != c.indices);
  CHECK(eadreg::random_subset_indices(500, 100, 7) == a.indices);
}

TEST_CASE("random_subset pads by repetition: all points first, then random repeats", "[geometry][subset]") {
  const eadreg::Points3f cloud = indexed_cloud(10);
  const auto got = eadreg::random_subset(cloud, 25, 3);
  REQUIRE(got.indices.size() == 25);
  check_points_match_indices(cloud, got);
  std::vector<std::uint32_t> head(got.indices.begin(), got.indices.begin() + 10);
  std::sort(head.begin(), head.end());
  std::vector<std::uint32_t> all(10);
  std::iota(all.begin(), all.end(), 0u);
  CHECK(head == all);
  // Exactly N = M gives a permutation.
  auto same = eadreg::random_subset_indices(10, 10, 5);
  std::sort(same.begin(), same.end());
  CHECK(same == all);
  // A single point is repeated.
  const auto one = eadreg::random_subset(indexed_cloud(1), 4, 0);
  CHECK(one.indices == std::vector<std::uint32_t>(4, 0));
}

TEST_CASE("random_subset picks every point about equally often", "[geometry][subset]") {
  // 3 of 10, 20000 seeds: each index is expected 6000 times, sd ~65.
  std::vector<int> hits(10, 0);
  for (std::uint64_t seed = 0; seed < 20000; ++seed) {
    for (std::uint32_t i : eadreg::random_subset_indices(10, 3, seed)) ++hits[i];
  }
  for (int h : hits) CHECK(std::abs(h - 6000) < 400);
}

TEST_CASE("random_subset accepts user clouds", "[geometry][subset]") {
  std::vector<Eigen::Vector4f> cloud = {{1, 2, 3, 9}, {4, 5, 6, 9}};
  const auto got = eadreg::random_subset(cloud, 2, 1);
  REQUIRE(got.points.cols() == 2);
  CHECK(got.points.col(0) == Eigen::Vector3f(cloud[got.indices[0]].head<3>()));
}

TEST_CASE("random_subset rejects bad input", "[geometry][subset][errors]") {
  CHECK_THROWS_AS(eadreg::random_subset(eadreg::Points3f(3, 0), 10, 0), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::random_subset(indexed_cloud(5), 0, 0), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::random_subset_indices(0, 3, 0), eadreg::invalid_argument);
  eadreg::Points3f nan_cloud = indexed_cloud(5);
  nan_cloud(0, 2) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS(eadreg::random_subset(nan_cloud, 3, 0), eadreg::invalid_argument);
}
