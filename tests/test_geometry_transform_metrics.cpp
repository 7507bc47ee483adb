#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include <eadreg/core/metrics.hpp>
#include <eadreg/core/transform.hpp>

namespace {
constexpr double kPi = 3.14159265358979323846;

eadreg::Transform rotation_z(double degrees, const Eigen::Vector3d& t = Eigen::Vector3d::Zero()) {
  return eadreg::make_transform(Eigen::AngleAxisd(degrees * kPi / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix(), t);
}
}  // namespace

TEST_CASE("make_transform and inverse_rigid", "[geometry][transform]") {
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Eigen::Vector3d t(1.0, -2.0, 0.5);
  const eadreg::Transform T = eadreg::make_transform(R, t);
  CHECK(T.topLeftCorner<3, 3>() == R);
  CHECK(T.topRightCorner<3, 1>() == t);
  CHECK(T.row(3) == Eigen::RowVector4d(0, 0, 0, 1));
  const eadreg::Transform inv = eadreg::inverse_rigid(T);
  CHECK((inv * T - eadreg::Transform::Identity()).cwiseAbs().maxCoeff() < 1e-15);
  CHECK((T * inv - eadreg::Transform::Identity()).cwiseAbs().maxCoeff() < 1e-15);

  CHECK_THROWS_AS(eadreg::make_transform(2.0 * R, t), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::make_transform(-R, t), eadreg::invalid_argument);  // det = -1
  CHECK_THROWS_AS(eadreg::make_transform(R, Eigen::Vector3d(0, std::nan(""), 0)), eadreg::invalid_argument);
  eadreg::Transform not_rigid = T;
  not_rigid(3, 0) = 0.1;
  CHECK_THROWS_AS(eadreg::inverse_rigid(not_rigid), eadreg::invalid_argument);
  CHECK_FALSE(eadreg::is_rigid(not_rigid));
  CHECK(eadreg::is_rigid(T));
}

TEST_CASE("project_to_rotation returns the nearest rotation", "[geometry][transform]") {
  const Eigen::Matrix3d R = Eigen::AngleAxisd(1.2, Eigen::Vector3d(0, 1, 1).normalized()).toRotationMatrix();
  CHECK((eadreg::project_to_rotation(R) - R).cwiseAbs().maxCoeff() < 1e-14);
  Eigen::Matrix3d noisy = R;
  noisy(0, 1) += 1e-3;
  noisy(2, 2) -= 2e-3;
  const Eigen::Matrix3d projected = eadreg::project_to_rotation(noisy);
  CHECK(eadreg::is_rotation(projected, 1e-12));
  CHECK((projected - R).norm() < 3e-3);
  // A reflection becomes a proper rotation.
  const Eigen::Matrix3d mirror = Eigen::Vector3d(1, 1, -1).asDiagonal();
  CHECK(eadreg::project_to_rotation(mirror).determinant() == Approx(1.0));
  Eigen::Matrix3d bad = R;
  bad(1, 1) = std::numeric_limits<double>::infinity();
  CHECK_THROWS_AS(eadreg::project_to_rotation(bad), eadreg::invalid_argument);
}

TEST_CASE("rotation_angle_deg is accurate from tiny angles to 180 degrees", "[geometry][transform]") {
  for (double degrees : {0.0, 1e-7, 1e-3, 1.0, 45.0, 90.0, 179.0, 180.0}) {
    const Eigen::Matrix3d R =
        Eigen::AngleAxisd(degrees * kPi / 180.0, Eigen::Vector3d(3, -1, 2).normalized()).toRotationMatrix();
    CHECK(eadreg::rotation_angle_deg(R) == Approx(degrees).epsilon(1e-9).margin(1e-12));
  }
}

TEST_CASE("random_rigid_transform is seeded and within its bounds", "[geometry][transform]") {
  CHECK(eadreg::random_rigid_transform(std::uint64_t{5}, 30.0, 2.0) ==
        eadreg::random_rigid_transform(std::uint64_t{5}, 30.0, 2.0));
  CHECK(eadreg::random_rigid_transform(std::uint64_t{5}, 30.0, 2.0) !=
        eadreg::random_rigid_transform(std::uint64_t{6}, 30.0, 2.0));
  std::mt19937_64 rng(1);
  double largest_angle = 0.0, largest_translation = 0.0;
  for (int i = 0; i < 500; ++i) {
    const eadreg::Transform T = eadreg::random_rigid_transform(rng, 30.0, 2.0);
    REQUIRE(eadreg::is_rigid(T, 1e-12));
    const double angle = eadreg::rotation_angle_deg(T.topLeftCorner<3, 3>());
    const double translation = T.topRightCorner<3, 1>().norm();
    REQUIRE(angle <= 30.0 + 1e-9);
    REQUIRE(translation <= 2.0 + 1e-12);
    largest_angle = std::max(largest_angle, angle);
    largest_translation = std::max(largest_translation, translation);
  }
  // The bounds are used, not just respected.
  CHECK(largest_angle > 29.0);
  CHECK(largest_translation > 1.9);
  CHECK(eadreg::random_rigid_transform(std::uint64_t{1}, 0.0, 0.0) == eadreg::Transform::Identity());
  CHECK_THROWS_AS(eadreg::random_rigid_transform(std::uint64_t{1}, 181.0, 1.0), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::random_rigid_transform(std::uint64_t{1}, 10.0, -1.0), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::random_rigid_transform(std::uint64_t{1}, std::nan(""), 1.0), eadreg::invalid_argument);
}

TEST_CASE("transform_points applies R p + t to double clouds", "[geometry][transform]") {
  const eadreg::Transform T = rotation_z(90.0, Eigen::Vector3d(1, 2, 3));
  eadreg::Points3d p(3, 2);
  p << 1, 0, 0, 1, 0, 5;
  const eadreg::Points3d q = eadreg::transform_points(T, p);
  CHECK((q.col(0) - Eigen::Vector3d(1, 3, 3)).norm() < 1e-15);
  CHECK((q.col(1) - Eigen::Vector3d(0, 2, 8)).norm() < 1e-15);
}

TEST_CASE("RRE and RTE on known values", "[geometry][metrics]") {
  const eadreg::Transform gt = rotation_z(10.0, Eigen::Vector3d(5, 0, 0));
  const eadreg::Transform estimate = rotation_z(13.0, Eigen::Vector3d(6, 1, 1));
  CHECK(eadreg::relative_rotation_error_deg(estimate, gt) == Approx(3.0).epsilon(1e-9));
  CHECK(eadreg::relative_translation_error_m(estimate, gt) == Approx(std::sqrt(3.0)).epsilon(1e-12));
  // Rounding can push the cosine past 1; the clip keeps it at 0, not NaN.
  CHECK(eadreg::relative_rotation_error_deg(gt, gt) == 0.0);
  CHECK(eadreg::relative_rotation_error_deg(rotation_z(180.0), eadreg::Transform::Identity()) == Approx(180.0));

  const auto ok = eadreg::evaluate_pair(estimate, gt, 12.5);
  CHECK(ok.success);
  CHECK(ok.time_ms == 12.5);
  CHECK_FALSE(eadreg::evaluate_pair(rotation_z(16.0, Eigen::Vector3d(5, 0, 0)), gt).success);  // RRE 6°
  CHECK_FALSE(eadreg::evaluate_pair(rotation_z(10.0, Eigen::Vector3d(7, 0, 0)), gt).success);  // RTE = 2 m exactly
  CHECK(eadreg::evaluate_pair(rotation_z(10.0, Eigen::Vector3d(6.99, 0, 0)), gt).success);
  // Thresholds are parameters.
  CHECK_FALSE(eadreg::evaluate_pair(estimate, gt, std::nan(""), {1.0, 5.0}).success);
  CHECK_FALSE(eadreg::evaluate_pair(estimate, gt, std::nan(""), {2.0, 2.5}).success);

  eadreg::Transform nan_transform = gt;
  nan_transform(0, 0) = std::nan("");
  CHECK_THROWS_AS(eadreg::relative_rotation_error_deg(nan_transform, gt), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::relative_translation_error_m(gt, nan_transform), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::evaluate_pair(estimate, gt, -1.0), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::evaluate_pair(estimate, gt, 1.0, {0.0, 5.0}), eadreg::invalid_argument);
}

TEST_CASE("summarize: recall, stats over successes only, median time", "[geometry][metrics]") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::vector<eadreg::PairMetrics> pairs = {
      {1.0, 0.2, true, 10.0},
      {3.0, 0.4, true, 30.0},
      {40.0, 9.0, false, 20.0},  // a failure: excluded from the error stats
      {2.0, 0.6, true, nan},     // not timed
  };
  const auto s = eadreg::summarize(pairs);
  CHECK(s.pairs == 4);
  CHECK(s.successes == 3);
  CHECK(s.recall == Approx(0.75));
  CHECK(s.rre_mean_deg == Approx(2.0));
  CHECK(s.rre_std_deg == Approx(std::sqrt(2.0 / 3.0)));  // population std
  CHECK(s.rte_mean_m == Approx(0.4));
  CHECK(s.rte_std_m == Approx(std::sqrt(0.08 / 3.0)));
  CHECK(s.timed_pairs == 3);
  CHECK(s.time_median_ms == Approx(20.0));
  CHECK(s.time_mean_ms == Approx(20.0));

  pairs.push_back({0.5, 0.1, true, 50.0});  // even number of times: mean of the middle two
  CHECK(eadreg::summarize(pairs).time_median_ms == Approx(25.0));

  const auto none = eadreg::summarize({{40.0, 9.0, false, nan}});
  CHECK(none.recall == 0.0);
  CHECK(std::isnan(none.rte_mean_m));
  CHECK(std::isnan(none.time_median_ms));

  CHECK_THROWS_AS(eadreg::summarize({}), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::summarize({{nan, 0.1, false, 1.0}}), eadreg::invalid_argument);
}
