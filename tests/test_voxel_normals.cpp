// Normals from pooled voxel moments (features/voxel_normals.hpp).
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include <eadreg/features/normals.hpp>
#include <eadreg/features/voxel_normals.hpp>
#include <eadreg/sampling/voxel_grid.hpp>
#include <eadreg/search/kdtree.hpp>

namespace {

// A floor (z = -1.7) and a wall (x = 6) meeting at a right angle, sampled
// unevenly, with 1 cm noise.
eadreg::Points3f floor_and_wall(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::normal_distribution<float> noise(0.0f, 0.01f);
  eadreg::Points3f p(3, 6000);
  for (Eigen::Index i = 0; i < p.cols(); ++i) {
    if (i % 2 == 0) {
      p.col(i) = Eigen::Vector3f(-4.0f + 10.0f * u(rng), -5.0f + 10.0f * u(rng) * u(rng) * 2.0f, -1.7f + noise(rng));
    } else {
      p.col(i) = Eigen::Vector3f(6.0f + noise(rng), -5.0f + 10.0f * u(rng), -1.7f + 4.0f * u(rng));
    }
  }
  return p;
}

}  // namespace

TEST_CASE("voxel normals of a floor and a wall are the planes' normals, facing the sensor", "[features][normals][voxel]") {
  const eadreg::Points3f p = floor_and_wall(3);
  const eadreg::Points3f n = eadreg::estimate_voxel_normals(p, {1.0f, 8, 2.0f});
  REQUIRE(n.cols() == p.cols());
  int checked = 0;
  for (Eigen::Index i = 0; i < p.cols(); ++i) {
    REQUIRE(n.col(i).norm() == Approx(1.0f).epsilon(1e-5));
    // Away from the corner a voxel's pooled neighbours lie on one plane.
    if (std::abs(p(0, i) - 6.0f) < 0.1f && p(2, i) > 0.5f) {
      REQUIRE(n(0, i) < -0.99f);  // the wall's normal points back to the sensor (-x)
      ++checked;
    } else if (p(2, i) < -1.6f && p(0, i) < 3.0f) {
      REQUIRE(n(2, i) > 0.99f);  // the floor's points up, to the sensor at the origin
      ++checked;
    }
  }
  CHECK(checked > 3000);
  // Threads do not change the result.
  CHECK(eadreg::estimate_voxel_normals(p, {1.0f, 8, 2.0f}, 2) == n);
}

TEST_CASE("voxel normals pool exactly the points of the neighbour voxels", "[features][normals][voxel]") {
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<float> u(-3.0f, 3.0f);
  eadreg::Points3f p(3, 800);
  for (Eigen::Index i = 0; i < p.cols(); ++i) {
    const float x = u(rng), y = u(rng);
    p.col(i) = Eigen::Vector3f(x + 10.0f, y, 0.3f * std::sin(x) + 0.2f * y);
  }
  const eadreg::VoxelNormalOptions options{1.0f, 5, 2.5f, 0.0f};
  const eadreg::Points3f n = eadreg::estimate_voxel_normals(p, options);
  // The same normal from local_shape over every point of the 5 voxels whose
  // centroids are nearest to the point's voxel centroid.
  const eadreg::VoxelGridResult grid = eadreg::voxel_grid(p, {1.0, eadreg::VoxelMode::centroid});
  const eadreg::KdTree3f centroids(grid.points);
  for (Eigen::Index i = 0; i < p.cols(); i += 37) {
    const std::uint32_t v = grid.voxel_of_point[static_cast<std::size_t>(i)];
    std::vector<std::uint32_t> near(5);
    std::vector<float> d2(5);
    const std::size_t found = centroids.knn_within(grid.points.col(v), 5, 2.5f, near.data(), d2.data());
    std::vector<std::uint32_t> members;
    for (Eigen::Index j = 0; j < p.cols(); ++j) {
      for (std::size_t m = 0; m < found; ++m) {
        if (grid.voxel_of_point[static_cast<std::size_t>(j)] == near[m]) members.push_back(static_cast<std::uint32_t>(j));
      }
    }
    const eadreg::LocalShape expected = eadreg::local_shape(p, members.data(), members.size(), p.col(i));
    REQUIRE(std::abs(n.col(i).dot(expected.normal)) > 0.99999f);
    REQUIRE(n.col(i).dot(-p.col(i)) > 0.0f);
  }
}

TEST_CASE("voxel normals: a lone scan ring has no plane, the floor it lies beside has", "[features][normals][voxel]") {
  // A floor patch near the sensor and, farther out, one ring: an arc of
  // radius 20 m at the floor's height, with 1 cm noise.
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::normal_distribution<float> noise(0.0f, 0.01f);
  eadreg::Points3f p(3, 3000);
  for (Eigen::Index i = 0; i < 2000; ++i) p.col(i) = Eigen::Vector3f(2.0f + 4.0f * u(rng), -2.0f + 4.0f * u(rng), -1.7f + noise(rng));
  for (Eigen::Index i = 2000; i < p.cols(); ++i) {
    const float a = -0.3f + 0.6f * static_cast<float>(i - 2000) / 1000.0f;
    p.col(i) = Eigen::Vector3f(20.0f * std::cos(a), 20.0f * std::sin(a), -1.7f + noise(rng));
  }
  const eadreg::Points3f n = eadreg::estimate_voxel_normals(p, {1.0f, 8, 3.0f, 0.2f});
  for (Eigen::Index i = 0; i < 2000; ++i) REQUIRE(n(2, i) > 0.99f);
  for (Eigen::Index i = 2000; i < p.cols(); ++i) REQUIRE(n.col(i).norm() == 0.0f);
  // Without the test the ring's normals are unit vectors again.
  const eadreg::Points3f kept = eadreg::estimate_voxel_normals(p, {1.0f, 8, 3.0f, 0.0f});
  for (Eigen::Index i = 2000; i < p.cols(); ++i) REQUIRE(kept.col(i).norm() == Approx(1.0f).epsilon(1e-5));
}

TEST_CASE("voxel normals of isolated points face the viewpoint", "[features][normals][voxel]") {
  eadreg::Points3f p(3, 2);
  p << 10, 0, 0, 0, 0, 30;
  const eadreg::Points3f n = eadreg::estimate_voxel_normals(p, {1.0f, 4, 1.0f});
  CHECK(n.col(0).isApprox(Eigen::Vector3f(-1, 0, 0)));
  CHECK(n.col(1).isApprox(Eigen::Vector3f(0, 0, -1)));
}

TEST_CASE("voxel normals reject bad input", "[features][normals][voxel][errors]") {
  const eadreg::Points3f p = floor_and_wall(4).leftCols(100);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS(eadreg::estimate_voxel_normals(p, {0.0f, 8, 3.0f}), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::estimate_voxel_normals(p, {nan, 8, 3.0f}), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::estimate_voxel_normals(p, {1.0f, 0, 3.0f}), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::estimate_voxel_normals(p, {1.0f, 8, -1.0f}), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::estimate_voxel_normals(p, {1.0f, 8, 3.0f, -0.1f}), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::estimate_voxel_normals(p, {1.0f, 8, 3.0f, 1.5f}), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::estimate_voxel_normals(p, {1.0f, 8, 3.0f, 0.2f, Eigen::Vector3f(nan, 0, 0)}), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::estimate_voxel_normals(p, {}, 0), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::estimate_voxel_normals(eadreg::Points3f(3, 0)), eadreg::invalid_argument);
  eadreg::Points3f bad = p;
  bad(1, 5) = std::numeric_limits<float>::infinity();
  CHECK_THROWS_AS(eadreg::estimate_voxel_normals(bad), eadreg::invalid_argument);
}
