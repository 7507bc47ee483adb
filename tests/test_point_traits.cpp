#include <catch2/catch.hpp>

#include <array>
#include <vector>

#include <eadreg/core/point_traits.hpp>

namespace user_space {
// A user's own point with extra fields, like pcl::PointXYZI.
struct LidarPoint {
  float x, y, z, intensity;
};
// A type without x/y/z members: supported through a specialisation.
struct Packed {
  std::array<double, 3> xyz;
};
struct PackedCloud {
  std::vector<Packed> items;
};
}  // namespace user_space

template <>
struct eadreg::point_traits<user_space::Packed> {
  static constexpr bool is_specialized = true;
  static Eigen::Vector3f xyz(const user_space::Packed& p) { return Eigen::Vector3d(p.xyz[0], p.xyz[1], p.xyz[2]).cast<float>(); }
};
template <>
struct eadreg::cloud_traits<user_space::PackedCloud> {
  static constexpr bool is_specialized = true;
  static std::size_t size(const user_space::PackedCloud& c) { return c.items.size(); }
  static Eigen::Vector3f point(const user_space::PackedCloud& c, std::size_t i) {
    return eadreg::point_xyz(c.items[i]);
  }
};

namespace {
eadreg::Points3f expected_cloud() {
  eadreg::Points3f m(3, 2);
  m << 1, 4, 2, 5, 3, 6;
  return m;
}
}  // namespace

TEST_CASE("struct with x y z members in the user's namespace", "[traits]") {
  std::vector<user_space::LidarPoint> cloud{{1, 2, 3, 9}, {4, 5, 6, 9}};
  CHECK(eadreg::cloud_size(cloud) == 2);
  CHECK(eadreg::to_points3f(cloud).isApprox(expected_cloud()));
  CHECK(eadreg::point_xyz(cloud[1]).isApprox(Eigen::Vector3d(4, 5, 6)));
}

TEST_CASE("user specialisation of point and cloud traits", "[traits]") {
  user_space::PackedCloud cloud{{{{1, 2, 3}}, {{4, 5, 6}}}};
  CHECK(eadreg::to_points3f(cloud).isApprox(expected_cloud()));
  std::vector<user_space::Packed> as_vector = cloud.items;
  CHECK(eadreg::to_points3f(as_vector).isApprox(expected_cloud()));
}

TEMPLATE_TEST_CASE("Eigen fixed vectors as points", "[traits]", Eigen::Vector3f, Eigen::Vector3d, Eigen::Vector4f,
                   Eigen::Vector4d) {
  using Scalar = typename TestType::Scalar;
  TestType a = TestType::Zero(), b = TestType::Zero();
  a.template head<3>() << Scalar(1), Scalar(2), Scalar(3);
  b.template head<3>() << Scalar(4), Scalar(5), Scalar(6);
  if constexpr (TestType::SizeAtCompileTime == 4) {
    a(3) = Scalar(7);  // the fourth coordinate is ignored
  }
  std::vector<TestType, Eigen::aligned_allocator<TestType>> aligned{a, b};
  CHECK(eadreg::to_points3f(aligned).isApprox(expected_cloud()));
  std::vector<TestType> plain{a, b};
  CHECK(eadreg::to_points3f(plain).isApprox(expected_cloud()));
}

TEST_CASE("Eigen matrices 3xN and Nx3", "[traits]") {
  const eadreg::Points3f expected = expected_cloud();
  Eigen::Matrix3Xd m3n = expected.cast<double>();
  CHECK(eadreg::to_points3f(m3n).isApprox(expected));
  Eigen::MatrixX3f mn3 = expected.transpose();
  CHECK(eadreg::to_points3f(mn3).isApprox(expected));
  Eigen::MatrixXf dynamic_3n = expected;
  CHECK(eadreg::to_points3f(dynamic_3n).isApprox(expected));
  Eigen::MatrixXd dynamic_n3 = expected.transpose().cast<double>();
  CHECK(eadreg::to_points3f(dynamic_n3).isApprox(expected));
  Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor> row_major = expected.transpose();
  CHECK(eadreg::to_points3f(row_major).isApprox(expected));
}

TEST_CASE("a dynamic matrix that is neither 3xN nor Nx3 is rejected", "[traits]") {
  Eigen::MatrixXf bad(4, 5);
  bad.setZero();
  CHECK_THROWS_AS(eadreg::to_points3f(bad), eadreg::invalid_argument);
}

TEST_CASE("traits detection", "[traits]") {
  STATIC_REQUIRE(eadreg::point_traits<user_space::LidarPoint>::is_specialized);
  STATIC_REQUIRE(!eadreg::point_traits<int>::is_specialized);
  STATIC_REQUIRE(!eadreg::point_traits<Eigen::Vector2f>::is_specialized);
  STATIC_REQUIRE(!eadreg::cloud_traits<std::vector<int>>::is_specialized);
  STATIC_REQUIRE(eadreg::cloud_traits<Eigen::Matrix3Xf>::is_specialized);
}

TEST_CASE("to_points3d keeps double coordinates exact (UTM-sized)", "[traits]") {
  const std::vector<Eigen::Vector3d> cloud{{456000.123456789, 5429000.987654321, 115.5}};
  const eadreg::Points3d exact = eadreg::to_points3d(cloud);
  CHECK(exact(0, 0) == 456000.123456789);
  CHECK(exact(1, 0) == 5429000.987654321);
  Eigen::Matrix3Xd matrix(3, 1);
  matrix << 456000.123456789, 5429000.987654321, 115.5;
  CHECK(eadreg::to_points3d(matrix) == matrix);
  // A user specialisation that returns float still converts.
  const user_space::PackedCloud packed{{{{1, 2, 3}}}};
  CHECK(eadreg::to_points3d(packed) == eadreg::Points3d(Eigen::Vector3d(1, 2, 3)));
}
