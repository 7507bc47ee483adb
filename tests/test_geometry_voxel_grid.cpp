#include <catch2/catch.hpp>

#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <vector>

#include <eadreg/sampling/voxel_grid.hpp>

namespace {
using VoxelKey = std::array<long long, 3>;

VoxelKey voxel_of(const Eigen::Vector3f& p, double voxel) {
  return {static_cast<long long>(std::floor(static_cast<double>(p.x()) / voxel)),
          static_cast<long long>(std::floor(static_cast<double>(p.y()) / voxel)),
          static_cast<long long>(std::floor(static_cast<double>(p.z()) / voxel))};
}

eadreg::Points3f random_cloud(std::size_t n, float half_extent, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(-half_extent, half_extent);
  eadreg::Points3f p(3, static_cast<Eigen::Index>(n));
  for (Eigen::Index i = 0; i < p.cols(); ++i) p.col(i) = Eigen::Vector3f(u(rng), u(rng), u(rng));
  return p;
}

// Brute-force reference: lowest input index and count per voxel.
struct Reference {
  std::map<VoxelKey, std::uint32_t> first;
  std::map<VoxelKey, std::uint32_t> count;
  std::map<VoxelKey, Eigen::Vector3d> sum;
};
Reference reference(const eadreg::Points3f& p, double voxel) {
  Reference r;
  for (Eigen::Index i = 0; i < p.cols(); ++i) {
    const VoxelKey k = voxel_of(p.col(i), voxel);
    r.first.emplace(k, static_cast<std::uint32_t>(i));
    ++r.count[k];
    auto it = r.sum.emplace(k, Eigen::Vector3d::Zero()).first;
    it->second += p.col(i).cast<double>();
  }
  return r;
}

void check_against_reference(const eadreg::Points3f& cloud, const eadreg::VoxelGridResult& got, double voxel,
                             eadreg::VoxelMode mode) {
  const Reference ref = reference(cloud, voxel);
  REQUIRE(static_cast<std::size_t>(got.points.cols()) == ref.first.size());
  REQUIRE(got.first_indices.size() == ref.first.size());
  REQUIRE(got.counts.size() == ref.first.size());
  std::uint64_t total = 0;
  for (Eigen::Index v = 0; v < got.points.cols(); ++v) {
    const auto vi = static_cast<std::size_t>(v);
    // Ordered by first appearance.
    if (v > 0) REQUIRE(got.first_indices[vi] > got.first_indices[vi - 1]);
    const VoxelKey k = voxel_of(cloud.col(got.first_indices[vi]), voxel);
    REQUIRE(ref.first.at(k) == got.first_indices[vi]);
    REQUIRE(ref.count.at(k) == got.counts[vi]);
    total += got.counts[vi];
    if (mode == eadreg::VoxelMode::first) {
      REQUIRE(got.points.col(v) == cloud.col(got.first_indices[vi]));
    } else {
      const Eigen::Vector3d expected = ref.sum.at(k) / static_cast<double>(ref.count.at(k));
      REQUIRE((got.points.col(v).cast<double>() - expected).cwiseAbs().maxCoeff() <=
              1e-6 * (1.0 + expected.cwiseAbs().maxCoeff()));
    }
  }
  REQUIRE(total == static_cast<std::uint64_t>(cloud.cols()));
  // Each input point names the voxel it fell in.
  REQUIRE(got.voxel_of_point.size() == static_cast<std::size_t>(cloud.cols()));
  for (Eigen::Index i = 0; i < cloud.cols(); ++i) {
    const std::uint32_t v = got.voxel_of_point[static_cast<std::size_t>(i)];
    REQUIRE(v < got.first_indices.size());
    REQUIRE(voxel_of(cloud.col(i), voxel) == voxel_of(cloud.col(got.first_indices[v]), voxel));
  }
}
}  // namespace

TEST_CASE("voxel_grid keeps the first point of every voxel and matches brute force", "[geometry][voxel]") {
  const eadreg::Points3f cloud = random_cloud(5000, 3.0f, 1);
  for (double voxel : {0.3, 0.7, 2.0}) {
    const auto got = eadreg::voxel_grid(cloud, {voxel, eadreg::VoxelMode::first});
    check_against_reference(cloud, got, voxel, eadreg::VoxelMode::first);
    // One output point per voxel.
    std::map<VoxelKey, int> seen;
    for (Eigen::Index v = 0; v < got.points.cols(); ++v) REQUIRE(++seen[voxel_of(got.points.col(v), voxel)] == 1);
  }
}

TEST_CASE("voxel_grid centroid mode matches brute force", "[geometry][voxel]") {
  const eadreg::Points3f cloud = random_cloud(5000, 3.0f, 2);
  const auto got = eadreg::voxel_grid(cloud, {0.5, eadreg::VoxelMode::centroid});
  check_against_reference(cloud, got, 0.5, eadreg::VoxelMode::centroid);
}

TEST_CASE("voxel_grid centroids of hand-made voxels are exact", "[geometry][voxel]") {
  eadreg::Points3f cloud(3, 5);
  // Two points in voxel (0,0,0) and three in voxel (1,0,0) at voxel 1 m.
  cloud << 0.25f, 1.5f, 0.75f, 1.25f, 1.75f,  //
      0.5f, 0.5f, 0.5f, 0.25f, 0.75f,         //
      0.0f, 0.5f, 0.5f, 0.25f, 0.75f;
  const auto got = eadreg::voxel_grid(cloud, {1.0, eadreg::VoxelMode::centroid});
  REQUIRE(got.points.cols() == 2);
  CHECK(got.first_indices == std::vector<std::uint32_t>{0, 1});
  CHECK(got.counts == std::vector<std::uint32_t>{2, 3});
  CHECK(got.points.col(0).isApprox(Eigen::Vector3f(0.5f, 0.5f, 0.25f)));
  CHECK(got.points.col(1).isApprox(Eigen::Vector3f(1.5f, 0.5f, 0.5f)));
  const auto first = eadreg::voxel_grid(cloud, {1.0, eadreg::VoxelMode::first});
  CHECK(first.points.col(0) == cloud.col(0));
  CHECK(first.points.col(1) == cloud.col(1));
}

TEST_CASE("voxel_grid handles negative coordinates on the floor grid", "[geometry][voxel]") {
  eadreg::Points3f cloud(3, 4);
  // -0.1 and 0.1 straddle the plane x = 0, so they land in different voxels.
  cloud << -0.1f, 0.1f, -0.2f, 0.2f,  //
      0.0f, 0.0f, 0.0f, 0.0f,         //
      0.0f, 0.0f, 0.0f, 0.0f;
  const auto got = eadreg::voxel_grid(cloud, {0.3, eadreg::VoxelMode::first});
  CHECK(got.first_indices == std::vector<std::uint32_t>{0, 1});
  CHECK(got.counts == std::vector<std::uint32_t>{2, 2});
}

TEST_CASE("voxel_grid is deterministic and its voxels do not depend on input order", "[geometry][voxel]") {
  const eadreg::Points3f cloud = random_cloud(20000, 10.0f, 3);
  const auto a = eadreg::voxel_grid(cloud, {0.3, eadreg::VoxelMode::centroid});
  const auto b = eadreg::voxel_grid(cloud, {0.3, eadreg::VoxelMode::centroid});
  REQUIRE(a.points == b.points);
  REQUIRE(a.first_indices == b.first_indices);

  // Reversing the input gives the same set of voxels and counts.
  const eadreg::Points3f reversed = cloud.rowwise().reverse();
  const auto c = eadreg::voxel_grid(reversed, {0.3, eadreg::VoxelMode::centroid});
  REQUIRE(c.points.cols() == a.points.cols());
  std::map<VoxelKey, std::uint32_t> counts_a, counts_c;
  for (Eigen::Index v = 0; v < a.points.cols(); ++v) {
    counts_a[voxel_of(cloud.col(a.first_indices[static_cast<std::size_t>(v)]), 0.3)] = a.counts[static_cast<std::size_t>(v)];
    counts_c[voxel_of(reversed.col(c.first_indices[static_cast<std::size_t>(v)]), 0.3)] = c.counts[static_cast<std::size_t>(v)];
  }
  CHECK(counts_a == counts_c);
}

TEST_CASE("voxel_grid works at UTM-sized coordinates with 0.3 m voxels", "[geometry][voxel]") {
  // Voxel indices near (3.3e6, 3.0e6, 100) do not fit 21 bits each, so this
  // needs the offset to the cloud's lowest voxel. Points sit near voxel
  // centres (float rounding at 1e6 m is 0.03 m, well inside the 0.15 m margin).
  const double voxel = 0.3;
  const long long base[3] = {3333333, 3000000, 100};
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> jitter(-0.05, 0.05);
  eadreg::Points3f cloud(3, 5 * 5 * 5 * 3);
  Eigen::Index col = 0;
  for (int repeat = 0; repeat < 3; ++repeat) {
    for (int i = 0; i < 5; ++i) {
      for (int j = 0; j < 5; ++j) {
        for (int l = 0; l < 5; ++l) {
          const int offsets[3] = {i, j, l};
          for (int a = 0; a < 3; ++a) {
            cloud(a, col) = static_cast<float>(voxel * (static_cast<double>(base[a] + offsets[a]) + 0.5) + jitter(rng));
          }
          ++col;
        }
      }
    }
  }
  REQUIRE(cloud(0, 0) > 999999.0f);
  const auto got = eadreg::voxel_grid(cloud, {voxel, eadreg::VoxelMode::first});
  REQUIRE(got.points.cols() == 125);
  for (std::size_t v = 0; v < 125; ++v) {
    CHECK(got.counts[v] == 3);
    CHECK(got.first_indices[v] == v);  // the first pass over the grid
  }
  check_against_reference(cloud, got, voxel, eadreg::VoxelMode::first);
  const auto centroids = eadreg::voxel_grid(cloud, {voxel, eadreg::VoxelMode::centroid});
  check_against_reference(cloud, centroids, voxel, eadreg::VoxelMode::centroid);
}

TEST_CASE("voxel_grid gives the same structure for a cloud and its copy shifted by whole voxels", "[geometry][voxel]") {
  eadreg::Points3f cloud = random_cloud(3000, 4.0f, 5);
  for (Eigen::Index i = 0; i < cloud.cols(); ++i) {
    for (int a = 0; a < 3; ++a) cloud(a, i) = std::round(cloud(a, i) * 16.0f) / 16.0f;  // 1/16 m grid
  }
  const auto near_origin = eadreg::voxel_grid(cloud, {0.25, eadreg::VoxelMode::first});
  eadreg::Points3f shifted = cloud;
  shifted.row(0).array() += 524288.0f;  // 2^19 m = 2^21 voxels of 0.25 m
  shifted.row(1).array() -= 262144.0f;
  // The shift is exact in float (ulp 1/16 m at 2^19 m).
  eadreg::Points3f back = shifted;
  back.row(0).array() -= 524288.0f;
  back.row(1).array() += 262144.0f;
  REQUIRE(back == cloud);
  const auto far = eadreg::voxel_grid(shifted, {0.25, eadreg::VoxelMode::first});
  CHECK(far.first_indices == near_origin.first_indices);
  CHECK(far.counts == near_origin.counts);
}

TEST_CASE("voxel_grid accepts user clouds and voxel_downsample returns the points", "[geometry][voxel]") {
  std::vector<Eigen::Vector3d> cloud = {{0.1, 0.1, 0.1}, {0.2, 0.2, 0.2}, {1.1, 0.1, 0.1}};
  const auto got = eadreg::voxel_grid(cloud, {1.0, eadreg::VoxelMode::first});
  CHECK(got.first_indices == std::vector<std::uint32_t>{0, 2});
  const eadreg::Points3f points = eadreg::voxel_downsample(cloud, 1.0, eadreg::VoxelMode::centroid);
  REQUIRE(points.cols() == 2);
  CHECK(points.col(0).isApprox(Eigen::Vector3f(0.15f, 0.15f, 0.15f)));
}

TEST_CASE("voxel_grid rejects bad input", "[geometry][voxel][errors]") {
  const eadreg::Points3f cloud = random_cloud(10, 1.0f, 6);
  CHECK_THROWS_AS(eadreg::voxel_grid(eadreg::Points3f(3, 0)), eadreg::invalid_argument);
  CHECK_THROWS_WITH(eadreg::voxel_grid(eadreg::Points3f(3, 0)), Catch::Contains("at least 1 points"));
  for (double bad : {0.0, -0.3, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    CHECK_THROWS_AS(eadreg::voxel_grid(cloud, {bad, eadreg::VoxelMode::first}), eadreg::invalid_argument);
  }
  eadreg::Points3f nan_cloud = cloud;
  nan_cloud(1, 4) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS(eadreg::voxel_grid(nan_cloud), eadreg::invalid_argument);
  CHECK_THROWS_WITH(eadreg::voxel_grid(nan_cloud), Catch::Contains("point 4 has a NaN or infinite coordinate"));
  eadreg::Points3f inf_cloud = cloud;
  inf_cloud(2, 7) = -std::numeric_limits<float>::infinity();
  CHECK_THROWS_AS(eadreg::voxel_grid(inf_cloud), eadreg::invalid_argument);
  CHECK_THROWS_WITH(eadreg::voxel_grid(inf_cloud), Catch::Contains("point 7 has a NaN or infinite coordinate"));

  // 1e6 m at 0.3 m is 3.3e6 voxels along x, more than 2^21.
  eadreg::Points3f wide(3, 2);
  wide << 0.0f, 1.0e6f, 0.0f, 0.0f, 0.0f, 0.0f;
  CHECK_THROWS_WITH(eadreg::voxel_grid(wide), Catch::Contains("spans") && Catch::Contains("along x"));
  // Voxel indices beyond the 64-bit range.
  CHECK_THROWS_AS(eadreg::voxel_grid(cloud, {1e-300, eadreg::VoxelMode::first}), eadreg::invalid_argument);
}
