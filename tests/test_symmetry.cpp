// Tests of the symmetric-alternatives check (include/eadreg/solver/symmetry_check.hpp)
// on synthetic rooms built here, and on a simulated outdoor pair.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "eadreg/features/normals.hpp"
#include "eadreg/sampling/voxel_grid.hpp"
#include "eadreg/sim/simulator.hpp"
#include "eadreg/solver/symmetry_check.hpp"

namespace {

constexpr double kPi = 3.14159265358979323846;

// A cloud with a unit normal per point, in the world frame.
struct Surfaces {
  std::vector<Eigen::Vector3f> points, normals;

  // A rectangle from `corner` spanned by u and v, sampled on a jittered grid
  // of `spacing` metres with 1 cm of noise along the normal u x v.
  void patch(const Eigen::Vector3d& corner, const Eigen::Vector3d& u, const Eigen::Vector3d& v, double spacing,
             std::mt19937& rng) {
    std::uniform_real_distribution<double> jitter(-0.4, 0.4);
    std::normal_distribution<double> noise(0.0, 0.01);
    const Eigen::Vector3d n = u.cross(v).normalized();
    const int nu = std::max(1, static_cast<int>(u.norm() / spacing)), nv = std::max(1, static_cast<int>(v.norm() / spacing));
    for (int i = 0; i < nu; ++i) {
      for (int j = 0; j < nv; ++j) {
        const Eigen::Vector3d p = corner + u * ((i + 0.5 + jitter(rng)) / nu) + v * ((j + 0.5 + jitter(rng)) / nv) + n * noise(rng);
        points.push_back(p.cast<float>());
        normals.push_back(n.cast<float>());
      }
    }
  }
  // The inside of an axis-aligned box room [lo, hi] (floor, ceiling, four walls).
  void room(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, double spacing, std::mt19937& rng) {
    const Eigen::Vector3d d = hi - lo;
    const Eigen::Vector3d X(d.x(), 0, 0), Y(0, d.y(), 0), Z(0, 0, d.z());
    patch(lo, X, Y, spacing, rng);                    // floor, normal +z
    patch(lo + Z, Y, X, spacing, rng);                // ceiling, normal -z
    patch(lo, Z, X, spacing, rng);                    // wall y = lo, normal +y
    patch(lo + Y, X, Z, spacing, rng);                // wall y = hi, normal -y
    patch(lo, Y, Z, spacing, rng);                    // wall x = lo, normal +x
    patch(lo + X, Z, Y, spacing, rng);                // wall x = hi, normal -x
  }
  // The outside of a box standing on the floor (four sides and the top).
  void block(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, double spacing, std::mt19937& rng) {
    const Eigen::Vector3d d = hi - lo;
    const Eigen::Vector3d X(d.x(), 0, 0), Y(0, d.y(), 0), Z(0, 0, d.z());
    patch(lo + Z, X, Y, spacing, rng);   // top, +z
    patch(lo, X, Z, spacing, rng);       // y = lo, -y
    patch(lo + Y, Z, X, spacing, rng);   // y = hi, +y
    patch(lo, Z, Y, spacing, rng);       // x = lo, -x
    patch(lo + X, Y, Z, spacing, rng);   // x = hi, +x
  }
  eadreg::Points3f cloud() const {
    eadreg::Points3f out(3, static_cast<Eigen::Index>(points.size()));
    for (std::size_t i = 0; i < points.size(); ++i) out.col(static_cast<Eigen::Index>(i)) = points[i];
    return out;
  }
  eadreg::Points3f normal_cloud() const {
    eadreg::Points3f out(3, static_cast<Eigen::Index>(normals.size()));
    for (std::size_t i = 0; i < normals.size(); ++i) out.col(static_cast<Eigen::Index>(i)) = normals[i];
    return out;
  }
};

enum class Scene { room, corridor, square_hall, l_shaped };

// The scene sampled twice (different jitter and noise); `details` adds the
// furniture that breaks its symmetry.
Surfaces build(Scene scene, bool details, unsigned seed) {
  std::mt19937 rng(seed);
  Surfaces s;
  const double sp = 0.25;
  switch (scene) {
    case Scene::room: s.room({-4.0, -2.5, 0.0}, {4.0, 2.5, 3.0}, sp, rng); break;
    case Scene::corridor: s.room({-7.0, -1.0, 0.0}, {7.0, 1.0, 2.8}, sp, rng); break;
    case Scene::square_hall:
      s.room({-5.0, -5.0, 0.0}, {5.0, 5.0, 4.0}, sp, rng);
      for (double x : {-2.5, 2.5}) {
        for (double y : {-2.5, 2.5}) s.block({x - 0.25, y - 0.25, 0.0}, {x + 0.25, y + 0.25, 4.0}, sp, rng);
      }
      break;
    case Scene::l_shaped:
      // Not symmetric: an L of two overlapping rooms (inner walls omitted), an alcove.
      s.room({-4.0, -2.5, 0.0}, {4.0, 2.5, 3.0}, sp, rng);
      s.room({1.0, 2.5, 0.0}, {4.0, 6.0, 3.0}, sp, rng);
      s.block({-4.0, -2.5, 0.0}, {-3.0, -0.5, 1.2}, sp, rng);
      break;
  }
  if (details) {
    // A cabinet in one corner, a table off the centre and a shelf on one wall.
    const double ex = scene == Scene::corridor ? 6.0 : scene == Scene::square_hall ? 4.0 : 3.0;
    const double ey = scene == Scene::corridor ? 0.6 : scene == Scene::square_hall ? 4.0 : 1.6;
    s.block({ex - 0.8, ey - 0.4, 0.0}, {ex + 0.2, ey + 0.3, 2.0}, sp, rng);
    s.block({-1.5, -0.9 * ey, 0.0}, {-0.3, -0.6 * ey, 0.75}, sp, rng);
    s.block({-0.5 * ex, ey, 0.8}, {0.2 * ex, ey + 0.35, 1.8}, sp, rng);
  }
  return s;
}

eadreg::Transform pose(double yaw_deg, double roll_deg, const Eigen::Vector3d& t) {
  eadreg::Transform T = eadreg::Transform::Identity();
  T.topLeftCorner<3, 3>() = (Eigen::AngleAxisd(yaw_deg * kPi / 180.0, Eigen::Vector3d::UnitZ()) *
                             Eigen::AngleAxisd(roll_deg * kPi / 180.0, Eigen::Vector3d::UnitX()))
                                .toRotationMatrix();
  T.topRightCorner<3, 1>() = t;
  return T;
}

// The answer turned by `deg` about the world vertical through the origin.
eadreg::Transform turned(const eadreg::Transform& T, double deg) { return pose(deg, 0.0, Eigen::Vector3d::Zero()) * T; }

struct Case {
  eadreg::Points3f source;  // in the source frame
  eadreg::Points3f target, target_normals;
  eadreg::Transform T_target_source;
};

// Target = the world frame turned and shifted (as a handheld sensor sees
// it); source = a second sampling seen from another pose.
Case make_case(Scene scene, bool details) {
  const Surfaces a = build(scene, details, 7), b = build(scene, details, 8);
  const eadreg::Transform T_world_target = pose(25.0, 2.0, {0.4, -0.3, 1.4});
  const eadreg::Transform T_world_source = pose(38.0, -3.0, {1.1, 0.2, 1.3});
  Case c;
  const eadreg::Transform T_target_world = T_world_target.inverse();
  c.target = eadreg::transform_points(T_target_world, a.cloud());
  c.target_normals = T_target_world.topLeftCorner<3, 3>().cast<float>() * a.normal_cloud();
  c.source = eadreg::transform_points(T_world_source.inverse(), b.cloud());
  c.T_target_source = T_target_world * T_world_source;
  return c;
}

double rotation_error_deg(const eadreg::Transform& a, const eadreg::Transform& b) {
  const Eigen::Matrix3d d = a.topLeftCorner<3, 3>().transpose() * b.topLeftCorner<3, 3>();
  return std::acos(std::min(1.0, std::max(-1.0, 0.5 * (d.trace() - 1.0)))) * 180.0 / kPi;
}

}  // namespace

TEST_CASE("symmetry: in a bare symmetric room, corridor or square hall no answer is ok", "[symmetry]") {
  const eadreg::SymmetryCheck check;
  struct Expect {
    Scene scene;
    const char* name;
    std::vector<double> turns;  // symmetries about the vertical
  };
  for (const Expect& e : {Expect{Scene::room, "rectangular room", {180.0}}, Expect{Scene::corridor, "long corridor", {180.0}},
                          Expect{Scene::square_hall, "square hall", {90.0, 180.0, -90.0}}}) {
    INFO(e.name);
    const Case c = make_case(e.scene, false);
    const eadreg::KdTree3f tree(c.target);
    // The right answer: a turned copy fits as well, so the check cannot tell.
    const eadreg::SymmetryCheckResult right = check.check(c.source, c.T_target_source, tree, c.target_normals);
    CAPTURE(right.answer_support, right.best_alternative_support, right.message);
    CHECK(right.answer_support > 0.9);
    CHECK_FALSE(right.ok);
    CHECK(right.message.rfind("ambiguous:", 0) == 0);
    // The alternative it found is a true symmetry of the scene (up to the
    // brief refinement), not a slightly moved copy of the answer.
    REQUIRE(right.best_alternative >= 0);
    const eadreg::Transform& alt = right.alternatives[static_cast<std::size_t>(right.best_alternative)].T_target_source;
    CHECK(rotation_error_deg(alt, c.T_target_source) > 80.0);
    // The answers 90 or 180 degrees off are not ok either.
    for (double deg : e.turns) {
      INFO("turned by " << deg);
      const eadreg::SymmetryCheckResult wrong = check.check(c.source, turned(c.T_target_source, deg), tree, c.target_normals);
      CHECK_FALSE(wrong.ok);
    }
  }
}

TEST_CASE("symmetry: furniture breaks the symmetry: the right answer is ok, the turned ones are rejected", "[symmetry]") {
  const eadreg::SymmetryCheck check;
  for (Scene scene : {Scene::room, Scene::corridor, Scene::square_hall}) {
    INFO("scene " << static_cast<int>(scene));
    const Case c = make_case(scene, true);
    const eadreg::KdTree3f tree(c.target);
    const eadreg::SymmetryCheckResult right = check.check(c.source, c.T_target_source, tree, c.target_normals);
    CAPTURE(right.answer_support, right.best_alternative_support, right.margin, right.message);
    CHECK(right.ok);
    CHECK(right.margin >= check.options.min_support_margin);
    CHECK(right.alternatives.size() == 9);
    // Under an upright prior of 90 degrees the two wall flips could never be
    // the answer: they are not tested, and the others are as before.
    eadreg::SymmetryCheckOptions upright;
    upright.max_tilt_deg = 90.0;
    const eadreg::SymmetryCheckResult kept =
        eadreg::SymmetryCheck(upright).check(c.source, c.T_target_source, tree, c.target_normals);
    CHECK(kept.ok);
    REQUIRE(kept.alternatives.size() == 7);
    for (const eadreg::SymmetryAlternative& alt : kept.alternatives) {
      CHECK(alt.name.find("wall normal") == std::string::npos);
      CHECK(eadreg::tilt_deg(alt.T_target_source) < 90.0);
    }
    // In a cloud of 0.5 m units the 1-unit shift is named in metres.
    eadreg::SymmetryCheckOptions halves;
    halves.metres_per_unit = 0.5;
    const eadreg::SymmetryCheckResult named = eadreg::SymmetryCheck(halves).check(c.source, c.T_target_source, tree, c.target_normals);
    CHECK(std::any_of(named.alternatives.begin(), named.alternatives.end(), [](const eadreg::SymmetryAlternative& alt) {
      return alt.name.rfind("+0.50 m along", 0) == 0;
    }));
    for (double deg : {90.0, 180.0, -90.0}) {
      INFO("turned by " << deg);
      const eadreg::SymmetryCheckResult wrong = check.check(c.source, turned(c.T_target_source, deg), tree, c.target_normals);
      CAPTURE(wrong.answer_support, wrong.best_alternative_support, wrong.message);
      CHECK_FALSE(wrong.ok);
    }
  }
}

TEST_CASE("symmetry: the alternatives refined on several threads give one thread's result", "[symmetry][parallel]") {
  const Case c = make_case(Scene::room, true);
  const eadreg::KdTree3f tree(c.target);
  eadreg::SymmetryCheckOptions several;
  several.threads = 3;
  const eadreg::SymmetryCheckResult a = eadreg::SymmetryCheck{}.check(c.source, c.T_target_source, tree, c.target_normals);
  const eadreg::SymmetryCheckResult b = eadreg::SymmetryCheck{several}.check(c.source, c.T_target_source, tree, c.target_normals);
  CHECK(a.ok == b.ok);
  CHECK(a.margin == b.margin);
  REQUIRE(a.alternatives.size() == b.alternatives.size());
  for (std::size_t i = 0; i < a.alternatives.size(); ++i) {
    CHECK(a.alternatives[i].name == b.alternatives[i].name);
    CHECK(a.alternatives[i].support == b.alternatives[i].support);
    CHECK(a.alternatives[i].T_target_source == b.alternatives[i].T_target_source);
  }
  several.threads = 0;
  CHECK_THROWS_AS(eadreg::SymmetryCheck{several}.check(c.source, c.T_target_source, tree, c.target_normals),
                  eadreg::invalid_argument);
}

TEST_CASE("symmetry: an answer beside the right one is pointed to the better supported pose next to it", "[symmetry]") {
  // 0.3 m above the truth the floor and ceiling miss the plane gate; the
  // alternatives refine back onto the truth, within the same-pose radius,
  // so they are not symmetric alternatives but a better answer nearby.
  const eadreg::SymmetryCheck check;
  const Case c = make_case(Scene::room, true);
  const eadreg::KdTree3f tree(c.target);
  const eadreg::SymmetryCheckResult right = check.check(c.source, c.T_target_source, tree, c.target_normals);
  CHECK(right.better_nearby == -1);
  eadreg::Transform lifted = c.T_target_source;
  lifted(2, 3) += 0.3;
  const eadreg::SymmetryCheckResult off = check.check(c.source, lifted, tree, c.target_normals);
  CAPTURE(off.answer_support, off.message);
  REQUIRE(off.better_nearby >= 0);
  const eadreg::SymmetryAlternative& nearby = off.alternatives[static_cast<std::size_t>(off.better_nearby)];
  CHECK(nearby.same_as_answer);
  CHECK(nearby.support > off.answer_support + check.options.min_support_margin);
  CHECK((nearby.T_target_source.topRightCorner<3, 1>() - c.T_target_source.topRightCorner<3, 1>()).norm() < 0.05);
}

TEST_CASE("symmetry: a non-symmetric room and a simulated street keep the right answer ok", "[symmetry]") {
  const eadreg::SymmetryCheck check;
  {
    const Case c = make_case(Scene::l_shaped, false);
    const eadreg::KdTree3f tree(c.target);
    const eadreg::SymmetryCheckResult r = check.check(c.source, c.T_target_source, tree, c.target_normals);
    CAPTURE(r.answer_support, r.best_alternative_support, r.message);
    CHECK(r.ok);
    CHECK(r.margin > 0.2);
    CHECK(r.vertical.z() > 0.99);
    CHECK_FALSE(check.check(c.source, turned(c.T_target_source, 180.0), tree, c.target_normals).ok);
  }
  // A simulated suburban VLP-16 pair under its ground truth, clouds and
  // normals prepared as the pipeline does (0.3 m voxels, normals within 3 m).
  eadreg::sim::SimConfig cfg;
  cfg.seed = 3;
  cfg.sensor = eadreg::sim::SensorKind::vlp16;
  const eadreg::sim::ScanPair pair = eadreg::sim::make_pair(cfg, 0, 10);
  const eadreg::Points3f source = eadreg::voxel_grid(pair.source.xyz, {}).points;
  const eadreg::KdTree3f tree(eadreg::voxel_grid(pair.target.xyz, {}).points);
  const eadreg::Points3f normals = eadreg::estimate_normals(tree, eadreg::NormalOptions{eadreg::Neighbourhood{3.0f, 48}});
  const eadreg::SymmetryCheckResult r = check.check(source, pair.T_target_source, tree, normals);
  CAPTURE(r.answer_support, r.best_alternative_support, r.message);
  CHECK(r.ok);
  // The street shifts ran; the answer 2 m along the street is beaten by its shift back.
  const auto shifted = std::find_if(r.alternatives.begin(), r.alternatives.end(), [](const eadreg::SymmetryAlternative& a) {
    return a.name.find("+2.0") == 0;
  });
  REQUIRE(shifted != r.alternatives.end());
  REQUIRE_FALSE(shifted->same_as_answer);
  const eadreg::SymmetryCheckResult off = check.check(source, shifted->T_target_source, tree, normals);
  CAPTURE(off.answer_support, off.best_alternative_support, off.message);
  CHECK_FALSE(off.ok);
  CHECK(off.message.find("along the less constrained wall axis") != std::string::npos);
  // Without the street shifts the turns alone let it pass.
  eadreg::SymmetryCheckOptions turns_only;
  turns_only.street_shifts_m.clear();
  CHECK(eadreg::SymmetryCheck(turns_only).check(source, shifted->T_target_source, tree, normals).ok);
}

TEST_CASE("symmetry: scans a metre apart keep the right answer ok though their ground rings align when shifted back",
          "[symmetry]") {
  // A sparse rural VLP-16 drive, each frame against the one before (as
  // eadreg odometry registers it). Counting the ground, the answer shifted
  // back along the road by about the motion lays the source's rings onto
  // the target's and is better supported than the truth.
  eadreg::sim::SimConfig cfg;
  cfg.seed = 7003;
  cfg.style = eadreg::sim::SceneStyle::rural_road;
  cfg.sensor = eadreg::sim::SensorKind::vlp16;
  eadreg::SymmetryCheckOptions with_ground;
  with_ground.street_max_normal_vertical = 1.0;
  int ok = 0, ok_with_ground = 0, frames = 0;
  for (int frame = 13; frame <= 20; ++frame, ++frames) {
    const eadreg::sim::ScanPair pair = eadreg::sim::make_pair(cfg, frame, -1);
    const eadreg::Points3f source = eadreg::voxel_grid(pair.source.xyz, {}).points;
    const eadreg::KdTree3f tree(eadreg::voxel_grid(pair.target.xyz, {}).points);
    const eadreg::Points3f normals = eadreg::estimate_normals(tree, eadreg::NormalOptions{eadreg::Neighbourhood{3.0f, 48}});
    const eadreg::SymmetryCheckResult r = eadreg::SymmetryCheck{}.check(source, pair.T_target_source, tree, normals);
    CAPTURE(frame, r.answer_support, r.best_alternative_support, r.message);
    CHECK(r.ok);
    ok += r.ok;
    ok_with_ground += eadreg::SymmetryCheck(with_ground).check(source, pair.T_target_source, tree, normals).ok;
  }
  CHECK(ok == frames);
  CHECK(ok_with_ground < frames);
}

TEST_CASE("symmetry: bad input throws eadreg::invalid_argument", "[symmetry]") {
  const Case c = make_case(Scene::room, false);
  const eadreg::KdTree3f tree(c.target);
  const eadreg::SymmetryCheck check;
  CHECK_THROWS_AS(check.check(c.source, c.T_target_source, tree, c.target_normals.leftCols(10)), eadreg::invalid_argument);
  CHECK_THROWS_AS(check.check(c.source.leftCols(3), c.T_target_source, tree, c.target_normals), eadreg::invalid_argument);
  eadreg::Transform bad = c.T_target_source;
  bad(0, 3) = std::nan("");
  CHECK_THROWS_AS(check.check(c.source, bad, tree, c.target_normals), eadreg::invalid_argument);
  eadreg::SymmetryCheckOptions o;
  o.min_support_margin = -0.1;
  CHECK_THROWS_AS(eadreg::SymmetryCheck(o).check(c.source, c.T_target_source, tree, c.target_normals), eadreg::invalid_argument);
  o = {};
  o.street_shifts_m = {-1.0};
  CHECK_THROWS_AS(eadreg::SymmetryCheck(o).check(c.source, c.T_target_source, tree, c.target_normals), eadreg::invalid_argument);
  o = {};
  o.street_shift_margin = std::nan("");
  CHECK_THROWS_AS(eadreg::SymmetryCheck(o).check(c.source, c.T_target_source, tree, c.target_normals), eadreg::invalid_argument);
  o = {};
  o.metres_per_unit = -1.0;
  CHECK_THROWS_AS(eadreg::SymmetryCheck(o).check(c.source, c.T_target_source, tree, c.target_normals), eadreg::invalid_argument);
  o = {};
  o.max_tilt_deg = 181.0;
  CHECK_THROWS_AS(eadreg::SymmetryCheck(o).check(c.source, c.T_target_source, tree, c.target_normals), eadreg::invalid_argument);
  o = {};
  o.refine_final_gate_m = 3.0;
  CHECK_THROWS_AS(eadreg::SymmetryCheck(o).check(c.source, c.T_target_source, tree, c.target_normals), eadreg::invalid_argument);
  o = {};
  o.enabled = false;
  CHECK(eadreg::SymmetryCheck(o).check(c.source, c.T_target_source, tree, c.target_normals).ok);
}
