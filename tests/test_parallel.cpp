// parallel_for (core/parallel.hpp) and the stages that use it: any thread
// count gives the answer of one thread, bit for bit.
#include <atomic>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include <catch2/catch.hpp>

#include "eadreg/core/parallel.hpp"
#include "eadreg/correspondence/geometric_consistency.hpp"
#include "eadreg/features/normals.hpp"
#include "eadreg/search/feature_knn.hpp"
#include "eadreg/search/kdtree.hpp"
#include "eadreg/solver/point_to_plane_icp.hpp"

using namespace eadreg;

TEST_CASE("parallel_for runs every item once and rethrows the lowest failing item's exception", "[parallel]") {
  for (int threads : {1, 2, 3}) {
    INFO("threads " << threads);
    std::vector<std::atomic<int>> runs(100);
    parallel_for(threads, 100, [&](std::ptrdiff_t i) { ++runs[static_cast<std::size_t>(i)]; });
    for (const auto& r : runs) CHECK(r.load() == 1);
    const auto fail = [](std::ptrdiff_t i) {
      if (i == 7 || i == 30) throw std::runtime_error("item " + std::to_string(i));
    };
    CHECK_THROWS_WITH(parallel_for(threads, 40, fail), "item 7");
    parallel_for(threads, 0, fail);  // no item, no call
  }
}

TEST_CASE("PointToPlaneIcp, feature_knn and SpectralConsistency give one thread's answer on several", "[parallel]") {
  std::mt19937_64 rng(41);
  std::uniform_real_distribution<float> uniform(-20.0f, 20.0f);
  // Ground and two walls, 1 cm of noise on the source, a start 0.3 m off.
  Points3f target(3, 6000);
  for (Eigen::Index i = 0; i < target.cols(); ++i) {
    const float a = uniform(rng), b = uniform(rng);
    const float h = 0.15f * (b + 20.0f);
    target.col(i) = i % 3 == 0 ? Eigen::Vector3f(a, b, 0.0f) : i % 3 == 1 ? Eigen::Vector3f(20.0f, a, h) : Eigen::Vector3f(a, 20.0f, h);
  }
  const KdTree3f tree(target);
  const Points3f normals = estimate_normals(tree, NormalOptions{Neighbourhood{1.5f, 16}, Eigen::Vector3f(0, 0, 2)});
  Points3f source = target;
  std::normal_distribution<float> noise(0.0f, 0.01f);
  for (Eigen::Index i = 0; i < source.size(); ++i) source(i) += noise(rng);
  Transform T_start = Transform::Identity();
  T_start.topRightCorner<3, 1>() = Eigen::Vector3d(0.3, -0.2, 0.05);
  PointToPlaneIcpOptions one, several;
  one.max_source_points = several.max_source_points = 2000;
  several.threads = 3;
  const PointToPlaneIcpResult a = PointToPlaneIcp(one).refine(source, tree, normals, T_start);
  const PointToPlaneIcpResult b = PointToPlaneIcp(several).refine(source, tree, normals, T_start);
  CHECK(a.T_target_source.topRightCorner<3, 1>().norm() < 0.02);
  CHECK(a.T_target_source == b.T_target_source);
  CHECK(a.information == b.information);
  CHECK(a.iterations == b.iterations);
  CHECK(a.inlier_ratio == b.inlier_ratio);
  PointToPlaneIcpOptions none;
  none.threads = 0;
  CHECK_THROWS_AS(PointToPlaneIcp(none).refine(source, tree, normals, T_start), invalid_argument);

  // More than one block of queries, and a last block cut short.
  Descriptors queries(24, 333), references(24, 500);
  std::normal_distribution<float> gaussian(0.0f, 1.0f);
  for (Eigen::Index i = 0; i < queries.size(); ++i) queries(i) = gaussian(rng);
  for (Eigen::Index i = 0; i < references.size(); ++i) references(i) = gaussian(rng);
  const KnnResult serial = feature_knn(queries, references, 8);
  const KnnResult parallel = feature_knn(queries, references, 8, 3);
  CHECK(serial.indices == parallel.indices);
  CHECK(serial.squared_distances == parallel.squared_distances);
  CHECK_THROWS_AS(feature_knn(queries, references, 8, 0), invalid_argument);

  ScoredCorrespondences c;
  c.source = source.leftCols(400);
  c.target = target.leftCols(400);
  c.target.rightCols(150) = source.rightCols(150);  // 250 right, 150 at the identity
  c.score = Eigen::VectorXf::Ones(400);
  SpectralConsistency gate, gate_parallel;
  gate_parallel.options.threads = 2;
  const std::vector<ConsistencyResult> h1 = gate.hypotheses(c, 3), h2 = gate_parallel.hypotheses(c, 3);
  REQUIRE(h1.size() == h2.size());
  REQUIRE_FALSE(h1.empty());
  for (std::size_t i = 0; i < h1.size(); ++i) {
    CHECK(h1[i].T_target_source == h2[i].T_target_source);
    CHECK(h1[i].weights == h2[i].weights);
  }
  gate_parallel.options.threads = 0;
  CHECK_THROWS_AS(gate_parallel.hypotheses(c, 3), invalid_argument);
}
