#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <random>

#include <eadreg/core/metrics.hpp>
#include <eadreg/core/transform.hpp>
#include <eadreg/solver/robust_kabsch.hpp>
#include <eadreg/solver/weighted_kabsch.hpp>

namespace {
using Status = eadreg::RigidSolveStatus;

eadreg::Points3d random_points(Eigen::Index n, double half_extent, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-half_extent, half_extent);
  eadreg::Points3d p(3, n);
  for (Eigen::Index i = 0; i < n; ++i) p.col(i) = Eigen::Vector3d(u(rng), u(rng), u(rng));
  return p;
}

/// T applied to `source`, each point moved by Gaussian noise of `sigma` per axis.
eadreg::Points3d noisy_image(const eadreg::Transform& T, const eadreg::Points3d& source, double sigma, std::mt19937_64& rng) {
  std::normal_distribution<double> noise(0.0, sigma);
  eadreg::Points3d target = eadreg::transform_points(T, source);
  for (Eigen::Index i = 0; i < target.cols(); ++i) target.col(i) += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
  return target;
}

double max_abs_diff(const eadreg::Transform& a, const eadreg::Transform& b) { return (a - b).cwiseAbs().maxCoeff(); }

double weighted_cost(const eadreg::Transform& T, const eadreg::Points3d& p, const eadreg::Points3d& q,
                     const Eigen::VectorXd& w) {
  return (eadreg::transform_points(T, p) - q).colwise().squaredNorm().dot(w);
}
}  // namespace

TEST_CASE("weighted_kabsch recovers random transforms to 1e-9", "[geometry][solver]") {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> weight(0.1, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    const eadreg::Transform T_gt = eadreg::random_rigid_transform(rng, 180.0, 30.0);
    const eadreg::Points3d source = random_points(200, 50.0, rng);
    const eadreg::Points3d target = eadreg::transform_points(T_gt, source);
    Eigen::VectorXd w(200);
    for (Eigen::Index i = 0; i < w.size(); ++i) w(i) = weight(rng);
    const auto result = eadreg::weighted_kabsch(source, target, w);
    REQUIRE(result.ok());
    CHECK(max_abs_diff(result.T_target_source, T_gt) < 1e-9);
    CHECK(result.weighted_rms_residual < 1e-9);
    CHECK(eadreg::is_rigid(result.T_target_source, 1e-12));
    CHECK(result.nonzero_weights == 200);
    CHECK(result.singular_values(0) >= result.singular_values(1));
    CHECK(result.singular_values(1) >= result.singular_values(2));
  }
}

TEST_CASE("weighted_kabsch ignores outliers with weight zero", "[geometry][solver]") {
  std::mt19937_64 rng(12);
  for (int trial = 0; trial < 10; ++trial) {
    const eadreg::Transform T_gt = eadreg::random_rigid_transform(rng, 90.0, 10.0);
    const eadreg::Points3d source = random_points(300, 40.0, rng);
    eadreg::Points3d target = eadreg::transform_points(T_gt, source);
    Eigen::VectorXd w = Eigen::VectorXd::Ones(300);
    const eadreg::Points3d junk = random_points(300, 100.0, rng);
    for (Eigen::Index i = 0; i < 300; i += 3) {  // a third are outliers
      target.col(i) = junk.col(i);
      w(i) = 0.0;
    }
    const auto result = eadreg::weighted_kabsch(source, target, w);
    REQUIRE(result.ok());
    CHECK(max_abs_diff(result.T_target_source, T_gt) < 1e-9);
    CHECK(result.nonzero_weights == 200);
    CHECK(result.effective_points == Approx(200.0));
    // With the same outliers at full weight the answer is wrong: the test
    // really depends on the weights.
    const auto unweighted = eadreg::weighted_kabsch(source, target, Eigen::VectorXd::Ones(300));
    CHECK(max_abs_diff(unweighted.T_target_source, T_gt) > 1e-3);
  }
}

TEST_CASE("weighted_kabsch accepts float input and weights", "[geometry][solver]") {
  std::mt19937_64 rng(13);
  const eadreg::Transform T_gt = eadreg::random_rigid_transform(rng, 45.0, 5.0);
  const eadreg::Points3d source = random_points(500, 20.0, rng);
  const eadreg::Points3f source_f = source.cast<float>();
  const eadreg::Points3f target_f = eadreg::transform_points(T_gt, source_f);
  const auto result = eadreg::weighted_kabsch(source_f, target_f, Eigen::VectorXf::Ones(500));
  REQUIRE(result.ok());
  // Limited by float rounding of the inputs.
  CHECK(max_abs_diff(result.T_target_source, T_gt) < 1e-5);
  // Row-vector weights work too.
  const auto row = eadreg::weighted_kabsch(source_f, target_f, Eigen::RowVectorXf::Ones(500));
  CHECK(row.T_target_source == result.T_target_source);
}

TEST_CASE("weighted_kabsch minimises the weighted cost with noisy data", "[geometry][solver]") {
  std::mt19937_64 rng(14);
  std::uniform_real_distribution<double> weight(0.0, 1.0);
  const eadreg::Transform T_gt = eadreg::random_rigid_transform(rng, 30.0, 5.0);
  const eadreg::Points3d source = random_points(100, 10.0, rng);
  const eadreg::Points3d target = noisy_image(T_gt, source, 0.05, rng);
  Eigen::VectorXd w(100);
  for (Eigen::Index i = 0; i < 100; ++i) w(i) = weight(rng);
  const auto result = eadreg::weighted_kabsch(source, target, w);
  REQUIRE(result.ok());
  const double best = weighted_cost(result.T_target_source, source, target, w);
  // Normalised weights: the residual is sqrt(cost / Σw).
  CHECK(result.weighted_rms_residual == Approx(std::sqrt(best / w.sum())).epsilon(1e-9));
  // Any small rigid perturbation is worse.
  for (int k = 0; k < 50; ++k) {
    const eadreg::Transform delta = eadreg::random_rigid_transform(rng, 0.5, 0.02);
    CHECK(weighted_cost(delta * result.T_target_source, source, target, w) > best);
  }
  // Scaling all weights changes nothing.
  const auto scaled = eadreg::weighted_kabsch(source, target, Eigen::VectorXd(1000.0 * w));
  CHECK(max_abs_diff(scaled.T_target_source, result.T_target_source) < 1e-12);
}

TEST_CASE("weighted_kabsch applies the reflection fix", "[geometry][solver]") {
  std::mt19937_64 rng(15);
  SECTION("planar points, where the unconstrained optimum can be a reflection") {
    for (int trial = 0; trial < 20; ++trial) {
      eadreg::Points3d source = random_points(50, 10.0, rng);
      source.row(2).setZero();
      const eadreg::Transform T_gt = eadreg::random_rigid_transform(rng, 180.0, 10.0);
      const auto result = eadreg::weighted_kabsch(source, eadreg::transform_points(T_gt, source),
                                                  Eigen::VectorXd::Ones(50));
      REQUIRE(result.ok());
      CHECK(result.singular_values(2) < 1e-9 * result.singular_values(0));
      CHECK(max_abs_diff(result.T_target_source, T_gt) < 1e-9);
    }
  }
  SECTION("a mirrored target gets a proper rotation, not the mirror") {
    const eadreg::Points3d source = random_points(100, 10.0, rng);
    const Eigen::Matrix3d mirror = Eigen::Vector3d(1.0, 1.0, -1.0).asDiagonal();
    const auto result = eadreg::weighted_kabsch(source, mirror * source, Eigen::VectorXd::Ones(100));
    REQUIRE(result.ok());
    const Eigen::Matrix3d R = result.T_target_source.topLeftCorner<3, 3>();
    CHECK(R.determinant() == Approx(1.0).epsilon(1e-12));
    CHECK(eadreg::is_rotation(R, 1e-12));
    CHECK((R - mirror).norm() > 1.0);
  }
}

TEST_CASE("weighted_kabsch handles the minimal case of three points", "[geometry][solver]") {
  std::mt19937_64 rng(16);
  const eadreg::Transform T_gt = eadreg::random_rigid_transform(rng, 120.0, 3.0);
  const eadreg::Points3d source = random_points(3, 5.0, rng);
  const auto result =
      eadreg::weighted_kabsch(source, eadreg::transform_points(T_gt, source), Eigen::Vector3d(0.3, 0.3, 0.3));
  REQUIRE(result.ok());
  CHECK(result.effective_points == Approx(3.0));
  CHECK(max_abs_diff(result.T_target_source, T_gt) < 1e-9);
}

TEST_CASE("weighted_kabsch reports each degenerate case instead of answering", "[geometry][solver]") {
  std::mt19937_64 rng(17);
  const eadreg::Transform T_gt = eadreg::random_rigid_transform(rng, 60.0, 5.0);
  const eadreg::Points3d source = random_points(20, 10.0, rng);
  const eadreg::Points3d target = eadreg::transform_points(T_gt, source);
  const auto check_status = [](const eadreg::WeightedKabschResult& r, Status expected) {
    CHECK(r.status == expected);
    CHECK_FALSE(r.ok());
    CHECK(r.T_target_source == eadreg::Transform::Identity());
  };

  SECTION("all weights zero") {
    const auto r = eadreg::weighted_kabsch(source, target, Eigen::VectorXd::Zero(20));
    check_status(r, Status::zero_weights);
    CHECK(std::string(eadreg::to_string(r.status)) == "zero_weights");
  }
  SECTION("all weights near zero") {
    check_status(eadreg::weighted_kabsch(source, target, Eigen::VectorXd::Constant(20, 1e-9)), Status::zero_weights);
  }
  SECTION("two nonzero weights") {
    Eigen::VectorXd w = Eigen::VectorXd::Zero(20);
    w(3) = w(7) = 1.0;
    const auto r = eadreg::weighted_kabsch(source, target, w);
    check_status(r, Status::too_few_points);
    CHECK(r.nonzero_weights == 2);
  }
  SECTION("two points carry nearly all the weight") {
    Eigen::VectorXd w = Eigen::VectorXd::Constant(20, 1e-4);
    w(3) = w(7) = 1.0;
    const auto r = eadreg::weighted_kabsch(source, target, w);
    check_status(r, Status::too_few_points);
    CHECK(r.effective_points < 2.1);
  }
  SECTION("only two correspondences") {
    check_status(eadreg::weighted_kabsch(source.leftCols(2), target.leftCols(2), Eigen::Vector2d(1, 1)),
                 Status::too_few_points);
  }
  SECTION("collinear source points") {
    eadreg::Points3d line(3, 20);
    for (Eigen::Index i = 0; i < 20; ++i) line.col(i) = Eigen::Vector3d(1, 2, 3) + double(i) * Eigen::Vector3d(0.3, -0.2, 0.5);
    const auto r = eadreg::weighted_kabsch(line, eadreg::transform_points(T_gt, line), Eigen::VectorXd::Ones(20));
    check_status(r, Status::degenerate_geometry);
    CHECK(r.singular_values(1) < 1e-6 * r.singular_values(0));
  }
  SECTION("collinear float points (off the line by rounding)") {
    eadreg::Points3f line(3, 20);
    for (Eigen::Index i = 0; i < 20; ++i) {
      line.col(i) = Eigen::Vector3f(10.1f, -7.3f, 2.9f) + 0.37f * float(i) * Eigen::Vector3f(0.3f, -0.2f, 0.5f);
    }
    const eadreg::Points3f moved = eadreg::transform_points(T_gt, line);
    check_status(eadreg::weighted_kabsch(line, moved, Eigen::VectorXf::Ones(20)), Status::degenerate_geometry);
  }
  SECTION("collinear target points") {
    eadreg::Points3d line(3, 20);
    for (Eigen::Index i = 0; i < 20; ++i) line.col(i) = double(i) * Eigen::Vector3d(1, 1, 0);
    check_status(eadreg::weighted_kabsch(source, line, Eigen::VectorXd::Ones(20)), Status::degenerate_geometry);
  }
  SECTION("coincident points, also far from the origin") {
    for (double offset : {0.0, 1e6}) {
      const eadreg::Points3d same = Eigen::Vector3d(offset + 1.5, -2.0, 0.25).replicate(1, 20);
      check_status(eadreg::weighted_kabsch(same, target, Eigen::VectorXd::Ones(20)), Status::degenerate_geometry);
      check_status(eadreg::weighted_kabsch(source, same, Eigen::VectorXd::Ones(20)), Status::degenerate_geometry);
    }
  }
}

TEST_CASE("weighted_kabsch rejects bad input", "[geometry][solver][errors]") {
  std::mt19937_64 rng(18);
  const eadreg::Points3d source = random_points(10, 5.0, rng);
  const eadreg::Points3d target = random_points(10, 5.0, rng);
  const Eigen::VectorXd w = Eigen::VectorXd::Ones(10);
  using eadreg::invalid_argument;
  CHECK_THROWS_AS(eadreg::weighted_kabsch(eadreg::Points3d(3, 0), eadreg::Points3d(3, 0), Eigen::VectorXd(0)),
                  invalid_argument);
  CHECK_THROWS_AS(eadreg::weighted_kabsch(source, target.leftCols(9), w), invalid_argument);
  CHECK_THROWS_AS(eadreg::weighted_kabsch(source, target, Eigen::VectorXd::Ones(9)), invalid_argument);
  CHECK_THROWS_AS(eadreg::weighted_kabsch(source, target, Eigen::MatrixXd::Ones(2, 5)), invalid_argument);
  CHECK_THROWS_AS(eadreg::weighted_kabsch(Eigen::MatrixXd::Ones(4, 10), target, w), invalid_argument);
  Eigen::VectorXd negative = w;
  negative(4) = -0.1;
  CHECK_THROWS_WITH(eadreg::weighted_kabsch(source, target, negative), Catch::Contains("weight 4"));
  Eigen::VectorXd nan_weight = w;
  nan_weight(2) = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(eadreg::weighted_kabsch(source, target, nan_weight), invalid_argument);
  Eigen::VectorXd inf_weight = w;
  inf_weight(2) = std::numeric_limits<double>::infinity();
  CHECK_THROWS_AS(eadreg::weighted_kabsch(source, target, inf_weight), invalid_argument);
  eadreg::Points3d nan_point = source;
  nan_point(1, 3) = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(eadreg::weighted_kabsch(nan_point, target, w), invalid_argument);
  CHECK_THROWS_AS(eadreg::weighted_kabsch(target, nan_point, w), invalid_argument);
  eadreg::WeightedKabschOptions bad_options;
  bad_options.min_singular_ratio = -1.0;
  CHECK_THROWS_AS(eadreg::weighted_kabsch(source, target, w, bad_options), invalid_argument);
}

TEST_CASE("robust_weighted_kabsch: no re-weighting is eq. 9 itself", "[geometry][solver]") {
  std::mt19937_64 rng(31);
  const eadreg::Transform T_gt = eadreg::random_rigid_transform(rng, 30.0, 5.0);
  const eadreg::Points3d source = random_points(100, 20.0, rng);
  const eadreg::Points3d target = noisy_image(T_gt, source, 0.05, rng);
  const Eigen::VectorXd w = Eigen::VectorXd::Ones(100);
  const auto plain = eadreg::weighted_kabsch(source, target, w);
  const auto robust = eadreg::robust_weighted_kabsch(source, target, w, eadreg::RobustKabschOptions{0, 0.3});
  REQUIRE(robust.ok());
  CHECK(robust.T_target_source == plain.T_target_source);
}

TEST_CASE("robust_weighted_kabsch discounts gross outliers that a plain solve follows", "[geometry][solver]") {
  std::mt19937_64 rng(32);
  for (int trial = 0; trial < 10; ++trial) {
    const eadreg::Transform T_gt = eadreg::random_rigid_transform(rng, 30.0, 5.0);
    const eadreg::Points3d source = random_points(400, 30.0, rng);
    eadreg::Points3d target = noisy_image(T_gt, source, 0.02, rng);
    // A fifth of the correspondences 2 m off, all the same way: a bias, not noise.
    for (Eigen::Index i = 0; i < target.cols(); i += 5) target.col(i) += Eigen::Vector3d(0.0, 0.0, 2.0) * (source(0, i) > 0 ? 1 : -1);
    const Eigen::VectorXd w = Eigen::VectorXd::Ones(400);
    const auto plain = eadreg::weighted_kabsch(source, target, w);
    const auto robust = eadreg::robust_weighted_kabsch(source, target, w, eadreg::RobustKabschOptions{5, 0.3});
    REQUIRE(plain.ok());
    REQUIRE(robust.ok());
    CHECK(eadreg::relative_rotation_error_deg(plain.T_target_source, T_gt) > 0.5);
    CHECK(eadreg::relative_rotation_error_deg(robust.T_target_source, T_gt) < 0.05);
    CHECK(eadreg::relative_translation_error_m(robust.T_target_source, T_gt) < 0.02);
    CHECK(eadreg::is_rigid(robust.T_target_source, 1e-12));
  }
}

TEST_CASE("robust_weighted_kabsch keeps the last unique solve when re-weighting leaves none", "[geometry][solver]") {
  std::mt19937_64 rng(33);
  const eadreg::Points3d source = random_points(50, 10.0, rng);
  const eadreg::Points3d target = random_points(50, 10.0, rng);  // no transform fits: every residual is metres
  const Eigen::VectorXd w = Eigen::VectorXd::Ones(50);
  const auto plain = eadreg::weighted_kabsch(source, target, w);
  // A scale of 1 mm takes every weight below min_total_weight.
  const auto robust = eadreg::robust_weighted_kabsch(source, target, w, eadreg::RobustKabschOptions{3, 1e-3});
  REQUIRE(plain.ok());
  REQUIRE(robust.ok());
  CHECK(robust.T_target_source == plain.T_target_source);
}

TEST_CASE("robust_weighted_kabsch rejects bad options", "[geometry][solver][errors]") {
  const eadreg::Points3d p = eadreg::Points3d::Random(3, 10);
  const Eigen::VectorXd w = Eigen::VectorXd::Ones(10);
  const double inf = std::numeric_limits<double>::infinity();
  for (const eadreg::RobustKabschOptions& bad : {eadreg::RobustKabschOptions{-1, 0.3}, eadreg::RobustKabschOptions{3, 0.0},
                                                 eadreg::RobustKabschOptions{3, -1.0}, eadreg::RobustKabschOptions{3, inf},
                                                 eadreg::RobustKabschOptions{3, std::nan("")}}) {
    CHECK_THROWS_AS(eadreg::robust_weighted_kabsch(p, p, w, bad), eadreg::invalid_argument);
  }
  CHECK_THROWS_AS(eadreg::robust_weighted_kabsch(p, p, Eigen::VectorXd::Ones(9), eadreg::RobustKabschOptions{3, 0.3}),
                  eadreg::invalid_argument);
}
