// The frontend API (pipeline/frame.hpp, Pipeline::register_frames, the
// odometry in odometry/odometry.hpp) on simulated scans with fixture weights
// (tests/fixture_model.hpp): register_frames is register_pair, the prior
// path answers when the prior is right and the global path when it is not,
// the information matrix predicts the spread of answers over noise draws,
// and the odometry over a short sequence stays near the simulator's poses.
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include <eadreg/eadreg.hpp>
#include <eadreg/odometry/deskew.hpp>
#include <eadreg/odometry/odometry.hpp>
#include <eadreg/odometry/trajectory_metrics.hpp>
#include <eadreg/sim/simulator.hpp>

#include "fixture_model.hpp"

namespace {

std::shared_ptr<const eadreg::Model> fixture() {
  static const auto model = eadreg::Model::from_weights(eadreg_test::fixture_weights());
  return model;
}

const eadreg::sim::ScanPair& frontend_pair() {
  static const eadreg::sim::ScanPair pair = [] {
    eadreg::sim::SimConfig config;
    config.seed = 11;
    return eadreg::sim::make_pair(config, 5, 3);
  }();
  return pair;
}

/// (omega, v) with T = [Exp(omega) | v] * T_reference: the order of RegistrationResult::information.
Eigen::Matrix<double, 6, 1> tangent_error(const eadreg::Transform& T, const eadreg::Transform& T_reference) {
  const Eigen::Matrix3d dR = T.topLeftCorner<3, 3>() * T_reference.topLeftCorner<3, 3>().transpose();
  const Eigen::AngleAxisd aa(dR);
  Eigen::Matrix<double, 6, 1> e;
  e.head<3>() = aa.angle() * aa.axis();
  e.tail<3>() = T.topRightCorner<3, 1>() - dR * T_reference.topRightCorner<3, 1>();
  return e;
}

}  // namespace

TEST_CASE("register_frames is register_pair; the prior path and its fallback", "[odometry]") {
  const auto& pair = frontend_pair();
  const eadreg::Pipeline<> pipeline(fixture());
  const eadreg::RegistrationResult reference = pipeline.register_pair(pair.source.xyz, pair.target.xyz);
  REQUIRE(reference.ok());
  eadreg::Frame source = pipeline.describe_frame(pair.source.xyz);
  eadreg::Frame target = pipeline.describe_frame(pair.target.xyz);
  CHECK_FALSE(source.levels_ready);  // lazy: only the global path needs descriptors
  const eadreg::RegistrationResult global = pipeline.register_frames(source, target);
  CHECK(global.T_target_source == reference.T_target_source);
  CHECK(global.path == eadreg::RegistrationPath::global);
  CHECK(source.levels_ready);
  CHECK(target.normals_ready);

  // A prior near the truth: answered by the refinement alone.
  eadreg::Transform near = pair.T_target_source;
  near.block<3, 1>(0, 3) += Eigen::Vector3d(0.2, -0.1, 0.05);
  eadreg::Frame fresh = pipeline.describe_frame(pair.source.xyz);
  const eadreg::RegistrationResult prior = pipeline.register_frames(fresh, target, near);
  INFO(prior.message);
  REQUIRE(prior.ok());
  CHECK(prior.path == eadreg::RegistrationPath::prior);
  CHECK(prior.prior_message.empty());
  CHECK_FALSE(fresh.levels_ready);
  const eadreg::PairMetrics e = eadreg::evaluate_pair(prior.T_target_source, pair.T_target_source);
  CHECK(e.rte_m < 0.1);
  CHECK(e.rre_deg < 0.2);
  CHECK(prior.information.allFinite());
  CHECK(prior.information.ldlt().isPositive());

  // A prior 8 m off fails the final check; the global stages answer as without a prior.
  eadreg::Transform far = pair.T_target_source;
  far(0, 3) += 8.0;
  const eadreg::RegistrationResult fallback = pipeline.register_frames(fresh, target, far);
  CHECK(fallback.path == eadreg::RegistrationPath::global);
  CHECK_FALSE(fallback.prior_message.empty());
  CHECK(fallback.T_target_source == reference.T_target_source);

  // Bad input.
  eadreg::Frame empty;
  CHECK_THROWS_AS(pipeline.register_frames(empty, target), eadreg::invalid_argument);
  eadreg::Transform sheared = near;
  sheared(0, 1) += 0.1;
  CHECK_THROWS_WITH(pipeline.register_frames(fresh, target, sheared), Catch::Contains("not a rotation"));
  eadreg::PipelineOptions other;
  other.seed = 5;
  const eadreg::Pipeline<> reseeded(fixture(), other);
  CHECK_THROWS_WITH(reseeded.register_frames(fresh, target), Catch::Contains("another seed"));
}

TEST_CASE("the information matrix predicts the spread of answers over noise draws", "[odometry][information]") {
  // Noise-free scans, then 2 cm Gaussian noise on the source, drawn afresh:
  // the answers' covariance should be the inverse information (Gauss-Newton).
  eadreg::sim::SimConfig config;
  config.seed = 11;
  config.noise = false;
  const eadreg::sim::ScanPair pair = eadreg::sim::make_pair(config, 5, 1);
  const eadreg::Pipeline<> pipeline(fixture());
  eadreg::Frame target = pipeline.describe_frame(pair.target.xyz);
  constexpr int draws = 16;
  std::mt19937 rng(1);
  std::normal_distribution<float> noise(0.0f, 0.02f);
  std::vector<Eigen::Matrix<double, 6, 1>> errors;
  Eigen::Matrix<double, 6, 6> predicted = Eigen::Matrix<double, 6, 6>::Zero();
  for (int d = 0; d < draws; ++d) {
    eadreg::Points3f noisy = pair.source.xyz;
    for (Eigen::Index i = 0; i < noisy.size(); ++i) noisy.data()[i] += noise(rng);
    eadreg::Frame source = pipeline.describe_frame(noisy);
    const eadreg::RegistrationResult r = pipeline.register_frames(source, target, pair.T_target_source);
    REQUIRE(r.ok());
    REQUIRE(r.path == eadreg::RegistrationPath::prior);
    errors.push_back(tangent_error(r.T_target_source, pair.T_target_source));
    predicted += r.information.inverse();
  }
  predicted /= draws;
  Eigen::Matrix<double, 6, 1> mean = Eigen::Matrix<double, 6, 1>::Zero();
  for (const auto& e : errors) mean += e;
  mean /= draws;
  Eigen::Matrix<double, 6, 6> spread = Eigen::Matrix<double, 6, 6>::Zero();
  for (const auto& e : errors) spread += (e - mean) * (e - mean).transpose();
  spread /= draws - 1;
  // Per axis within a factor of 3 (measured 0.4-1.9 with 20 draws); a
  // missing sigma^2 or a swapped order is off by 10-1000x.
  for (int a = 0; a < 6; ++a) {
    const double ratio = std::sqrt(spread(a, a) / predicted(a, a));
    INFO("axis " << a << ": empirical std " << std::sqrt(spread(a, a)) << ", predicted " << std::sqrt(predicted(a, a)));
    CHECK(ratio > 1.0 / 3.0);
    CHECK(ratio < 3.0);
  }
  // The mean squared Mahalanobis distance is ~6 for a right covariance.
  const Eigen::Matrix<double, 6, 6> information = predicted.inverse();
  double mahalanobis = 0.0;
  for (const auto& e : errors) mahalanobis += (e - mean).dot(information * (e - mean));
  mahalanobis /= draws;
  CHECK(mahalanobis > 1.5);
  CHECK(mahalanobis < 24.0);
}

TEST_CASE("odometry over a short simulated sequence, with a kidnapped frame", "[odometry]") {
  eadreg::sim::SimConfig config;
  config.seed = 11;
  eadreg::sim::Simulator sim(config);
  const eadreg::Pipeline<> pipeline(fixture());
  eadreg::Odometry<> odometry(pipeline);
  // Frame 5 is replaced by the scan of frame 65 (about 50 m further on).
  constexpr int frames = 10, kidnapped = 5, kidnapped_scan = 65;
  std::vector<eadreg::TrajectoryPose> poses(frames);
  bool after_gap = false;
  for (int k = 0; k < frames; ++k) {
    const int scan = k == kidnapped ? kidnapped_scan : k;
    const eadreg::OdometryStep& s = odometry.add(static_cast<std::size_t>(k), sim.scan(scan).xyz);
    const eadreg::Transform truth = sim.T_target_source(scan, 0);
    INFO("frame " << k << ": " << eadreg::to_string(s.result.status) << " " << s.result.message);
    if (k == 0) CHECK(s.segment_start);
    if (k > 0) CHECK(s.registered);
    if (after_gap) CHECK(s.result.path == eadreg::RegistrationPath::global);
    after_gap = s.registered && !s.result.ok();
    if (k != kidnapped) CHECK(s.has_pose);
    CHECK(s.segment == 0);
    if (!s.has_pose) continue;
    // Every pose given is right: never a silent identity or a wrong answer.
    const eadreg::PairMetrics e = eadreg::evaluate_pair(s.T_world_sensor, truth);
    CHECK(e.rte_m < 0.15);
    CHECK(e.rre_deg < 0.3);
    if (scan == k) poses[static_cast<std::size_t>(k)] = {true, s.segment, s.T_world_sensor, truth};
    if (k >= 2 && (k < kidnapped || k > kidnapped + 2)) CHECK(s.result.path == eadreg::RegistrationPath::prior);
  }
  const eadreg::TrajectoryErrors errors = eadreg::trajectory_errors(poses, 3);
  INFO("path " << errors.path_length_m << " m, drift " << errors.end_point_drift_m << " m");
  CHECK(errors.path_length_m > 4.0);
  CHECK(errors.end_point_drift_pct < 1.5);
  CHECK(errors.pairs >= 4);
  CHECK(errors.pair_rte_max_m < 0.1);
}

TEST_CASE("odometry over a missing frame: no pose, and the next frame registered on the global path", "[odometry]") {
  eadreg::sim::SimConfig config;
  config.seed = 11;
  eadreg::sim::Simulator sim(config);
  const eadreg::Pipeline<> pipeline(fixture());
  eadreg::Odometry<> odometry(pipeline);
  constexpr std::size_t missing = 3;
  for (std::size_t k = 0; k < 6; ++k) {
    const eadreg::OdometryStep& s =
        k == missing ? odometry.add_missing(k) : odometry.add(k, sim.scan(static_cast<int>(k)).xyz);
    INFO("frame " << k << ": " << eadreg::to_string(s.result.status) << " " << s.result.message);
    CHECK(s.id == k);
    CHECK(s.segment == 0);
    if (k == missing) {
      CHECK_FALSE(s.has_pose);
      CHECK_FALSE(s.registered);
      continue;
    }
    REQUIRE(s.has_pose);
    // The motion across the gap is unknown: no prior for the frame after it.
    if (k == missing + 1) CHECK(s.result.path == eadreg::RegistrationPath::global);
    if (k == missing + 2) CHECK(s.result.path == eadreg::RegistrationPath::prior);
    const eadreg::PairMetrics e = eadreg::evaluate_pair(s.T_world_sensor, sim.T_target_source(static_cast<int>(k), 0));
    CHECK(e.rte_m < 0.15);
    CHECK(e.rre_deg < 0.3);
  }
}

TEST_CASE("the refinement's targets: an even stride of the target's dense points, normals from all of them", "[odometry]") {
  const auto& pair = frontend_pair();
  eadreg::PipelineOptions options = eadreg::presets::kitti();
  options.dense.max_target_points = 4096;
  const eadreg::Pipeline<> pipeline(fixture(), options);
  eadreg::Frame target = pipeline.describe_frame(pair.target.xyz);
  pipeline.complete_frame(target);
  const eadreg::CloudFeatures& f = target.features;
  const Eigen::Index n = f.dense_tree->size();
  REQUIRE(n == 16384);
  const eadreg::KdTree3f& targets = f.refinement_tree();
  REQUIRE(targets.size() == 4096);
  REQUIRE(f.refinement_normals.cols() == 4096);
  for (Eigen::Index i = 0; i < targets.size(); i += 511) CHECK(targets.points().col(i) == f.dense.col(i * 4));
  // Each normal is the one of the whole dense cloud at that point: from its
  // voxel's pooled moments (the default), or from its own neighbourhood.
  const eadreg::Points3f all = eadreg::estimate_voxel_normals(f.dense, options.dense.voxel_normals);
  for (Eigen::Index i = 0; i < targets.size(); ++i) REQUIRE(f.refinement_normals.col(i) == all.col(i * 4));
  {
    eadreg::PipelineOptions per_point = options;
    per_point.dense.normal_method = eadreg::RefinementNormals::nearest_points;
    const eadreg::Pipeline<> per_point_pipeline(fixture(), per_point);
    eadreg::Frame t = per_point_pipeline.describe_frame(pair.target.xyz);
    per_point_pipeline.complete_frame(t);
    const eadreg::Points3f each = eadreg::estimate_normals(*t.features.dense_tree, per_point.dense.normals);
    for (Eigen::Index i = 0; i < targets.size(); ++i) REQUIRE(t.features.refinement_normals.col(i) == each.col(i * 4));
  }

  // 0 keeps every point (the tree is the dense one); the answers stay close.
  options.dense.max_target_points = 0;
  const eadreg::Pipeline<> all_targets(fixture(), options);
  eadreg::Frame whole = all_targets.describe_frame(pair.target.xyz);
  all_targets.complete_frame(whole);
  CHECK(&whole.features.refinement_tree() == whole.features.dense_tree.get());
  const eadreg::RegistrationResult thinned = pipeline.register_pair(pair.source.xyz, pair.target.xyz);
  const eadreg::RegistrationResult dense = all_targets.register_pair(pair.source.xyz, pair.target.xyz);
  REQUIRE(thinned.ok());
  REQUIRE(dense.ok());
  const eadreg::PairMetrics apart = eadreg::evaluate_pair(thinned.T_target_source, dense.T_target_source);
  CHECK(apart.rte_m < 0.02);
  CHECK(apart.rre_deg < 0.05);
}

TEST_CASE("deskew_scan straightens a wall measured while the sensor moves", "[odometry][deskew]") {
  // The sensor moves 1 m forward per revolution and faces a wall at x = 10 m.
  // Spinning counter-clockwise, the beam at azimuth a meets the wall a
  // fraction tau = a / 2pi of a revolution after facing forward, from
  // tau * 1 m further on, so it measures the wall at x = 10 - tau.
  const double forward_m = 1.0;
  eadreg::Points3f measured(3, 121);
  for (int i = 0; i <= 120; ++i) {
    const double azimuth = eadreg::detail::degrees_to_radians(-60.0 + i);
    const double x = 10.0 - azimuth / (2.0 * eadreg::detail::kPi) * forward_m;
    measured.col(i) = Eigen::Vector3d(x, x * std::tan(azimuth), -1.0).cast<float>();
  }
  eadreg::Transform T_previous_current = eadreg::Transform::Identity();
  T_previous_current(0, 3) = forward_m;
  const auto wall_error = [](const eadreg::Points3f& p) { return (p.row(0).array() - 10.0f).abs().maxCoeff(); };
  CHECK(wall_error(measured) > 0.15f);
  const eadreg::Points3f deskewed = eadreg::deskew_scan(measured, T_previous_current);
  CHECK(wall_error(deskewed) < 2e-3f);
  CHECK(deskewed.row(2).isApproxToConstant(-1.0f));
  // The other spin direction bends it the other way, twice as far.
  eadreg::DeskewOptions clockwise;
  clockwise.counter_clockwise = false;
  CHECK(wall_error(eadreg::deskew_scan(measured, T_previous_current, clockwise)) > 0.3f);
}

TEST_CASE("deskew_scan turns each point by its share of the rotation; bad input is rejected", "[odometry][deskew]") {
  // A quarter of a revolution after facing forward, the sensor has turned by
  // a quarter of the revolution's yaw.
  const double yaw = 0.1;
  eadreg::Transform T_previous_current = eadreg::Transform::Identity();
  T_previous_current.topLeftCorner<3, 3>() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  eadreg::Points3f left(3, 1);
  left << 0.0f, 20.0f, 0.5f;
  const Eigen::Vector3f expected =
      (Eigen::AngleAxisd(0.25 * yaw, Eigen::Vector3d::UnitZ()) * Eigen::Vector3d(0.0, 20.0, 0.5)).cast<float>();
  CHECK((eadreg::deskew_scan(left, T_previous_current).col(0) - expected).norm() < 1e-3f);
  CHECK(eadreg::deskew_scan(left, eadreg::Transform::Identity()).isApprox(left));

  eadreg::Points3f bad = left;
  bad(1, 0) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS(eadreg::deskew_scan(bad, T_previous_current), eadreg::invalid_argument);
  eadreg::Transform sheared = T_previous_current;
  sheared(0, 1) += 0.2;
  CHECK_THROWS_AS(eadreg::deskew_scan(left, sheared), eadreg::invalid_argument);
}

TEST_CASE("odometry deskews each scan once it has a motion", "[odometry][deskew]") {
  // The same scan three times: no motion, so deskewing is the identity and
  // every pose stays at the first scan's.
  const eadreg::Pipeline<> pipeline(fixture());
  eadreg::OdometryOptions options;
  options.deskew.enabled = true;
  eadreg::Odometry<> odometry(pipeline, options);
  const eadreg::Points3f& scan = frontend_pair().target.xyz;
  for (std::size_t k = 0; k < 3; ++k) {
    const eadreg::OdometryStep& s = odometry.add(k, scan);
    INFO("frame " << k << ": " << eadreg::to_string(s.result.status) << " " << s.result.message);
    REQUIRE(s.has_pose);
    CHECK(s.deskewed == (k == 2));  // the motion is known after the first registration
    CHECK(s.T_world_sensor.topRightCorner<3, 1>().norm() < 0.02);
  }
}
