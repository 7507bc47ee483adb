// The scene scale (PipelineOptions::input.scale, docs/indoor.md): clouds are
// divided by s before the stages and the answer is scaled back, so that a
// room-sized or scaled-down scene meets the outdoor settings at their size.
#include <catch2/catch.hpp>

#include <cmath>
#include <memory>
#include <string>

#include <eadreg/eadreg.hpp>
#include <eadreg/embedded_model.hpp>
#include <eadreg/odometry/odometry.hpp>
#include <eadreg/sim/simulator.hpp>

#include "fixture_model.hpp"
#include "suburban_pair.hpp"

namespace {

using eadreg::Points3f;
using eadreg::RegistrationResult;
using eadreg::Status;
using eadreg::Transform;

std::shared_ptr<const eadreg::Model> fixture_model() {
  static const std::shared_ptr<const eadreg::Model> model = eadreg::Model::from_weights(eadreg_test::fixture_weights());
  return model;
}

double rte(const Transform& estimate, const Transform& truth) {
  return eadreg::relative_translation_error_m(estimate, truth);
}
double rre(const Transform& estimate, const Transform& truth) {
  return eadreg::relative_rotation_error_deg(estimate, truth);
}

Transform scaled_translation(Transform T, double factor) {
  T.topRightCorner<3, 1>() *= factor;
  return T;
}

eadreg::PipelineOptions fixed_scale(double scale) {
  eadreg::PipelineOptions o = eadreg::presets::kitti();
  o.input.scale.automatic = false;
  o.input.scale.fixed = scale;
  return o;
}

}  // namespace

TEST_CASE("scale: the scale rule follows the smaller scene and keeps outdoor scans at 1", "[scale]") {
  const eadreg::SceneScaleOptions o;
  CHECK(eadreg::scene_scale(11.6, o) == 1.0);  // the narrowest outdoor scan measured
  CHECK(eadreg::scene_scale(5.0, o) == Approx(0.5));
  CHECK(eadreg::scene_scale(0.01, o) == o.min_scale);
  eadreg::SceneScaleOptions fixed;
  fixed.automatic = false;
  fixed.fixed = 0.25;
  CHECK(eadreg::scene_scale(100.0, fixed) == 0.25);
  const auto& pair = eadreg_test::suburban_pair();
  CHECK(eadreg::principal_stds(pair.source.xyz)(2) > o.reference_std_m);
}

TEST_CASE("scale: at a fixed scale s a cloud times s gives the answer times s, to the bit", "[scale]") {
  // Halving and doubling are exact in float, so the stages see the same
  // clouds: the rotation is the same and the translation half, bit for bit.
  const auto& pair = eadreg_test::suburban_pair();
  const Points3f source_half = pair.source.xyz * 0.5f, target_half = pair.target.xyz * 0.5f;
  const RegistrationResult full = eadreg::ModelPipeline(eadreg::embedded_model(), fixed_scale(1.0)).register_pair(pair.source.xyz, pair.target.xyz);
  const RegistrationResult half = eadreg::ModelPipeline(eadreg::embedded_model(), fixed_scale(0.5)).register_pair(source_half, target_half);
  REQUIRE(full.ok());
  REQUIRE(half.ok());
  CHECK(half.T_target_source.topLeftCorner<3, 3>() == full.T_target_source.topLeftCorner<3, 3>());
  CHECK(half.T_target_source.topRightCorner<3, 1>() == 0.5 * full.T_target_source.topRightCorner<3, 1>());
  CHECK(half.T_coarse.topRightCorner<3, 1>() == 0.5 * full.T_coarse.topRightCorner<3, 1>());
  CHECK(half.inlier_ratio == full.inlier_ratio);
  // The information of a translation in metres: (1/s)^2 the translation block, 1/s the cross terms.
  CHECK(half.information.topLeftCorner<3, 3>().isApprox(full.information.topLeftCorner<3, 3>(), 1e-12));
  CHECK(half.information.bottomRightCorner<3, 3>().isApprox(4.0 * full.information.bottomRightCorner<3, 3>(), 1e-12));
  CHECK(half.information.topRightCorner<3, 3>().isApprox(2.0 * full.information.topRightCorner<3, 3>(), 1e-12));
  CHECK(rte(half.T_target_source, scaled_translation(pair.T_target_source, 0.5)) < 0.05);
}

TEST_CASE("scale: KITTI-like scans scaled by 0.1 are registered at their own scale", "[scale]") {
  // Scaled by 0.1 the suburban scans span ~1.4 m: at s = 1 every gate is ten
  // times too loose (a flipped answer, 179 degrees off, once passed every
  // final check), so they are refused; the scale rule takes s ~ 0.14.
  const auto& pair = eadreg_test::suburban_pair();
  const Points3f source = pair.source.xyz * 0.1f, target = pair.target.xyz * 0.1f;
  const Transform truth = scaled_translation(pair.T_target_source, 0.1);
  eadreg::AlignOptions options;
  options.model = eadreg::embedded_model();
  const RegistrationResult r = eadreg::align(source, target, options);
  INFO(eadreg::to_string(r.status) << ": " << r.message);
  CHECK(r.status == Status::ok);
  CHECK(rte(r.T_target_source, truth) < 0.01);
  CHECK(rre(r.T_target_source, truth) < 0.2);

  options.pipeline = fixed_scale(1.0);
  const RegistrationResult refused = eadreg::align(source, target, options);
  CHECK(refused.status == Status::degenerate);
  CHECK_THAT(refused.message, Catch::Contains("the source spans too small a scene") && Catch::Contains("min_scene_std_m"));
  CHECK(refused.stage_times.empty());  // refused before any stage
  CHECK_THAT(eadreg::align(pair.source.xyz, target, options).message, Catch::StartsWith("the target spans"));
  options.pipeline.input.min_scene_std_m = -1.0;
  CHECK_THROWS_WITH(eadreg::align(source, target, options), Catch::Contains("min_scene_std_m must be >= 0"));
}

TEST_CASE("scale: frames of one sequence share a scale; bad scales throw", "[scale]") {
  const auto& pair = eadreg_test::suburban_pair();
  const eadreg::Pipeline<> pipeline(fixture_model());
  eadreg::Frame source = pipeline.describe_frame(pair.source.xyz);
  CHECK(source.scale() == 1.0);
  eadreg::Frame small_target = pipeline.describe_frame(Points3f(pair.target.xyz * 0.1f));
  CHECK(small_target.scale() == Approx(0.1 * eadreg::principal_stds(pair.target.xyz)(2) / 10.0).epsilon(1e-4));
  CHECK_THROWS_WITH(pipeline.register_frames(source, small_target),
                    Catch::Contains("described at scale 1.0") && Catch::Contains("describe_frame(cloud, scale)"));
  CHECK_THROWS_WITH(pipeline.describe_frame(pair.source.xyz, 0.0), Catch::Contains("scale must be finite and > 0"));
  CHECK_THROWS_WITH(pipeline.describe_frame(pair.source.xyz, std::nan("")), Catch::Contains("scale must be finite and > 0"));
  for (const auto& bad : {std::string("fixed"), std::string("min_scale"), std::string("reference_std_m")}) {
    eadreg::PipelineOptions o = eadreg::presets::kitti();
    if (bad == "fixed") o.input.scale.fixed = 0.0;
    if (bad == "min_scale") o.input.scale.min_scale = 1.5;
    if (bad == "reference_std_m") o.input.scale.reference_std_m = -1.0;
    CHECK_THROWS_WITH(eadreg::Pipeline<>(fixture_model(), o).check_options(), Catch::Contains("input.scale." + bad));
  }
}

TEST_CASE("scale: an indoor handheld walk is registered at its scale, pair and odometry alike", "[scale][indoor]") {
  // An HDL-64E carried through corridors and rooms (largest principal std
  // 4.3-5 m): refused at s = 1 by the outdoor scene-size check, registered with
  // the scale rule by the shipped model, and Odometry keeps the first
  // frame's scale for the frames after it.
  eadreg::sim::SimConfig cfg;
  cfg.seed = 8005;
  cfg.style = eadreg::sim::SceneStyle::indoor;
  cfg.trajectory = eadreg::sim::TrajectoryKind::handheld;
  cfg.sensor = eadreg::sim::SensorKind::hdl64e;
  eadreg::sim::Simulator sim(cfg);
  const eadreg::ModelPipeline pipeline(eadreg::embedded_model());
  const eadreg::ModelPipeline outdoor_only(eadreg::embedded_model(), fixed_scale(1.0));
  eadreg::Odometry<eadreg::ModelPipeline> odometry(pipeline);
  double first_scale = 0.0;
  for (std::size_t k = 0; k <= 10; k += 5) {
    const eadreg::sim::SimulatedScan scan = sim.scan(k);
    const double largest_std = eadreg::principal_stds(scan.xyz)(2);
    CAPTURE(k, largest_std);
    REQUIRE(largest_std < 6.0);
    const eadreg::OdometryStep& step = odometry.add(k, scan.xyz);
    if (k == 0) {
      first_scale = pipeline.describe_frame(scan.xyz).scale();
      CHECK(first_scale < 0.6);
      continue;
    }
    INFO(eadreg::to_string(step.result.status) << ": " << step.result.message);
    REQUIRE(step.result.ok());
    const Transform truth = sim.T_world_sensor(0).inverse() * sim.T_world_sensor(k);
    CHECK(rte(step.T_world_sensor, truth) < 0.05);
    CHECK(rre(step.T_world_sensor, truth) < 0.5);
  }
  const eadreg::sim::SimulatedScan a = sim.scan(20), b = sim.scan(25);
  const Transform truth = sim.T_world_sensor(25).inverse() * sim.T_world_sensor(20);
  const RegistrationResult r = pipeline.register_pair(a.xyz, b.xyz);
  INFO(eadreg::to_string(r.status) << ": " << r.message);
  CHECK(r.ok());
  CHECK(rte(r.T_target_source, truth) < 0.05);
  CHECK(rre(r.T_target_source, truth) < 0.5);
  CHECK(outdoor_only.register_pair(a.xyz, b.xyz).status == Status::degenerate);
}
