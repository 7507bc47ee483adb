// k-d tree (search/kdtree.hpp) and descriptor kNN (search/feature_knn.hpp)
// against brute force. Results are compared by distance, not by index,
// because equidistant neighbours may come in either order.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <set>
#include <vector>

#include <eadreg/search/feature_knn.hpp>
#include <eadreg/search/kdtree.hpp>

namespace {
eadreg::Points3f random_cloud(Eigen::Index n, float half_extent, std::mt19937_64& rng) {
  std::uniform_real_distribution<float> u(-half_extent, half_extent);
  eadreg::Points3f p(3, n);
  for (Eigen::Index i = 0; i < n; ++i) p.col(i) = Eigen::Vector3f(u(rng), u(rng), u(rng));
  return p;
}

// Squared distances from `query` to every column, computed directly in double.
template <typename Matrix, typename Vector>
std::vector<double> brute_distances(const Matrix& references, const Vector& query) {
  std::vector<double> d(static_cast<std::size_t>(references.cols()));
  for (Eigen::Index j = 0; j < references.cols(); ++j) {
    d[static_cast<std::size_t>(j)] = (references.col(j).template cast<double>() - query.template cast<double>()).squaredNorm();
  }
  return d;
}

// The k returned neighbours are the k nearest: their true distances, in the
// order returned, equal the k smallest brute-force distances, and the
// reported distances agree with the true ones.
void check_knn(const std::vector<double>& truth, const std::uint32_t* indices, const float* reported, std::size_t k,
               double tolerance) {
  std::vector<double> sorted = truth;
  std::sort(sorted.begin(), sorted.end());
  std::set<std::uint32_t> distinct;
  for (std::size_t r = 0; r < k; ++r) {
    REQUIRE(indices[r] < truth.size());
    distinct.insert(indices[r]);
    const double actual = truth[indices[r]];
    REQUIRE(actual == Approx(sorted[r]).margin(tolerance));
    REQUIRE(static_cast<double>(reported[r]) == Approx(actual).margin(tolerance));
  }
  REQUIRE(distinct.size() == k);
}
}  // namespace

TEST_CASE("KdTree3f kNN matches brute force", "[search][kdtree]") {
  std::mt19937_64 rng(21);
  const eadreg::Points3f cloud = random_cloud(3000, 20.0f, rng);
  const eadreg::Points3f queries = random_cloud(200, 25.0f, rng);
  const eadreg::KdTree3f tree(cloud);
  REQUIRE(tree.size() == 3000);
  for (std::size_t k : {1u, 5u, 16u}) {
    Eigen::Matrix<std::uint32_t, Eigen::Dynamic, Eigen::Dynamic> indices;
    Eigen::MatrixXf distances;
    tree.knn_batch(queries, k, indices, distances);
    REQUIRE(indices.rows() == static_cast<Eigen::Index>(k));
    REQUIRE(indices.cols() == queries.cols());
    for (Eigen::Index j = 0; j < queries.cols(); ++j) {
      const auto truth = brute_distances(cloud, Eigen::Vector3f(queries.col(j)));
      check_knn(truth, indices.col(j).data(), distances.col(j).data(), k, 1e-3);
      // The single-query call agrees with the batch.
      std::vector<std::uint32_t> single_indices(k);
      std::vector<float> single_distances(k);
      REQUIRE(tree.knn(queries.col(j), k, single_indices.data(), single_distances.data()) == k);
      for (std::size_t r = 0; r < k; ++r) REQUIRE(single_distances[r] == distances(static_cast<Eigen::Index>(r), j));
    }
  }
  const auto nearest = tree.nearest(cloud.col(17));
  CHECK(nearest.first == 17);
  CHECK(nearest.second == 0.0f);
}

TEST_CASE("KdTree3f::knn_batch answers the same in any query order it is given", "[search][kdtree]") {
  std::mt19937_64 rng(23);
  const eadreg::Points3f cloud = random_cloud(2000, 20.0f, rng);
  const eadreg::Points3f queries = random_cloud(300, 20.0f, rng);
  const eadreg::KdTree3f tree(cloud);
  Eigen::Matrix<std::uint32_t, Eigen::Dynamic, Eigen::Dynamic> by_cells, given;
  Eigen::MatrixXf d_cells, d_given;
  tree.knn_batch(queries, 12, by_cells, d_cells);
  std::vector<Eigen::Index> reversed(300);
  for (Eigen::Index j = 0; j < 300; ++j) reversed[static_cast<std::size_t>(j)] = 299 - j;
  tree.knn_batch(queries, 12, given, d_given, &reversed);
  CHECK((given == by_cells));
  CHECK((d_given == d_cells));
  // Anything but a permutation of the columns would leave some unanswered.
  std::vector<Eigen::Index> repeated = reversed;
  repeated[7] = repeated[8];
  std::vector<Eigen::Index> short_order(reversed.begin(), reversed.end() - 1);
  std::vector<Eigen::Index> outside = reversed;
  outside[0] = 300;
  for (const auto* bad : {&repeated, &short_order, &outside}) {
    CHECK_THROWS_WITH(tree.knn_batch(queries, 12, given, d_given, bad), Catch::Contains("not a permutation of the 300"));
  }
}

TEST_CASE("KdTree3f handles duplicate points (ties) and small trees", "[search][kdtree]") {
  std::mt19937_64 rng(22);
  // Every point four times: neighbours tie in groups of four.
  const eadreg::Points3f base = random_cloud(100, 5.0f, rng);
  const eadreg::Points3f cloud = base.replicate(1, 4);
  const eadreg::KdTree3f tree(cloud, 4);
  const eadreg::Points3f queries = random_cloud(50, 5.0f, rng);
  Eigen::Matrix<std::uint32_t, Eigen::Dynamic, Eigen::Dynamic> indices;
  Eigen::MatrixXf distances;
  tree.knn_batch(queries, 10, indices, distances);
  for (Eigen::Index j = 0; j < queries.cols(); ++j) {
    check_knn(brute_distances(cloud, Eigen::Vector3f(queries.col(j))), indices.col(j).data(), distances.col(j).data(),
              10, 1e-4);
  }
  // Asking a single-point tree for more neighbours than it has returns one.
  const eadreg::KdTree3f one(base.leftCols(1));
  std::uint32_t index[3];
  float distance[3];
  CHECK(one.knn(Eigen::Vector3f(1, 1, 1), 3, index, distance) == 1);
  CHECK(index[0] == 0);
}

TEST_CASE("KdTree3f survives a move", "[search][kdtree]") {
  std::mt19937_64 rng(23);
  const eadreg::Points3f cloud = random_cloud(500, 5.0f, rng);
  eadreg::KdTree3f original(cloud);
  const eadreg::KdTree3f moved(std::move(original));
  const auto found = moved.nearest(cloud.col(123));
  CHECK(found.first == 123);
}

TEST_CASE("KdTree3f reorder_by_leaves stores a permutation of the points and keeps every query exact", "[search][kdtree]") {
  std::mt19937_64 rng(24);
  const eadreg::Points3f cloud = random_cloud(3000, 20.0f, rng);
  const eadreg::Points3f queries = random_cloud(200, 25.0f, rng);
  eadreg::KdTree3f tree(cloud);
  const std::vector<std::uint32_t> old_of_new = tree.reorder_by_leaves();
  REQUIRE(old_of_new.size() == 3000);
  REQUIRE(std::set<std::uint32_t>(old_of_new.begin(), old_of_new.end()).size() == 3000);
  for (Eigen::Index i = 0; i < cloud.cols(); ++i) {
    REQUIRE(tree.points().col(i) == cloud.col(static_cast<Eigen::Index>(old_of_new[static_cast<std::size_t>(i)])));
  }
  // Queries answer in the new numbering, against the reordered points.
  Eigen::Matrix<std::uint32_t, Eigen::Dynamic, Eigen::Dynamic> indices;
  Eigen::MatrixXf distances;
  tree.knn_batch(queries, 8, indices, distances);
  for (Eigen::Index j = 0; j < queries.cols(); ++j) {
    const Eigen::Vector3f q = queries.col(j);
    check_knn(brute_distances(tree.points(), q), indices.col(j).data(), distances.col(j).data(), 8, 1e-3);
    const auto within = tree.nearest_within(q, 4.0f);
    if (within) CHECK(within->first == indices(0, j));
  }
  CHECK(tree.nearest(tree.points().col(17)).first == 17);
  // Leaf order is a spatial order: consecutive points are much closer than
  // in the random input order.
  double step_input = 0.0, step_leaves = 0.0;
  for (Eigen::Index i = 1; i < cloud.cols(); ++i) {
    step_input += (cloud.col(i) - cloud.col(i - 1)).norm();
    step_leaves += (tree.points().col(i) - tree.points().col(i - 1)).norm();
  }
  CHECK(step_leaves < 0.25 * step_input);
}

TEST_CASE("KdTree3f radius search matches brute force", "[search][kdtree]") {
  std::mt19937_64 rng(24);
  const eadreg::Points3f cloud = random_cloud(3000, 10.0f, rng);
  const eadreg::KdTree3f tree(cloud);
  const eadreg::Points3f queries = random_cloud(100, 10.0f, rng);
  for (float radius : {0.5f, 1.5f, 4.0f}) {
    for (Eigen::Index j = 0; j < queries.cols(); ++j) {
      const auto truth = brute_distances(cloud, Eigen::Vector3f(queries.col(j)));
      const auto found = tree.radius(queries.col(j), radius);
      const double r2 = static_cast<double>(radius) * radius;
      std::set<std::uint32_t> found_set;
      for (std::size_t m = 0; m < found.size(); ++m) {
        found_set.insert(found[m].first);
        REQUIRE(truth[found[m].first] <= r2 * (1.0 + 1e-5));
        REQUIRE(static_cast<double>(found[m].second) == Approx(truth[found[m].first]).margin(1e-4));
        if (m > 0) REQUIRE(found[m].second >= found[m - 1].second);  // nearest first
      }
      REQUIRE(found_set.size() == found.size());
      // Everything clearly inside is found (points within rounding of the
      // sphere may go either way).
      for (std::size_t i = 0; i < truth.size(); ++i) {
        if (truth[i] < r2 * (1.0 - 1e-5)) REQUIRE(found_set.count(static_cast<std::uint32_t>(i)) == 1);
      }
    }
  }
}

TEST_CASE("KdTree3f rejects bad input", "[search][kdtree][errors]") {
  CHECK_THROWS_AS(eadreg::KdTree3f(eadreg::Points3f(3, 0)), eadreg::invalid_argument);
  std::mt19937_64 rng(25);
  eadreg::Points3f cloud = random_cloud(20, 1.0f, rng);
  eadreg::Points3f nan_cloud = cloud;
  nan_cloud(0, 5) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS(eadreg::KdTree3f(nan_cloud), eadreg::invalid_argument);
  const eadreg::KdTree3f tree(cloud);
  Eigen::Matrix<std::uint32_t, Eigen::Dynamic, Eigen::Dynamic> indices;
  Eigen::MatrixXf distances;
  CHECK_THROWS_AS(tree.knn_batch(cloud, 0, indices, distances), eadreg::invalid_argument);
  CHECK_THROWS_AS(tree.knn_batch(cloud, 21, indices, distances), eadreg::invalid_argument);
}

TEST_CASE("feature_knn matches brute force in descriptor space", "[search][feature_knn]") {
  std::mt19937_64 rng(26);
  std::normal_distribution<float> gaussian(0.0f, 1.0f);
  const Eigen::Index dim = 33;
  eadreg::Descriptors references(dim, 300), queries(dim, 80);
  for (Eigen::Index i = 0; i < references.size(); ++i) references(i) = gaussian(rng);
  for (Eigen::Index i = 0; i < queries.size(); ++i) queries(i) = gaussian(rng);
  for (std::size_t k : {1u, 8u, 300u}) {
    const auto result = eadreg::feature_knn(queries, references, k);
    REQUIRE(result.indices.rows() == static_cast<Eigen::Index>(k));
    REQUIRE(result.indices.cols() == queries.cols());
    for (Eigen::Index j = 0; j < queries.cols(); ++j) {
      const auto truth = brute_distances(references, Eigen::VectorXf(queries.col(j)));
      // The matrix-product form loses ~1e-6 of ‖q‖² + ‖r‖² (≈ 66 here).
      check_knn(truth, result.indices.col(j).data(), result.squared_distances.col(j).data(), k, 1e-3);
    }
  }
  const Eigen::MatrixXf d2 = eadreg::pairwise_squared_distances(queries, references);
  REQUIRE(d2.rows() == 80);
  REQUIRE(d2.cols() == 300);
  CHECK(d2(3, 7) == Approx((queries.col(3) - references.col(7)).squaredNorm()).margin(1e-3));
}

TEST_CASE("feature_knn breaks exact ties by the lower index", "[search][feature_knn]") {
  eadreg::Descriptors references(2, 4);
  references << 1, 0, 1, 5,  //
      0, 1, 0, 5;
  eadreg::Descriptors query(2, 1);
  query << 1, 0;
  const auto result = eadreg::feature_knn(query, references, 3);
  CHECK(result.indices(0, 0) == 0);  // columns 0 and 2 are identical
  CHECK(result.indices(1, 0) == 2);
  CHECK(result.indices(2, 0) == 1);
  CHECK(result.squared_distances(0, 0) == 0.0f);
  CHECK(result.squared_distances(2, 0) == Approx(2.0f));
}

TEST_CASE("feature_knn rejects bad input", "[search][feature_knn][errors]") {
  const eadreg::Descriptors references = eadreg::Descriptors::Ones(4, 10);
  const eadreg::Descriptors queries = eadreg::Descriptors::Zero(4, 3);
  CHECK_THROWS_AS(eadreg::feature_knn(queries, references, 0), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::feature_knn(queries, references, 11), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::feature_knn(eadreg::Descriptors::Zero(5, 3), references, 2), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::feature_knn(queries, eadreg::Descriptors(4, 0), 1), eadreg::invalid_argument);
  eadreg::Descriptors nan_queries = queries;
  nan_queries(2, 1) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS(eadreg::feature_knn(nan_queries, references, 2), eadreg::invalid_argument);
  eadreg::Descriptors inf_references = references;
  inf_references(0, 0) = std::numeric_limits<float>::infinity();
  CHECK_THROWS_AS(eadreg::feature_knn(queries, inf_references, 2), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::pairwise_squared_distances(eadreg::Descriptors::Zero(5, 3), references),
                  eadreg::invalid_argument);
}

TEST_CASE("feature_knn equals a partial sort of the pairwise matrix, ties included", "[search][feature_knn]") {
  // Small integer descriptors: every product and sum is exact in float, so
  // distances are bit-identical in any summation order and ties are exact
  // and frequent. The reference is the plain definition: sort each row of
  // pairwise_squared_distances by (distance, index).
  std::mt19937_64 rng(27);
  std::uniform_int_distribution<int> small(-2, 2);
  for (const Eigen::Index n : {Eigen::Index(7), Eigen::Index(256), Eigen::Index(1024)}) {
    const Eigen::Index dim = 5;
    eadreg::Descriptors references(dim, n), queries(dim, 40);
    for (Eigen::Index i = 0; i < references.size(); ++i) references(i) = static_cast<float>(small(rng));
    for (Eigen::Index i = 0; i < queries.size(); ++i) queries(i) = static_cast<float>(small(rng));
    const Eigen::MatrixXf d2 = eadreg::pairwise_squared_distances(queries, references);
    for (std::size_t k : {std::size_t(1), std::size_t(3), std::size_t(7)}) {
      const auto result = eadreg::feature_knn(queries, references, k);
      for (Eigen::Index j = 0; j < queries.cols(); ++j) {
        std::vector<std::uint32_t> order(static_cast<std::size_t>(n));
        for (std::size_t i = 0; i < order.size(); ++i) order[i] = static_cast<std::uint32_t>(i);
        std::stable_sort(order.begin(), order.end(),
                         [&](std::uint32_t a, std::uint32_t b) { return d2(j, a) < d2(j, b); });
        for (std::size_t r = 0; r < k; ++r) {
          REQUIRE(result.indices(static_cast<Eigen::Index>(r), j) == order[r]);
          REQUIRE(result.squared_distances(static_cast<Eigen::Index>(r), j) == d2(j, order[r]));
        }
      }
    }
  }
}

TEST_CASE("feature_knn with k = N returns every reference in order", "[search][feature_knn]") {
  eadreg::Descriptors references(1, 5);
  references << 3, -1, 3, 0, 1;
  eadreg::Descriptors query(1, 1);
  query << 1;
  const auto result = eadreg::feature_knn(query, references, 5);
  // Distances 4, 4, 4, 1, 0: nearest first, the three 4s by index.
  const std::uint32_t expected[5] = {4, 3, 0, 1, 2};
  for (Eigen::Index r = 0; r < 5; ++r) CHECK(result.indices(r, 0) == expected[r]);
  CHECK(result.squared_distances(4, 0) == 4.0f);
}

TEST_CASE("feature_knn rejects descriptors whose distances overflow float", "[search][feature_knn][errors]") {
  const eadreg::Descriptors references = eadreg::Descriptors::Constant(4, 6, 3e19f);  // finite, but ‖r‖² is not
  const eadreg::Descriptors queries = eadreg::Descriptors::Zero(4, 2);
  CHECK_THROWS_AS(eadreg::feature_knn(queries, references, 2), eadreg::invalid_argument);
}

TEST_CASE("KdTree3f knn_within equals kNN cut at the radius, ties and coincident points included", "[search][kdtree]") {
  std::mt19937_64 rng(31);
  eadreg::Points3f base = random_cloud(400, 3.0f, rng);
  for (Eigen::Index i = 0; i < base.cols(); ++i) base(2, i) = std::round(base(2, i));  // equidistant layers
  const eadreg::KdTree3f tree(base.replicate(1, 2));  // every point twice
  std::vector<std::uint32_t> a(40), b(40);
  std::vector<float> da(40), db(40);
  for (Eigen::Index q = 0; q < 60; ++q) {
    const Eigen::Vector3f query = q < 30 ? Eigen::Vector3f(base.col(q)) : random_cloud(1, 4.0f, rng).col(0);
    for (const std::size_t k : {std::size_t{1}, std::size_t{7}, std::size_t{40}}) {
      for (const float radius : {0.0f, 0.4f, 1.0f, 2.5f, 50.0f}) {
        std::size_t expected = tree.knn(query, k, a.data(), da.data());
        while (expected > 0 && !(da[expected - 1] < radius * radius)) --expected;
        const std::size_t found = tree.knn_within(query, k, radius, b.data(), db.data());
        REQUIRE(found == expected);
        for (std::size_t j = 0; j < found; ++j) {
          CHECK(b[j] == a[j]);
          CHECK(db[j] == da[j]);
        }
      }
    }
  }
  CHECK(tree.knn_within(base.col(0), 0, 1.0f, b.data(), db.data()) == 0);
  CHECK_THROWS_AS(tree.knn_within(base.col(0), 3, -1.0f, b.data(), db.data()), eadreg::invalid_argument);
  CHECK_THROWS_AS(tree.knn_within(base.col(0), 3, std::numeric_limits<float>::infinity(), b.data(), db.data()),
                  eadreg::invalid_argument);
  CHECK_THROWS_AS(tree.knn_within(Eigen::Vector3f(std::numeric_limits<float>::quiet_NaN(), 0, 0), 3, 1.0f, b.data(),
                                  db.data()),
                  eadreg::invalid_argument);
}

TEST_CASE("KdTree3f nearest_within is nearest() inside the bound (inclusive) and nothing outside", "[search][kdtree]") {
  std::mt19937_64 rng(32);
  const eadreg::Points3f cloud = random_cloud(500, 3.0f, rng);
  const eadreg::KdTree3f tree(cloud.replicate(1, 2));
  const eadreg::Points3f queries = random_cloud(300, 4.0f, rng);
  for (Eigen::Index q = 0; q < queries.cols(); ++q) {
    const auto [index, d2] = tree.nearest(queries.col(q));
    for (const float bound : {0.0f, 0.5f * d2, d2, 2.0f * d2, 0.05f, 1.0f}) {
      const auto found = tree.nearest_within(queries.col(q), bound);
      REQUIRE(found.has_value() == (d2 <= bound));
      if (found) {
        CHECK(found->first == index);
        CHECK(found->second == d2);
      }
    }
  }
  CHECK(tree.nearest_within(cloud.col(3), 0.0f).has_value());  // the point itself, at distance 0
  CHECK_THROWS_AS(tree.nearest_within(cloud.col(0), -1.0f), eadreg::invalid_argument);
  CHECK_THROWS_AS(tree.nearest_within(cloud.col(0), std::numeric_limits<float>::quiet_NaN()), eadreg::invalid_argument);
  CHECK_THROWS_AS(tree.nearest_within(Eigen::Vector3f(0, std::numeric_limits<float>::infinity(), 0), 1.0f),
                  eadreg::invalid_argument);
}

TEST_CASE("KdTree3f radius search rejects bad radii, accepts zero", "[search][kdtree][errors]") {
  std::mt19937_64 rng(28);
  const eadreg::Points3f base = random_cloud(50, 2.0f, rng);
  const eadreg::KdTree3f tree(base.replicate(1, 2));  // point i and i + 50 coincide
  const Eigen::Vector3f query = base.col(9);
  CHECK_THROWS_AS(tree.radius(query, -0.1f), eadreg::invalid_argument);
  CHECK_THROWS_AS(tree.radius(query, std::numeric_limits<float>::quiet_NaN()), eadreg::invalid_argument);
  CHECK_THROWS_AS(tree.radius(query, std::numeric_limits<float>::infinity()), eadreg::invalid_argument);
  CHECK_THROWS_AS(tree.radius(query, -std::numeric_limits<float>::infinity()), eadreg::invalid_argument);
  // The search is strict (distance < radius): radius 0 is valid and finds
  // nothing, a tiny radius exactly the coincident points.
  CHECK(tree.radius(query, 0.0f).empty());
  const auto found = tree.radius(query, 1e-6f);
  std::set<std::uint32_t> found_set;
  for (const auto& f : found) found_set.insert(f.first);
  CHECK(found_set == std::set<std::uint32_t>{9, 59});
}

TEST_CASE("KdTree3f rejects NaN and infinite queries", "[search][kdtree][errors]") {
  std::mt19937_64 rng(29);
  const eadreg::Points3f cloud = random_cloud(100, 3.0f, rng);
  const eadreg::KdTree3f tree(cloud);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  std::uint32_t index[4];
  float distance[4];
  for (const Eigen::Vector3f& bad : {Eigen::Vector3f(nan, 0, 0), Eigen::Vector3f(0, 0, inf), Eigen::Vector3f(0, -inf, 0)}) {
    CHECK_THROWS_AS(tree.knn(bad, 4, index, distance), eadreg::invalid_argument);
    CHECK_THROWS_AS(tree.nearest(bad), eadreg::invalid_argument);
    CHECK_THROWS_AS(tree.radius(bad, 1.0f), eadreg::invalid_argument);
  }
  // One bad column among good ones fails the batch, naming the column.
  eadreg::Points3f queries = random_cloud(10, 3.0f, rng);
  queries(1, 7) = nan;
  Eigen::Matrix<std::uint32_t, Eigen::Dynamic, Eigen::Dynamic> indices;
  Eigen::MatrixXf distances;
  CHECK_THROWS_WITH(tree.knn_batch(queries, 3, indices, distances), Catch::Contains("query 7"));
  queries(1, 7) = 0.0f;
  queries(2, 0) = inf;
  CHECK_THROWS_AS(tree.knn_batch(queries, 3, indices, distances), eadreg::invalid_argument);
  queries(2, 0) = 0.0f;
  REQUIRE_NOTHROW(tree.knn_batch(queries, 3, indices, distances));
  CHECK(indices.cols() == 10);
}
