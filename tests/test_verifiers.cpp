// The two final checks on a synthetic yard (ground, two finite walls and a
// box): SuperpointVerifier (without the dense refinement) and DenseVerifier
// (after it). The right answer passes; an answer that only lays ground on
// ground, one off the surfaces, one the fine network does not trust and an
// unconstrained refinement are rejected with their reason. Then the weak-axis
// check on a tunnel and on a simulated parking lot.
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <eadreg/eadreg.hpp>
#include <eadreg/features/degeneracy.hpp>
#include <eadreg/features/normals.hpp>
#include <eadreg/sampling/voxel_grid.hpp>
#include <eadreg/sim/simulator.hpp>
#include <eadreg/solver/dense_verifier.hpp>
#include <eadreg/solver/superpoint_verifier.hpp>
#include <eadreg/solver/upright_prior.hpp>

#include "indoor_walk.hpp"

namespace {

eadreg::Points3f yard() {
  std::vector<Eigen::Vector3f> p;
  for (float x = -20; x <= 20; x += 0.4f)
    for (float y = -20; y <= 20; y += 0.4f) p.emplace_back(x, y, 0.0f);  // ground
  for (float y = -6; y <= 6; y += 0.3f)
    for (float z = 0.3f; z <= 4; z += 0.3f) p.emplace_back(8.0f, y, z);  // wall facing x
  for (float x = -6; x <= 2; x += 0.3f)
    for (float z = 0.3f; z <= 4; z += 0.3f) p.emplace_back(x, -7.0f, z);  // wall facing y
  for (float x = -3; x <= -1; x += 0.3f)
    for (float z = 0.3f; z <= 2; z += 0.3f) p.emplace_back(x, 3.0f, z);  // a box side
  eadreg::Points3f out(3, static_cast<Eigen::Index>(p.size()));
  for (std::size_t i = 0; i < p.size(); ++i) out.col(static_cast<Eigen::Index>(i)) = p[i];
  return out;
}

/// Every 10th point, off-ground points twice as often: a stand-in for WFPS superpoints.
eadreg::Points3f superpoints(const eadreg::Points3f& dense) {
  std::vector<Eigen::Index> keep;
  for (Eigen::Index i = 0; i < dense.cols(); ++i)
    if (i % (dense(2, i) > 0.1f ? 5 : 10) == 0) keep.push_back(i);
  eadreg::Points3f out(3, static_cast<Eigen::Index>(keep.size()));
  for (std::size_t j = 0; j < keep.size(); ++j) out.col(static_cast<Eigen::Index>(j)) = dense.col(keep[j]);
  return out;
}

eadreg::Transform shifted(double x, double y, double z) {
  eadreg::Transform T = eadreg::Transform::Identity();
  T.block<3, 1>(0, 3) = Eigen::Vector3d(x, y, z);
  return T;
}

/// The yard, its normals and weak direction, and the refinement of a
/// right answer started 0.23 m off: the dense verifier's inputs.
struct RefinedYard {
  eadreg::Points3f dense = yard();
  eadreg::KdTree3f tree{dense};
  eadreg::Points3f normals = eadreg::estimate_normals(tree, {eadreg::Neighbourhood{1.0f, 16}});
  Eigen::Vector2d weak = eadreg::least_constrained_direction(normals);
  eadreg::PointToPlaneIcpResult right = eadreg::PointToPlaneIcp{}.refine(dense, tree, normals, shifted(0.2, -0.1, 0.05));
};

}  // namespace

TEST_CASE("superpoint verifier: the right answer passes", "[verifier]") {
  const eadreg::Points3f dense = yard();
  const eadreg::KdTree3f tree(dense);
  const eadreg::Points3f sp = superpoints(dense);
  const eadreg::SuperpointCheck c = eadreg::SuperpointVerifier{}.check(sp, eadreg::Transform::Identity(), tree, sp, 0.9);
  INFO(c.message);
  CHECK(c.ok);
  CHECK(c.inlier_ratio > 0.99);
  CHECK(c.structure_ratio > 0.1);
  CHECK(c.weak_direction > 0.02);
}

TEST_CASE("superpoint verifier: wrong answers and distrusted ones are rejected", "[verifier]") {
  const eadreg::Points3f dense = yard();
  const eadreg::KdTree3f tree(dense);
  const eadreg::Points3f sp = superpoints(dense);
  const eadreg::SuperpointVerifier verifier;
  // Far along the ground: the ground still finds ground, the walls find nothing.
  const eadreg::SuperpointCheck along = verifier.check(sp, shifted(30.0, 25.0, 0.0), tree, sp, 0.9);
  CHECK_FALSE(along.ok);
  CHECK(along.structure_ratio < 0.01);
  // Lifted off every surface.
  const eadreg::SuperpointCheck lifted = verifier.check(sp, shifted(0.0, 0.0, 6.0), tree, sp, 0.9);
  CHECK_FALSE(lifted.ok);
  CHECK(lifted.inlier_ratio < 0.05);
  CHECK(lifted.message.find("target surface") != std::string::npos);
  // The right geometry, but the fine network gives it no confidence.
  const eadreg::SuperpointCheck distrusted = verifier.check(sp, eadreg::Transform::Identity(), tree, sp, 0.01);
  CHECK_FALSE(distrusted.ok);
  CHECK(distrusted.message.find("confidence") != std::string::npos);
  eadreg::SuperpointVerifier bad;
  bad.options.gate_m = 0.0;
  CHECK_THROWS_AS(bad.check(sp, eadreg::Transform::Identity(), tree, sp, 0.9), eadreg::invalid_argument);
}

TEST_CASE("dense verifier: the refined right answer passes, each failed check names itself", "[verifier]") {
  const RefinedYard scene;
  const auto& [dense, tree, normals, weak, right] = scene;
  REQUIRE_FALSE(right.degenerate);
  const eadreg::DenseVerifier verifier;
  const eadreg::DenseCheck passed = verifier.check(right, tree, tree, normals, weak);
  INFO(passed.message);
  CHECK(passed.ok());
  CHECK(passed.weak_direction_support > 0.9);
  CHECK(passed.symmetry_margin >= verifier.options.symmetry.min_support_margin);

  // The same refinement with one measure below its threshold at a time.
  eadreg::PointToPlaneIcpResult unconstrained = right;
  unconstrained.degenerate = true;
  const eadreg::DenseCheck free_direction = verifier.check(unconstrained, tree, tree, normals, weak);
  CHECK(free_direction.verdict == eadreg::DenseVerdict::unconstrained);
  CHECK(free_direction.message.find("unconstrained") != std::string::npos);
  eadreg::PointToPlaneIcpResult few = right;
  few.inlier_ratio = 0.05;
  const eadreg::DenseCheck no_overlap = verifier.check(few, tree, tree, normals, weak);
  CHECK(no_overlap.verdict == eadreg::DenseVerdict::low_support);
  CHECK(no_overlap.message.find("found a target surface") != std::string::npos);
  eadreg::PointToPlaneIcpResult ground_only = right;
  ground_only.structure_ratio = 0.01;
  CHECK(verifier.check(ground_only, tree, tree, normals, weak).message.find("off the ground") != std::string::npos);
  // Lifted 6 m off every surface: nothing faces the weak direction any more
  // (the ratios are left as the refinement gave them, to reach this check).
  eadreg::PointToPlaneIcpResult lifted = right;
  lifted.T_target_source = shifted(0.0, 0.0, 6.0);
  const eadreg::DenseCheck off = verifier.check(lifted, tree, tree, normals, weak);
  CHECK(off.verdict == eadreg::DenseVerdict::low_support);
  CHECK(off.weak_direction_support < 0.01);
  CHECK(off.message.find("least constrained") != std::string::npos);

  eadreg::DenseVerifier bad;
  bad.options.support_gate_m = 0.0;
  CHECK_THROWS_AS(bad.check(right, tree, tree, normals, weak), eadreg::invalid_argument);
}

TEST_CASE("dense verifier: in open country the structure bar follows the target's own structure", "[verifier]") {
  const RefinedYard scene;
  const auto& [dense, tree, normals, weak, right] = scene;
  // The yard is mostly ground: its walls and box are ~8% of the points.
  Eigen::Index off_ground = 0;
  for (Eigen::Index j = 0; j < normals.cols(); ++j) off_ground += std::abs(normals(2, j)) < 0.7f && normals.col(j).norm() > 0.5f;
  CHECK(right.target_structure_share == Approx(static_cast<double>(off_ground) / dense.cols()));
  CHECK(right.target_structure_share > 0.05);
  CHECK(right.target_structure_share < 0.12);

  const eadreg::DenseVerifier verifier;
  CHECK(verifier.structure_threshold(0.1) == Approx(0.02));
  CHECK(verifier.structure_threshold(0.9) == Approx(verifier.options.min_structure_ratio));
  eadreg::PointToPlaneIcpResult open = right;
  open.target_structure_share = 0.1;
  open.structure_ratio = 0.03;  // below the fixed 6%, above 20% of the share
  INFO(verifier.check(open, tree, tree, normals, weak).message);
  CHECK(verifier.check(open, tree, tree, normals, weak).ok());
  open.structure_ratio = 0.015;
  CHECK(verifier.check(open, tree, tree, normals, weak).message.find("off the ground") != std::string::npos);
  eadreg::DenseVerifier fixed_bar;
  fixed_bar.options.min_structure_of_target_share = 0.0;
  open.structure_ratio = 0.03;
  CHECK(fixed_bar.check(open, tree, tree, normals, weak).verdict == eadreg::DenseVerdict::low_support);
  fixed_bar.options.min_structure_of_target_share = -0.1;
  CHECK_THROWS_AS(fixed_bar.check(open, tree, tree, normals, weak), eadreg::invalid_argument);
}

TEST_CASE("upright prior: answers that turn the vertical past the limit are dropped, in order", "[verifier][upright]") {
  const auto turned = [](double roll_deg, double yaw_deg) {
    eadreg::Transform T = eadreg::Transform::Identity();
    T.topLeftCorner<3, 3>() = (Eigen::AngleAxisd(yaw_deg * M_PI / 180.0, Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(roll_deg * M_PI / 180.0, Eigen::Vector3d::UnitX()))
                                  .toRotationMatrix();
    T(0, 3) = roll_deg;  // tells the answers apart
    return T;
  };
  CHECK(eadreg::tilt_deg(turned(0, 170)) == Approx(0.0).margin(1e-9));
  CHECK(eadreg::tilt_deg(turned(30, 45)) == Approx(30.0));
  CHECK(eadreg::tilt_deg(turned(180, 0)) == Approx(180.0));
  const std::vector<eadreg::Transform> answers = {turned(179, 0), turned(10, 90), turned(95, 0), turned(60, -120)};
  const std::vector<eadreg::Transform> kept = eadreg::upright_answers(answers, {});
  REQUIRE(kept.size() == 2);
  CHECK(kept[0](0, 3) == 10.0);
  CHECK(kept[1](0, 3) == 60.0);
  CHECK(eadreg::upright_answers(answers, {45.0}).size() == 1);
  CHECK(eadreg::upright_answers(answers, {180.0}).size() == 4);
  CHECK_THROWS_WITH(eadreg::upright_answers(answers, {-1.0}), Catch::Contains("UprightPriorOptions.max_tilt_deg"));
  CHECK_THROWS_WITH(eadreg::upright_answers(answers, {std::nan("")}), Catch::Contains("max_tilt_deg"));
}

namespace {

/// A straight tunnel along x (floor, ceiling 5 m up, walls 3 m each side),
/// on a jittered grid: no surface faces x.
eadreg::Points3f tunnel(unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> jitter(-0.1f, 0.1f);
  std::vector<Eigen::Vector3f> p;
  for (float x = -40; x <= 40; x += 0.3f) {
    for (float y = -3; y <= 3; y += 0.3f) {
      p.emplace_back(x + jitter(rng), y + jitter(rng), 0.0f);
      p.emplace_back(x + jitter(rng), y + jitter(rng), 5.0f);
    }
    for (float z = 0.3f; z < 5; z += 0.3f) {
      p.emplace_back(x + jitter(rng), -3.0f, z + jitter(rng));
      p.emplace_back(x + jitter(rng), 3.0f, z + jitter(rng));
    }
  }
  eadreg::Points3f out(3, static_cast<Eigen::Index>(p.size()));
  for (std::size_t i = 0; i < p.size(); ++i) out.col(static_cast<Eigen::Index>(i)) = p[i];
  return out;
}

}  // namespace

TEST_CASE("weak axis check: a tunnel does not hold a shifted answer, a sparse parking lot does", "[verifier][weak_axis]") {
  const eadreg::WeakAxisCheck check;
  {
    const eadreg::Points3f source = tunnel(1), target = tunnel(2);
    const eadreg::KdTree3f tree(target);
    const eadreg::Points3f normals = eadreg::estimate_normals(tree, {eadreg::Neighbourhood{1.0f, 16}});
    const eadreg::WeakAxisCheckResult r =
        check.check(source, eadreg::Transform::Identity(), tree, normals, {{Eigen::Vector3d::UnitX(), "the tunnel's axis"}});
    INFO(r.message);
    CHECK_FALSE(r.ok);
    CHECK(r.worst_return_m > 1.5);
    CHECK_THAT(r.message, Catch::StartsWith("the tunnel's axis; shifted "));
    // In a cloud of 0.5 m units the message gives the 2-unit shift as 1.0 m.
    eadreg::WeakAxisCheckOptions halves;
    halves.metres_per_unit = 0.5;
    const eadreg::WeakAxisCheckResult h =
        eadreg::WeakAxisCheck{halves}.check(source, eadreg::Transform::Identity(), tree, normals, {{Eigen::Vector3d::UnitX(), "x"}});
    CHECK(h.worst_return_m == r.worst_return_m);
    CHECK((h.message.find("shifted +1.0 m") != std::string::npos || h.message.find("shifted -1.0 m") != std::string::npos));
    // No weak direction: nothing to test.
    const eadreg::WeakAxisCheckResult none = check.check(source, eadreg::Transform::Identity(), tree, normals, {});
    CHECK(none.ok);
    CHECK(none.worst_return_m == 0.0);
  }
  {
    // A simulated VLP-16 pair in a parking lot (seed 5053, frames 47 and 57,
    // docs/robustness.md): its normals barely see one horizontal direction,
    // yet the car ends hold the right answer along it.
    eadreg::sim::SimConfig config;
    config.seed = 5053;
    config.style = eadreg::sim::SceneStyle::parking_lot;
    config.sensor = eadreg::sim::SensorKind::vlp16;
    const eadreg::sim::ScanPair pair = eadreg::sim::make_pair(config, 47, 10);
    const eadreg::Points3f source = eadreg::voxel_grid(pair.source.xyz).points;
    const eadreg::Points3f target = eadreg::voxel_grid(pair.target.xyz).points;
    const eadreg::KdTree3f source_tree(source), target_tree(target);
    const eadreg::CloudDegeneracy weak_source = eadreg::check_degeneracy(source_tree);
    const eadreg::CloudDegeneracy weak_target = eadreg::check_degeneracy(target_tree);
    INFO("normal spread: source " << weak_source.normal_spread << ", target " << weak_target.normal_spread);
    const eadreg::CloudDegeneracy& weak = weak_source.normal_spread < weak_target.normal_spread ? weak_source : weak_target;
    REQUIRE(weak.weak_normals);
    const Eigen::Vector3d direction_target = &weak == &weak_source
                                                 ? Eigen::Vector3d(pair.T_target_source.topLeftCorner<3, 3>() * weak.weakest_direction)
                                                 : weak.weakest_direction;
    const eadreg::Points3f normals = eadreg::estimate_normals(target_tree, {eadreg::Neighbourhood{3.0f, 48}});
    const eadreg::WeakAxisCheckResult r =
        check.check(source, pair.T_target_source, target_tree, normals, {{direction_target, "the weak direction"}});
    INFO(r.message);
    CHECK(r.ok);
    CHECK(r.worst_return_m < check.options.return_within_m);
  }
}

TEST_CASE("weak axis check: bad options and inputs are rejected", "[verifier][weak_axis]") {
  const eadreg::Points3f cloud = tunnel(3);
  const eadreg::KdTree3f tree(cloud);
  const eadreg::Points3f normals = eadreg::estimate_normals(tree, {eadreg::Neighbourhood{1.0f, 16}});
  const eadreg::Transform I = eadreg::Transform::Identity();
  const eadreg::WeakAxisCheck check;
  CHECK_THROWS_WITH(check.check(cloud, I, tree, normals, {{Eigen::Vector3d(1.0, 1.0, 0.0), "x"}}),
                    "WeakAxisCheck: directions must be unit vectors");
  CHECK_THROWS_AS(check.check(cloud, I, tree, normals.leftCols(10), {}), eadreg::invalid_argument);
  CHECK_THROWS_AS(check.check(cloud.leftCols(5), I, tree, normals, {}), eadreg::invalid_argument);
  eadreg::Transform nan = I;
  nan(0, 3) = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(check.check(cloud, nan, tree, normals, {}), eadreg::invalid_argument);
  eadreg::WeakAxisCheck bad;
  bad.options.return_within_m = bad.options.shift_m;
  CHECK_THROWS_WITH(bad.check(cloud, I, tree, normals, {}), "WeakAxisCheckOptions: need 0 < return_within_m < shift_m");
  bad = {};
  bad.options.threads = 0;
  CHECK_THROWS_AS(bad.check(cloud, I, tree, normals, {}), eadreg::invalid_argument);
  bad = {};
  bad.options.metres_per_unit = std::numeric_limits<double>::infinity();
  CHECK_THROWS_AS(bad.check(cloud, I, tree, normals, {}), eadreg::invalid_argument);
  // The dense verifier validates the options it carries.
  eadreg::DenseVerifier verifier;
  verifier.options.weak_axis.refine_iterations = 0;
  CHECK_THROWS_AS(verifier.validate(), eadreg::invalid_argument);
}

TEST_CASE("paper preset: an answer in a room is never ok without the dense refinement", "[robustness][indoor]") {
  // Without the dense refinement a room's answer is only as accurate as the
  // fine superpoints (~0.8 m on simulated rooms, beyond the indoor 0.3 m).
  eadreg::AlignOptions options;
  options.model = eadreg::Model::load(std::string(EADREG_SOURCE_DIR) + "/models/eadreg.eadw");
  options.pipeline = eadreg::presets::paper();
  const eadreg::sim::ScanPair pair =
      eadreg::sim::make_pair(eadreg_test::indoor_handheld(9403, eadreg::sim::SensorKind::vlp16), 0, 5);
  const eadreg::RegistrationResult r = eadreg::align(pair.source.xyz, pair.target.xyz, options);
  CAPTURE(eadreg::to_string(r.status), r.message, r.scale);
  REQUIRE(r.scale < 1.0);
  CHECK(r.status == eadreg::Status::low_confidence);
  CHECK(r.message.find("use the default preset") != std::string::npos);
  options.pipeline.superpoint_check.min_scene_scale = 0.0;  // the rule off: the verifier alone
  const eadreg::RegistrationResult unchecked = eadreg::align(pair.source.xyz, pair.target.xyz, options);
  CAPTURE(eadreg::to_string(unchecked.status), unchecked.message);
  CHECK(unchecked.message.find("use the default preset") == std::string::npos);
}
