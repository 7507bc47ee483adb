// Tests of normals, geometric uncertainty, FPFH, the ground mask and the
// degeneracy tests (features/), including the
// comparison with Open3D's compute_fpfh_feature through tests/python/fpfh_open3d.py.
#include <catch2/catch.hpp>

#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <eadreg/features/degeneracy.hpp>
#include <eadreg/features/fpfh.hpp>
#include <eadreg/features/ground.hpp>
#include <eadreg/features/normals.hpp>
#include <eadreg/features/uncertainty.hpp>
#include <eadreg/sampling/wfps.hpp>

namespace {

// A cloud with varied local geometry: a wavy surface, a sphere cap, a box
// corner and some clutter, so that FPFH bins are well spread.
eadreg::Points3f mixed_cloud(std::uint64_t seed, int per_part = 300) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<Eigen::Vector3f> pts;
  for (int i = 0; i < per_part; ++i) {  // wavy surface
    const float x = 2.0f * u(rng), y = 2.0f * u(rng);
    pts.emplace_back(x, y, -1.5f + 0.3f * std::sin(2.0f * x) * std::cos(1.5f * y));
  }
  for (int i = 0; i < per_part; ++i) {  // sphere cap of radius 1 around (4, 0, 0)
    Eigen::Vector3f d(u(rng), u(rng), u(rng));
    if (d.norm() < 1e-3f) d = Eigen::Vector3f::UnitX();
    pts.push_back(Eigen::Vector3f(4.0f, 0.0f, 0.0f) + d.normalized());
  }
  for (int i = 0; i < per_part; ++i) {  // three faces of a box corner at (0.5, 4, -0.7)
    const float a = 0.5f * (u(rng) + 1.0f) * 1.5f, b = 0.5f * (u(rng) + 1.0f) * 1.5f;
    const int face = i % 3;
    Eigen::Vector3f p = face == 0 ? Eigen::Vector3f(a, b, 0) : face == 1 ? Eigen::Vector3f(a, 0, b) : Eigen::Vector3f(0, a, b);
    pts.push_back(p + Eigen::Vector3f(0.5f, 4.0f, -0.7f));  // no face plane through the sensor
  }
  for (int i = 0; i < per_part / 3; ++i) pts.emplace_back(-4.0f + 0.6f * u(rng), 0.6f * u(rng), 0.6f * u(rng));  // clutter
  eadreg::Points3f out(3, static_cast<Eigen::Index>(pts.size()));
  for (std::size_t i = 0; i < pts.size(); ++i) out.col(static_cast<Eigen::Index>(i)) = pts[i];
  return out;
}

std::string temp_path(const std::string& stem) {
  std::random_device rd;
  std::ostringstream name;
  name << "eadreg_" << stem << "_" << std::hex << rd() << rd() << ".txt";
  return (std::filesystem::temp_directory_path() / name.str()).string();
}

// Runs Open3D on the same points and normals. Returns false (after a WARN)
// when open3d cannot be imported; any other failure fails the test.
bool open3d_fpfh(const eadreg::Points3f& points, const eadreg::Points3f& normals, float radius, int max_nn,
                 Eigen::MatrixXd& fpfh) {
  const std::string in = temp_path("fpfh_in"), out = temp_path("fpfh_out");
  {
    std::ofstream f(in);
    f << std::setprecision(9) << radius << " " << max_nn << "\n";
    for (Eigen::Index i = 0; i < points.cols(); ++i) {
      f << points(0, i) << " " << points(1, i) << " " << points(2, i) << " " << normals(0, i) << " " << normals(1, i) << " "
        << normals(2, i) << "\n";
    }
  }
  const std::string command = std::string(EADREG_PYTHON) + " " + EADREG_SOURCE_DIR + "/tests/python/fpfh_open3d.py " + in +
                              " " + out;
  const int status = std::system(command.c_str());
  std::filesystem::remove(in);
  const int code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  if (code == 3) {
    WARN("open3d cannot be imported by " EADREG_PYTHON "; skipping the Open3D FPFH comparison");
    return false;
  }
  REQUIRE(code == 0);
  std::ifstream f(out);
  fpfh.resize(33, points.cols());
  for (Eigen::Index i = 0; i < points.cols(); ++i)
    for (int b = 0; b < 33; ++b) REQUIRE(static_cast<bool>(f >> fpfh(b, i)));
  std::filesystem::remove(out);
  return true;
}

Eigen::Vector3f sub_histogram_sums(const Eigen::VectorXf& d) {
  return {d.segment(0, 11).sum(), d.segment(11, 11).sum(), d.segment(22, 11).sum()};
}

}  // namespace

TEST_CASE("normals by PCA are correct and face the sensor", "[features][normals]") {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<float> u(-3.0f, 3.0f);
  // Plane z = 5 + 0.5 x above the sensor: the normal faces down, towards the origin.
  eadreg::Points3f plane(3, 500);
  for (Eigen::Index i = 0; i < plane.cols(); ++i) {
    const float x = u(rng), y = u(rng);
    plane.col(i) = Eigen::Vector3f(x, y, 5.0f + 0.5f * x);
  }
  const eadreg::KdTree3f tree(plane);
  const eadreg::Points3f n = eadreg::estimate_normals(tree);
  const Eigen::Vector3f expected = Eigen::Vector3f(0.5f, 0.0f, -1.0f).normalized();
  for (Eigen::Index i = 0; i < n.cols(); ++i) {
    REQUIRE(n.col(i).norm() == Approx(1.0f).epsilon(1e-5));
    REQUIRE(n.col(i).dot(expected) > 0.9999f);
  }
  // A viewpoint above the plane flips them.
  eadreg::NormalOptions above;
  above.viewpoint = Eigen::Vector3f(0.0f, 0.0f, 20.0f);
  const eadreg::Points3f flipped = eadreg::estimate_normals(tree, above);
  CHECK(flipped.col(7).dot(expected) < -0.9999f);

  // Sphere of radius 10 around the sensor: normals point inwards.
  eadreg::Points3f sphere(3, 4000);
  std::normal_distribution<float> g(0.0f, 1.0f);
  for (Eigen::Index i = 0; i < sphere.cols(); ++i) sphere.col(i) = 10.0f * Eigen::Vector3f(g(rng), g(rng), g(rng)).normalized();
  const eadreg::KdTree3f sphere_tree(sphere);
  const eadreg::Points3f sn = eadreg::estimate_normals(sphere_tree, {{1.5f, 32}, Eigen::Vector3f::Zero()});
  for (Eigen::Index i = 0; i < sn.cols(); ++i) REQUIRE(sn.col(i).dot(-sphere.col(i).normalized()) > 0.99f);

  CHECK(eadreg::estimate_normals(tree, {}, 2) == n);  // threads do not change the result

  // Normals at positions equal those of the dense points there.
  const eadreg::Points3f at = eadreg::estimate_normals_at(tree, plane.leftCols(10));
  CHECK(at == n.leftCols(10));
}

TEST_CASE("local shape and degenerate neighbourhoods", "[features][normals]") {
  eadreg::Points3f line(3, 50);
  for (Eigen::Index i = 0; i < 50; ++i) line.col(i) = Eigen::Vector3f(0.1f * static_cast<float>(i), 2.0f, 1.0f);
  const eadreg::KdTree3f tree(line);
  const eadreg::LocalShape shape = eadreg::local_shape_at(tree, line.col(25), {1.0f, 0});
  CHECK(shape.neighbours == 19);  // 9 either side plus itself, strictly within 1 m
  CHECK(shape.eigenvalues(1) < 1e-6f);
  CHECK(shape.eigenvalues(2) > 0.05f);
  CHECK(std::abs(shape.normal.x()) < 1e-4f);  // perpendicular to the line

  // An isolated point: fewer than 3 points, the normal faces the viewpoint.
  eadreg::Points3f lonely(3, 4);
  lonely << 0, 0, 0, 50, 0, 0, 0, 0, 5, 0, 0, 0;
  const eadreg::KdTree3f lonely_tree(lonely);
  const eadreg::LocalShape alone = eadreg::local_shape_at(lonely_tree, Eigen::Vector3f(50, 0, 0), {1.0f, 0});
  CHECK(alone.degenerate());
  CHECK(alone.normal.isApprox(Eigen::Vector3f(-1, 0, 0)));
  const eadreg::Points3f n = eadreg::estimate_normals(lonely_tree);
  CHECK(n.allFinite());
  CHECK(n.colwise().norm().minCoeff() == Approx(1.0f));
}

TEST_CASE("normals reject bad input", "[features][normals]") {
  const eadreg::Points3f p = mixed_cloud(2, 50);
  const eadreg::KdTree3f tree(p);
  CHECK_THROWS_AS(eadreg::estimate_normals(tree, {{0.0f, 32}, Eigen::Vector3f::Zero()}), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::estimate_normals(tree, {{-1.0f, 32}, Eigen::Vector3f::Zero()}), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::estimate_normals(tree, {{std::numeric_limits<float>::quiet_NaN(), 32}, Eigen::Vector3f::Zero()}),
                  eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::estimate_normals(tree, {}, 0), eadreg::invalid_argument);
  eadreg::Points3f q = p.leftCols(3);
  q(2, 1) = std::numeric_limits<float>::infinity();
  CHECK_THROWS_AS(eadreg::estimate_normals_at(tree, q), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::local_shape_at(tree, q.col(1), {}), eadreg::invalid_argument);
}

TEST_CASE("geometric uncertainty grows with planarity and sparsity", "[features][uncertainty]") {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  auto plane = [&](int n, float extent) {
    eadreg::Points3f p(3, n);
    for (int i = 0; i < n; ++i) p.col(i) = Eigen::Vector3f(extent * (u(rng) - 0.5f), extent * (u(rng) - 0.5f), -1.7f);
    return p;
  };
  eadreg::Points3f corner(3, 600);  // three orthogonal faces meeting at the origin
  for (int i = 0; i < 600; ++i) {
    const float a = u(rng), b = u(rng);
    corner.col(i) = i % 3 == 0 ? Eigen::Vector3f(a, b, 0) : i % 3 == 1 ? Eigen::Vector3f(a, 0, b) : Eigen::Vector3f(0, a, b);
  }
  const eadreg::GeometricUncertainty unc{};
  const eadreg::Neighbourhood nb{0.8f, 0};
  const eadreg::Points3f dense_plane = plane(800, 2.0f);  // ~200 per m²
  const eadreg::Points3f sparse_plane = plane(40, 2.0f);  // ~10 per m²
  const Eigen::Vector3f at_plane(0.0f, 0.0f, -1.7f);
  const float u_dense = unc.at(eadreg::KdTree3f(dense_plane), at_plane, nb)(0);
  const float u_sparse = unc.at(eadreg::KdTree3f(sparse_plane), at_plane, nb)(0);
  const float u_corner = unc.at(eadreg::KdTree3f(corner), Eigen::Vector3f(0.05f, 0.05f, 0.05f), nb)(0);
  CHECK(u_sparse > u_dense);
  CHECK(u_dense > u_corner);
  CHECK(u_corner > 0.0f);
  CHECK(u_dense == Approx(unc.floor + 1.0f).margin(0.2f));  // planar, dense: ≈ floor + 1

  // Formula and its edge cases.
  eadreg::LocalShape empty;
  CHECK(unc(empty) == Approx(unc.maximum()));
  eadreg::LocalShape line;
  line.neighbours = 10;
  line.eigenvalues = Eigen::Vector3f(0.0f, 0.0f, 1.0f);
  CHECK(unc(line) == Approx(unc.floor + 0.5f));
  CHECK_THROWS_AS((eadreg::GeometricUncertainty{0.0f, 10.0f}.at(eadreg::KdTree3f(corner), corner, nb)), eadreg::invalid_argument);
  CHECK_THROWS_AS((eadreg::GeometricUncertainty{1e-3f, -1.0f}.at(eadreg::KdTree3f(corner), corner, nb)), eadreg::invalid_argument);
  CHECK_THROWS_AS(unc.at(eadreg::KdTree3f(corner), corner, {0.0f, 0}), eadreg::invalid_argument);
}

TEST_CASE("spatial hash neighbourhoods equal the k-d tree's", "[features][normals]") {
  const eadreg::Points3f cloud = mixed_cloud(11);
  const eadreg::KdTree3f tree(cloud);
  for (const eadreg::Neighbourhood nb : {eadreg::Neighbourhood{0.4f, 0}, eadreg::Neighbourhood{0.7f, 12}}) {
    const eadreg::detail::SpatialHash hash(cloud, nb.radius);
    std::vector<std::uint32_t> a, b;
    std::vector<float> da, db;
    for (Eigen::Index i = 0; i < cloud.cols(); i += 7) {
      const Eigen::Vector3f q = cloud.col(i) + Eigen::Vector3f(0.01f, -0.02f, 0.03f);
      eadreg::detail::gather_neighbourhood(tree, q, nb, a, da);
      hash.gather(q, nb, b, db);
      std::sort(a.begin(), a.end());
      std::sort(b.begin(), b.end());
      REQUIRE(a == b);
    }
  }
  // A small radius far from the origin (cell faces measured in double).
  eadreg::Points3f far = cloud * 0.01f;
  far.colwise() += Eigen::Vector3f(5000.0f, -3000.0f, 70.0f);
  const eadreg::KdTree3f far_tree(far);
  const eadreg::detail::SpatialHash far_hash(far, 0.004f);
  std::vector<std::uint32_t> a, b;
  std::vector<float> da, db;
  for (Eigen::Index i = 0; i < far.cols(); i += 5) {
    eadreg::detail::gather_neighbourhood(far_tree, far.col(i), {0.004f, 0}, a, da);
    far_hash.gather(far.col(i), {0.004f, 0}, b, db);
    std::sort(a.begin(), a.end());
    std::sort(b.begin(), b.end());
    REQUIRE(a == b);
  }
  // Two clusters 10 km apart: too many cells for a dense grid, so the hashed cells are used.
  eadreg::Points3f split(3, 2 * cloud.cols());
  split << cloud, (cloud.colwise() + Eigen::Vector3f(1e4f, 0.0f, 0.0f));
  const eadreg::KdTree3f split_tree(split);
  const eadreg::detail::SpatialHash split_hash(split, 0.5f);
  for (Eigen::Index i = 0; i < split.cols(); i += 13) {
    eadreg::detail::gather_neighbourhood(split_tree, split.col(i), {0.5f, 0}, a, da);
    split_hash.gather(split.col(i), {0.5f, 0}, b, db);
    std::sort(a.begin(), a.end());
    std::sort(b.begin(), b.end());
    REQUIRE(a == b);
  }
  // So normals through either path agree.
  const eadreg::Points3f n = eadreg::estimate_normals(tree);
  for (Eigen::Index i = 0; i < cloud.cols(); i += 11) {
    REQUIRE(eadreg::local_shape_at(tree, cloud.col(i), eadreg::NormalOptions{}.neighbourhood).normal.isApprox(n.col(i), 1e-5f));
  }
}

TEST_CASE("FPFH angle bins equal Open3D's atan2 binning", "[features][fpfh]") {
  constexpr double pi = 3.14159265358979323846;
  auto open3d_bin = [&](double y, double x) {
    const int b = static_cast<int>(std::floor(11 * (std::atan2(y, x) + pi) / (2.0 * pi)));
    return b < 0 ? 0 : (b >= 11 ? 10 : b);
  };
  std::mt19937_64 rng(12);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int i = 0; i < 200000; ++i) {
    const double y = u(rng), x = u(rng);
    REQUIRE(eadreg::detail::angle_bin(y, x) == open3d_bin(y, x));
  }
  for (double y : {0.0, -0.0, 1.0, -1.0})
    for (double x : {0.0, -0.0, 1.0, -1.0}) REQUIRE(eadreg::detail::angle_bin(y, x) == open3d_bin(y, x));
  for (int k = 0; k <= 11; ++k) {  // just either side of each sector edge
    const double edge = -pi + 2.0 * pi * k / 11.0;
    for (double eps : {-1e-9, 1e-9}) {
      REQUIRE(eadreg::detail::angle_bin(std::sin(edge + eps), std::cos(edge + eps)) ==
              open3d_bin(std::sin(edge + eps), std::cos(edge + eps)));
    }
  }
}

TEST_CASE("FPFH of a plane is the analytic histogram", "[features][fpfh]") {
  eadreg::Points3f grid(3, 400);
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<float> u(-2.0f, 2.0f);
  for (Eigen::Index i = 0; i < grid.cols(); ++i) grid.col(i) = Eigen::Vector3f(u(rng), u(rng), -1.7f);
  const eadreg::KdTree3f tree(grid);
  const eadreg::Points3f normals = eadreg::Points3f::Zero(3, grid.cols()).colwise() + Eigen::Vector3f::UnitZ();
  const eadreg::Descriptors f = eadreg::compute_fpfh(tree, normals, {{0.5f, 0}, 1, false});
  // All pairs are coplanar with equal normals: f0 = 0, f1 = 0, f2 = 0, i.e.
  // the middle bin of every sub-histogram: SPFH 100 there, FPFH 200.
  for (Eigen::Index i = 0; i < f.cols(); ++i) {
    Eigen::VectorXf expected = Eigen::VectorXf::Zero(33);
    expected(5) = expected(16) = expected(27) = 200.0f;
    REQUIRE((f.col(i) - expected).cwiseAbs().maxCoeff() < 1e-3f);
  }
}

TEST_CASE("FPFH matches Open3D's compute_fpfh_feature", "[features][fpfh][open3d]") {
  const eadreg::Points3f cloud = mixed_cloud(5);
  const eadreg::KdTree3f tree(cloud);
  const eadreg::Points3f normals = eadreg::estimate_normals(tree, {{0.5f, 32}, Eigen::Vector3f::Zero()});
  for (int max_nn : {0, 24}) {
    const float radius = 0.6f;
    DYNAMIC_SECTION("max_nn " << max_nn) {
      Eigen::MatrixXd reference;
      if (!open3d_fpfh(cloud, normals, radius, max_nn, reference)) return;
      const eadreg::Descriptors ours =
          eadreg::compute_fpfh(tree, normals, {{radius, static_cast<std::size_t>(max_nn)}, 1, false});
      // Absolute tolerance 1e-4 on Open3D's raw scale (sub-histograms sum to 200).
      const double worst = (ours.cast<double>() - reference).cwiseAbs().maxCoeff();
      INFO("largest absolute difference " << worst << " over " << ours.cols() << " points");
      CHECK(worst < 1e-4);
      CHECK(reference.maxCoeff() > 50.0);  // a real comparison, not of zeros
      CHECK((reference.colwise().sum().array() > 0).count() > ours.cols() * 9 / 10);
    }
  }
}

TEST_CASE("FPFH at superpoints equals the FPFH of those dense points", "[features][fpfh]") {
  const eadreg::Points3f cloud = mixed_cloud(6);
  const eadreg::KdTree3f tree(cloud);
  const eadreg::NormalOptions normal_options{{0.5f, 32}, Eigen::Vector3f::Zero()};
  const eadreg::Points3f normals = eadreg::estimate_normals(tree, normal_options);
  const eadreg::FpfhOptions options{{0.6f, 0}, 1, false};
  const eadreg::Descriptors all = eadreg::compute_fpfh(tree, normals, options);

  const auto picks = eadreg::Wfps<>{}(cloud, 64);
  eadreg::Points3f queries(3, 64), query_normals(3, 64);
  for (Eigen::Index j = 0; j < 64; ++j) {
    queries.col(j) = cloud.col(picks[static_cast<std::size_t>(j)]);
    query_normals.col(j) = normals.col(picks[static_cast<std::size_t>(j)]);
  }
  const eadreg::Descriptors at = eadreg::compute_fpfh(tree, normals, queries, query_normals, options);
  for (Eigen::Index j = 0; j < 64; ++j) REQUIRE(at.col(j) == all.col(picks[static_cast<std::size_t>(j)]));

  // The descriptor policy computes the same normals lazily.
  eadreg::FpfhDescriptor policy;
  policy.normals = normal_options;
  policy.min_neighbours = 1;
  policy.l2_normalize = false;
  const eadreg::DescriptorSet raw = policy.compute(cloud, tree, queries, 0.6f);
  REQUIRE(raw.descriptors.rows() == eadreg::FpfhDescriptor::dimension);
  REQUIRE(raw.descriptors.cols() == 64);
  CHECK((raw.descriptors - at).cwiseAbs().maxCoeff() == 0.0f);
  REQUIRE(raw.uncertainty.size() == 64);
  CHECK(raw.uncertainty.minCoeff() > 0.0f);

  policy.l2_normalize = true;
  const eadreg::DescriptorSet unit = policy.compute(cloud, tree, queries, 0.6f);
  for (Eigen::Index j = 0; j < 64; ++j) {
    const Eigen::Vector3f sums = sub_histogram_sums(raw.descriptors.col(j));
    if (sums.isZero()) continue;
    CHECK(sums.isApprox(Eigen::Vector3f::Constant(200.0f), 1e-4f));
    CHECK(unit.descriptors.col(j).norm() == Approx(1.0f).epsilon(1e-5));
    CHECK(unit.descriptors.col(j).isApprox(raw.descriptors.col(j).normalized(), 1e-5f));
  }
  CHECK(unit.uncertainty == raw.uncertainty);
}

TEST_CASE("FPFH is invariant to a rotation of the scan", "[features][fpfh]") {
  const eadreg::Points3f cloud = mixed_cloud(7);
  const eadreg::KdTree3f tree(cloud);
  const eadreg::Points3f normals = eadreg::estimate_normals(tree, {{0.5f, 32}, Eigen::Vector3f::Zero()});
  // 90° about z: (x, y, z) -> (-y, x, z), exact in float.
  Eigen::Matrix3f R;
  R << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  const eadreg::Points3f rotated = R * cloud;
  const eadreg::KdTree3f rotated_tree(rotated);
  const eadreg::FpfhOptions options{{0.6f, 0}, 1, false};
  const eadreg::Descriptors a = eadreg::compute_fpfh(tree, normals, options);
  const eadreg::Descriptors b = eadreg::compute_fpfh(rotated_tree, R * normals, options);
  CHECK((a - b).cwiseAbs().maxCoeff() < 1e-3f);
}

TEST_CASE("FPFH of empty and sparse neighbourhoods is defined", "[features][fpfh]") {
  eadreg::Points3f cloud = mixed_cloud(8, 150);
  eadreg::Points3f with_far(3, cloud.cols() + 3);
  with_far << cloud, Eigen::Vector3f(40, 40, 0), Eigen::Vector3f(40.2f, 40, 0), Eigen::Vector3f(40, 40.3f, 0);
  const eadreg::KdTree3f tree(with_far);
  eadreg::Points3f superpoints(3, 3);
  superpoints << Eigen::Vector3f(-40, 0, 0), Eigen::Vector3f(40, 40, 0), Eigen::Vector3f(4, 0, 1);
  eadreg::FpfhDescriptor policy;  // min_neighbours 3
  const eadreg::DescriptorSet set = policy.compute(with_far, tree, superpoints, 0.6f);
  CHECK(set.descriptors.col(0).isZero());  // nothing within 0.6 m
  CHECK(set.descriptors.col(1).isZero());  // two neighbours < 3
  CHECK(set.uncertainty(0) == Approx(policy.uncertainty.maximum()));
  CHECK(set.uncertainty(1) == Approx(policy.uncertainty.maximum()));
  CHECK(set.descriptors.col(2).norm() == Approx(1.0f));  // on the sphere cap
  CHECK(set.uncertainty(2) < set.uncertainty(1));
  CHECK(set.descriptors.allFinite());

  // With min_neighbours 1 the point with two neighbours gets a histogram.
  policy.min_neighbours = 1;
  CHECK_FALSE(policy.compute(with_far, tree, superpoints, 0.6f).descriptors.col(1).isZero());
}

TEST_CASE("FPFH with duplicate points stays finite and normalised", "[features][fpfh]") {
  const eadreg::Points3f base = mixed_cloud(9, 150);
  eadreg::Points3f doubled(3, 2 * base.cols());
  doubled << base, base;  // padding by repetition, as the preprocess stage does
  const eadreg::KdTree3f tree(doubled);
  const eadreg::Points3f normals = eadreg::estimate_normals(tree, {{0.5f, 32}, Eigen::Vector3f::Zero()});
  const eadreg::Descriptors f = eadreg::compute_fpfh(tree, normals, {{0.6f, 0}, 1, false});
  REQUIRE(f.allFinite());
  for (Eigen::Index i = 0; i < f.cols(); ++i) {
    const Eigen::Vector3f sums = sub_histogram_sums(f.col(i));
    if (!sums.isZero()) REQUIRE(sums.isApprox(Eigen::Vector3f::Constant(200.0f), 1e-4f));
  }
  // A point and its copy have the same descriptor.
  CHECK((f.leftCols(base.cols()) - f.rightCols(base.cols())).cwiseAbs().maxCoeff() < 1e-3f);
}

TEST_CASE("FPFH rejects bad input", "[features][fpfh]") {
  const eadreg::Points3f cloud = mixed_cloud(10, 60);
  const eadreg::KdTree3f tree(cloud);
  const eadreg::Points3f normals = eadreg::estimate_normals(tree);
  CHECK_THROWS_AS(eadreg::compute_fpfh(tree, normals, {{0.0f, 0}, 1, false}), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::compute_fpfh(tree, normals, {{-0.5f, 0}, 1, false}), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::compute_fpfh(tree, normals.leftCols(10)), eadreg::invalid_argument);
  eadreg::Points3f bad_normals = normals;
  bad_normals(0, 3) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS(eadreg::compute_fpfh(tree, bad_normals), eadreg::invalid_argument);
  eadreg::Points3f queries = cloud.leftCols(4);
  CHECK_THROWS_AS(eadreg::compute_fpfh(tree, normals, queries, normals.leftCols(3)), eadreg::invalid_argument);
  queries(1, 2) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS(eadreg::compute_fpfh(tree, normals, queries, normals.leftCols(4)), eadreg::invalid_argument);

  const eadreg::FpfhDescriptor policy;
  CHECK_THROWS_AS(policy.compute(cloud, tree, cloud.leftCols(4), 0.0f), eadreg::invalid_argument);
  CHECK_THROWS_AS(policy.compute(cloud, tree, cloud.leftCols(4), std::numeric_limits<float>::infinity()),
                  eadreg::invalid_argument);
  CHECK_THROWS_AS(policy.compute(cloud, tree, queries, 0.5f), eadreg::invalid_argument);
  CHECK_THROWS_AS(policy.compute(cloud.leftCols(20), tree, cloud.leftCols(4), 0.5f), eadreg::invalid_argument);
  CHECK_THROWS_AS(policy.compute(cloud, tree, eadreg::Points3f(3, 0), 0.5f), eadreg::invalid_argument);
}

namespace {
struct RuntimeSizedDescriptor {  // a stand-in for a learned descriptor whose size comes from its weights
  int size = 64;
  int dimension() const { return size; }
};
}  // namespace

TEST_CASE("descriptor_dimension reads compile-time and run-time sizes", "[features]") {
  CHECK(eadreg::descriptor_dimension(eadreg::FpfhDescriptor{}) == 33);
  CHECK(eadreg::descriptor_dimension(RuntimeSizedDescriptor{128}) == 128);
}

TEST_CASE("compute_levels equals one compute per level", "[features][fpfh]") {
  const eadreg::Points3f cloud = mixed_cloud(13);
  const eadreg::KdTree3f tree(cloud);
  const auto l1 = eadreg::Wfps<>{}(cloud, 80);
  eadreg::Points3f a(3, 80), b(3, 20);
  for (Eigen::Index j = 0; j < 80; ++j) a.col(j) = cloud.col(l1[static_cast<std::size_t>(j)]);
  b = a.leftCols(20);
  const eadreg::FpfhDescriptor policy{};
  const auto levels = policy.compute_levels(cloud, tree, {a, b, b}, {0.6f, 0.6f, 0.9f});
  REQUIRE(levels.size() == 3);
  CHECK(levels[0].descriptors == policy.compute(cloud, tree, a, 0.6f).descriptors);
  CHECK(levels[1].descriptors == levels[0].descriptors.leftCols(20));  // nested level, same radius
  CHECK(levels[2].descriptors == policy.compute(cloud, tree, b, 0.9f).descriptors);
  CHECK(levels[2].uncertainty == policy.compute(cloud, tree, b, 0.9f).uncertainty);
  CHECK_THROWS_AS(policy.compute_levels(cloud, tree, {a, b}, {0.6f}), eadreg::invalid_argument);
}

namespace {
/// Points on an axis-aligned rectangle {x0..x1} x {y0..y1} at height z, or on
/// a vertical wall x = x0 (y0..y1, z0..z1) when `wall`.
void add_grid(std::vector<Eigen::Vector3f>& pts, float a0, float a1, float b0, float b1, float c, bool wall, float step = 0.3f) {
  for (float a = a0; a <= a1; a += step) {
    for (float b = b0; b <= b1; b += step) pts.emplace_back(wall ? Eigen::Vector3f(c, a, b) : Eigen::Vector3f(a, b, c));
  }
}
eadreg::Points3f to_matrix(const std::vector<Eigen::Vector3f>& pts) {
  eadreg::Points3f m(3, static_cast<Eigen::Index>(pts.size()));
  for (std::size_t i = 0; i < pts.size(); ++i) m.col(static_cast<Eigen::Index>(i)) = pts[i];
  return m;
}
}  // namespace

TEST_CASE("ground superpoints: the horizontal surface at the ground level only", "[features][ground]") {
  // Ground at z = -1.7, a wall at x = 8 and a flat roof 3 m above the ground.
  std::vector<Eigen::Vector3f> pts;
  add_grid(pts, -10.0f, 10.0f, -10.0f, 10.0f, -1.7f, false);
  add_grid(pts, -10.0f, 10.0f, -1.7f, 4.0f, 8.0f, true);
  add_grid(pts, 2.0f, 5.0f, 2.0f, 5.0f, 1.3f, false);
  const eadreg::Points3f dense = to_matrix(pts);
  const eadreg::KdTree3f tree(dense);
  // 12 superpoints on the ground, one on the wall, one on the roof.
  eadreg::Points3f queries(3, 14);
  for (Eigen::Index i = 0; i < 12; ++i) queries.col(i) << -6.0f + static_cast<float>(i), 0.3f * static_cast<float>(i % 4), -1.7f;
  queries.col(12) << 8.0f, 0.0f, 1.0f;
  queries.col(13) << 3.5f, 3.5f, 1.3f;
  std::vector<bool> expected(14, true);
  expected[12] = expected[13] = false;
  CHECK(eadreg::ground_superpoints(tree, queries, {}) == expected);
  // A band that reaches the roof masks it too.
  eadreg::GroundMaskOptions wide;
  wide.band_m = 3.5f;
  expected[13] = true;
  CHECK(eadreg::ground_superpoints(tree, queries, {}, wide) == expected);
  // Fewer horizontal superpoints than min_horizontal: no ground level, nothing masked.
  eadreg::GroundMaskOptions strict;
  strict.min_horizontal = 14;
  CHECK(eadreg::ground_superpoints(tree, queries, {}, strict) == std::vector<bool>(14, false));
  eadreg::GroundMaskOptions bad;
  bad.band_m = -1.0f;
  CHECK_THROWS_AS(eadreg::ground_superpoints(tree, queries, {}, bad), eadreg::invalid_argument);
  // Given normals: the same mask; one normal per superpoint.
  const eadreg::Points3f normals = eadreg::estimate_normals_at(tree, queries);
  CHECK(eadreg::ground_superpoints(queries, normals, wide) == expected);
  CHECK_THROWS_AS(eadreg::ground_superpoints(queries, normals.leftCols(13)), eadreg::invalid_argument);
}

TEST_CASE("normals_from_knn: the k-d tree's neighbourhoods from a k-nearest table", "[features][normals]") {
  // A wall, a floor and a pole: neighbourhoods cut by the radius on the pole,
  // by the cap on the surfaces.
  std::vector<Eigen::Vector3f> pts;
  add_grid(pts, -5.0f, 5.0f, -5.0f, 5.0f, 0.0f, false, 0.2f);
  add_grid(pts, -5.0f, 5.0f, 0.0f, 3.0f, 5.0f, true, 0.2f);
  for (float z = 0.5f; z < 4.0f; z += 0.25f) pts.emplace_back(-3.0f, -3.0f, z);
  // Jittered, so that no two neighbours tie in distance.
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> jitter(-0.03f, 0.03f);
  for (Eigen::Vector3f& p : pts) p += Eigen::Vector3f(jitter(rng), jitter(rng), jitter(rng));
  const eadreg::Points3f dense = to_matrix(pts);
  const eadreg::KdTree3f tree(dense);
  const eadreg::Points3f queries = dense(Eigen::all, Eigen::seq(0, dense.cols() - 1, 7));
  Eigen::Matrix<std::uint32_t, Eigen::Dynamic, Eigen::Dynamic> knn;
  Eigen::MatrixXf d2;
  tree.knn_batch(queries, 40, knn, d2);
  eadreg::NormalOptions options;
  options.neighbourhood = {0.5f, 24};
  const eadreg::Points3f expected = eadreg::estimate_normals_at(tree, queries, options);
  CHECK((eadreg::normals_from_knn(dense, queries, knn, d2, options) - expected).cwiseAbs().maxCoeff() < 1e-6f);
  // The table must hold the cap; shapes must agree; indices must be in the cloud.
  options.neighbourhood.max_neighbours = 41;
  CHECK_THROWS_AS(eadreg::normals_from_knn(dense, queries, knn, d2, options), eadreg::invalid_argument);
  options.neighbourhood.max_neighbours = 0;
  CHECK_THROWS_AS(eadreg::normals_from_knn(dense, queries, knn, d2, options), eadreg::invalid_argument);
  options.neighbourhood.max_neighbours = 24;
  CHECK_THROWS_AS(eadreg::normals_from_knn(dense, queries.leftCols(3), knn, d2, options), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::normals_from_knn(dense.leftCols(10), queries, knn, d2, options), eadreg::invalid_argument);
}

TEST_CASE("principal_stds of a rotated box far from the origin are its axes' standard deviations", "[features][degeneracy]") {
  // Uniform on a box of sides 40, 6 and 0.02 m (std = side / sqrt(12)),
  // turned and 900 m away: the one-pass moments must not lose the thin axis.
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> unit(-0.5f, 0.5f);
  const Eigen::Matrix3f R = Eigen::AngleAxisf(0.7f, Eigen::Vector3f(1, 2, 3).normalized()).toRotationMatrix();
  const Eigen::Vector3f offset(600.0f, -650.0f, 80.0f);
  eadreg::Points3f cloud(3, 200000);
  for (Eigen::Index i = 0; i < cloud.cols(); ++i) {
    cloud.col(i) = R * Eigen::Vector3f(40.0f * unit(rng), 6.0f * unit(rng), 0.02f * unit(rng)) + offset;
  }
  const Eigen::Vector3d stds = eadreg::principal_stds(cloud);
  const double root12 = std::sqrt(12.0);
  CHECK(stds(0) == Approx(0.02 / root12).epsilon(0.02));
  CHECK(stds(1) == Approx(6.0 / root12).epsilon(0.01));
  CHECK(stds(2) == Approx(40.0 / root12).epsilon(0.01));
  CHECK(eadreg::principal_stds(eadreg::Points3f(3, 0)).isZero());
}

TEST_CASE("degeneracy: lines and planes are degenerate, a tunnel has weak normals, a closed corridor only its shift invariance", "[features][degeneracy]") {
  std::vector<Eigen::Vector3f> line, plane, tunnel, room;
  for (int i = 0; i < 300; ++i) line.emplace_back(0.1f * static_cast<float>(i), 0.05f * static_cast<float>(i), 0.0f);
  add_grid(plane, -10.0f, 10.0f, -10.0f, 10.0f, 0.0f, false);
  // Tunnel along x: floor, ceiling and two walls, nothing facing x.
  add_grid(tunnel, -15.0f, 15.0f, -3.0f, 3.0f, 0.0f, false);
  add_grid(tunnel, -15.0f, 15.0f, -3.0f, 3.0f, 5.0f, false);
  for (float x = -15.0f; x <= 15.0f; x += 0.3f) {
    for (float z = 0.0f; z <= 5.0f; z += 0.3f) {
      tunnel.emplace_back(x, -3.0f, z);
      tunnel.emplace_back(x, 3.0f, z);
    }
  }
  room = tunnel;  // close both ends
  add_grid(room, -3.0f, 3.0f, 0.0f, 5.0f, -15.0f, true);
  add_grid(room, -3.0f, 3.0f, 0.0f, 5.0f, 15.0f, true);
  const auto check = [](const std::vector<Eigen::Vector3f>& pts) {
    const eadreg::Points3f m = to_matrix(pts);
    return eadreg::check_degeneracy(eadreg::KdTree3f(m));
  };
  const eadreg::CloudDegeneracy l = check(line), p = check(plane), t = check(tunnel), r = check(room);
  CHECK(l.degenerate);
  CHECK_FALSE(l.weak_normals);
  CHECK_THAT(l.reason, Catch::StartsWith("is collinear"));
  CHECK(p.degenerate);
  CHECK_THAT(p.reason, Catch::StartsWith("is planar"));
  CHECK(p.axis_std_m(2) < 1e-6);
  CHECK_FALSE(t.degenerate);  // the pair decides (WeakAxisCheck)
  CHECK(t.weak_normals);
  CHECK_THAT(t.reason, Catch::StartsWith("has surface normals that leave translation along"));
  CHECK(std::abs(t.weakest_direction.x()) > 0.99);
  CHECK(t.normal_spread < 0.02);
  CHECK(t.shift_invariance > 0.6);
  // Closed at both ends, the 30 m corridor's spread is healthy, but most of
  // its structure (the side walls) stays on itself shifted 2 m along it: the
  // pair decides (its end walls hold the answer).
  CHECK_FALSE(r.degenerate);
  CHECK(r.normal_spread > 0.02);
  CHECK(r.shift_invariance > 0.6);
  CHECK(r.weak_normals);
  CHECK_THAT(r.reason, Catch::StartsWith("looks alike shifted 2.0 m along ("));
  // The same corridor as a cloud in units of 0.5 m (a scene scale of 0.5):
  // the message speaks metres.
  eadreg::DegeneracyOptions halves;
  halves.metres_per_unit = 0.5;
  const eadreg::CloudDegeneracy r_halves = eadreg::check_degeneracy(eadreg::KdTree3f(to_matrix(room)), halves);
  CHECK(r_halves.shift_invariance == r.shift_invariance);
  CHECK_THAT(r_halves.reason, Catch::StartsWith("looks alike shifted 1.0 m along ("));
  eadreg::DegeneracyOptions no_invariance;
  no_invariance.max_shift_invariance = 2.0;
  const eadreg::CloudDegeneracy r_spread_only = eadreg::check_degeneracy(eadreg::KdTree3f(to_matrix(room)), no_invariance);
  CHECK_FALSE(r_spread_only.weak_normals);
  CHECK(r_spread_only.reason.empty());
  eadreg::DegeneracyOptions bad;
  bad.invariance_shift_m = 0.0;
  CHECK_THROWS_AS(eadreg::check_degeneracy(eadreg::KdTree3f(to_matrix(room)), bad), eadreg::invalid_argument);
  bad = {};
  bad.metres_per_unit = 0.0;
  CHECK_THROWS_AS(eadreg::check_degeneracy(eadreg::KdTree3f(to_matrix(room)), bad), eadreg::invalid_argument);
  eadreg::Points3f two(3, 2);
  two.setZero();
  CHECK_THROWS_AS(eadreg::check_degeneracy(eadreg::KdTree3f(two)), eadreg::invalid_argument);
}
