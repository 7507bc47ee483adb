// The bad-input table of docs/robustness.md: one TEST_CASE per row, named
// after it, against the public API (eadreg::align, Pipeline::register_pair,
// Model::load, the KITTI reader). Then concurrency and determinism
// ([concurrency], also run under ThreadSanitizer by scripts/sanitize.sh).
#include <catch2/catch.hpp>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <string_view>
#include <thread>
#include <utility>
#include <variant>
#include <vector>

#include <sys/stat.h>
#include <unistd.h>

#include <eadreg/eadreg.hpp>
#include <eadreg/io/kitti_bin.hpp>
#include <eadreg/io/point_cloud_file.hpp>
#include <eadreg/odometry/odometry.hpp>
#include <eadreg/sim/simulator.hpp>

#include "fixture_model.hpp"
#include "indoor_walk.hpp"
#include "temp_dir.hpp"

namespace {

using eadreg::Points3d;
using eadreg::Points3f;
using eadreg::RegistrationResult;
using eadreg::Status;
using eadreg::Transform;

std::shared_ptr<const eadreg::Model> fixture_model() {
  static const std::shared_ptr<const eadreg::Model> model = eadreg::Model::from_weights(eadreg_test::fixture_weights());
  return model;
}

eadreg::AlignOptions default_options() {
  eadreg::AlignOptions o;
  o.model = fixture_model();
  return o;
}

double rte(const Transform& estimate, const Transform& truth) {
  return eadreg::relative_translation_error_m(estimate, truth);
}
double rre(const Transform& estimate, const Transform& truth) {
  return eadreg::relative_rotation_error_deg(estimate, truth);
}

Transform translation(const Eigen::Vector3d& t) {
  Transform T = Transform::Identity();
  T.topRightCorner<3, 1>() = t;
  return T;
}

Transform pose(double x, double y, double z, double yaw_deg) {
  Transform T = translation({x, y, z});
  T.topLeftCorner<3, 3>() = Eigen::AngleAxisd(eadreg::detail::degrees_to_radians(yaw_deg), Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return T;
}

/// The shared realistic pair: suburban scene, HDL-64E, frames 0 -> 5.
const eadreg::sim::ScanPair& suburban_pair() {
  static const eadreg::sim::ScanPair pair = [] {
    eadreg::sim::SimConfig config;
    config.seed = 3;
    return eadreg::sim::make_pair(config, 0, 5);
  }();
  return pair;
}

/// Points in a w x w x w cube, seeded.
Points3f random_cube(Eigen::Index n, float w, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(-w / 2, w / 2);
  Points3f p(3, n);
  for (Eigen::Index i = 0; i < n; ++i) p.col(i) << u(rng), u(rng), u(rng);
  return p;
}

/// An infinite plane of the world: normal . x = offset.
struct Plane {
  Eigen::Vector3d normal;
  double offset;
};

/// A straight tunnel along x: floor, ceiling 6 m up, walls 4 m right and 6 m
/// left of a sensor on its axis.
std::vector<Plane> straight_tunnel() {
  return {{Eigen::Vector3d::UnitZ(), 0.0}, {Eigen::Vector3d::UnitZ(), 6.0}, {Eigen::Vector3d::UnitY(), -4.0}, {Eigen::Vector3d::UnitY(), 6.0}};
}

/// Casts a sensor's beams (1000 azimuths per ring, its range noise and
/// limits; the HDL-64E unless told) from `T_world_sensor` onto planes;
/// points in the sensor frame. Scenes made only of planes are the textbook
/// degenerate cases.
Points3f scan_planes(const std::vector<Plane>& planes, const Transform& T_world_sensor, std::uint64_t seed,
                     eadreg::sim::SensorKind kind = eadreg::sim::SensorKind::hdl64e) {
  const eadreg::sim::SensorModel sensor = eadreg::sim::sensor_model(kind);
  const Eigen::Matrix3d R = T_world_sensor.topLeftCorner<3, 3>();
  const Eigen::Vector3d origin = T_world_sensor.topRightCorner<3, 1>();
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, sensor.range_noise_sigma);
  constexpr int kAzimuths = 1000;
  std::vector<Eigen::Vector3f> points;
  for (double elevation_deg : sensor.elevation_deg) {
    const double e = eadreg::detail::degrees_to_radians(elevation_deg);
    for (int a = 0; a < kAzimuths; ++a) {
      const double az = 2.0 * eadreg::detail::kPi * a / kAzimuths;
      const Eigen::Vector3d dir_sensor(std::cos(e) * std::cos(az), std::cos(e) * std::sin(az), std::sin(e));
      const Eigen::Vector3d dir_world = R * dir_sensor;
      double range = std::numeric_limits<double>::infinity();
      for (const Plane& plane : planes) {
        const double along = plane.normal.dot(dir_world);
        if (std::abs(along) < 1e-9) continue;
        const double t = (plane.offset - plane.normal.dot(origin)) / along;
        if (t > sensor.min_range && t < range) range = t;
      }
      if (!(range < sensor.max_range)) continue;
      points.push_back(((range + noise(rng)) * dir_sensor).cast<float>());
    }
  }
  Points3f out(3, static_cast<Eigen::Index>(points.size()));
  for (std::size_t i = 0; i < points.size(); ++i) out.col(static_cast<Eigen::Index>(i)) = points[i];
  return out;
}

/// Exact comparison of everything a registration reports (timings aside).
void require_bit_identical(const RegistrationResult& a, const RegistrationResult& b) {
  REQUIRE(a.status == b.status);
  REQUIRE(a.message == b.message);
  REQUIRE(a.T_target_source == b.T_target_source);
  REQUIRE(a.T_coarse == b.T_coarse);
  REQUIRE(a.T_fine_steps.size() == b.T_fine_steps.size());
  for (std::size_t i = 0; i < a.T_fine_steps.size(); ++i) REQUIRE(a.T_fine_steps[i] == b.T_fine_steps[i]);
  REQUIRE(a.coarse_confidence == b.coarse_confidence);
  REQUIRE(a.fine_confidence == b.fine_confidence);
  REQUIRE(a.inlier_ratio == b.inlier_ratio);
  REQUIRE(a.source_points == b.source_points);
  REQUIRE(a.target_points == b.target_points);
  REQUIRE(a.source_kept == b.source_kept);
  REQUIRE(a.target_kept == b.target_kept);
}

using TempDir = eadreg_test::TempDir;

void write_bytes(const std::string& path, const std::vector<unsigned char>& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  REQUIRE(out.good());
}

/// A copy of `in` whose tensor `tensor_name` has `shape` instead (values 0.1).
eadreg::WeightsFile with_tensor_shape(const eadreg::WeightsFile& in, const std::string& tensor_name,
                                      const std::vector<std::int64_t>& shape) {
  eadreg::WeightsFile out(in.name());
  for (const auto& [key, value] : in.hyper_parameters()) {
    if (const auto* i = std::get_if<std::int64_t>(&value)) {
      out.set_int(key, *i);
    } else if (const auto* d = std::get_if<double>(&value)) {
      out.set_float(key, *d);
    } else if (const auto* s = std::get_if<std::string>(&value)) {
      out.set_string(key, *s);
    } else {
      out.set_int_list(key, std::get<std::vector<std::int64_t>>(value));
    }
  }
  for (const auto& t : in.tensors()) {
    if (t.name != tensor_name) {
      out.add_tensor(t.name, t.shape, t.values);
      continue;
    }
    std::size_t n = 1;
    for (std::int64_t d : shape) n *= static_cast<std::size_t>(d);
    out.add_tensor(t.name, shape, std::vector<float>(n, 0.1f));
  }
  return out;
}

}  // namespace

// ---- rows of docs/robustness.md ---------------------------------------------

TEST_CASE("robustness: empty clouds", "[robustness]") {
  const Points3f empty(3, 0);
  const Points3f cloud = random_cube(500, 20.0f, 1);
  CHECK_THROWS_MATCHES(eadreg::align(empty, cloud, default_options()), eadreg::invalid_argument,
                       Catch::Matchers::Message("register_pair (source): expected at least 1 points, found 0"));
  CHECK_THROWS_MATCHES(eadreg::align(cloud, empty, default_options()), eadreg::invalid_argument,
                       Catch::Matchers::Message("register_pair (target): expected at least 1 points, found 0"));
  const std::vector<Eigen::Vector3d> empty_vector;
  CHECK_THROWS_AS(eadreg::align(empty_vector, empty_vector, default_options()), eadreg::invalid_argument);
  // No model is misuse too, caught before any work.
  CHECK_THROWS_WITH(eadreg::align(cloud, cloud, eadreg::AlignOptions{}), Catch::Contains("AlignOptions::model is empty"));
}

TEST_CASE("robustness: clouds of 1 to 10 points", "[robustness]") {
  for (Eigen::Index n = 1; n <= 10; ++n) {
    INFO("points: " << n);
    const Points3f tiny = random_cube(n, 20.0f, static_cast<std::uint64_t>(n));
    const RegistrationResult r = eadreg::align(tiny, tiny, default_options());
    CHECK(r.status == Status::too_few_points);
    CHECK(r.source_points == n);
    CHECK_THAT(r.message, Catch::Contains("at least 100 are needed"));
    CHECK(r.T_target_source == Transform::Identity());
  }
  // One tiny cloud against a real scan: the real one is processed, the status
  // still names the tiny one.
  const RegistrationResult r = eadreg::align(random_cube(5, 20.0f, 5), suburban_pair().target.xyz, default_options());
  CHECK(r.status == Status::too_few_points);
  CHECK(r.source_points == 5);
  CHECK(r.target_points > 1000);
  CHECK_THAT(r.message, Catch::Contains("the source has 5"));
}

TEST_CASE("robustness: all points identical", "[robustness]") {
  const Points3f same = Points3f::Constant(3, 20000, 7.5f);
  const RegistrationResult r = eadreg::align(same, same, default_options());
  CHECK(r.status == Status::too_few_points);
  CHECK(r.source_points == 1);  // one voxel
  CHECK(r.target_points == 1);
  CHECK_THAT(r.message, Catch::Contains("1 distinct points"));
  CHECK(r.T_target_source == Transform::Identity());
}

namespace {
/// 40 m of a straight line (133 voxels, above min_points).
const RegistrationResult& collinear_result() {
  static const RegistrationResult r = [] {
    Points3f line(3, 4000);
    for (Eigen::Index i = 0; i < line.cols(); ++i) {
      const float s = 0.01f * static_cast<float>(i);
      line.col(i) << s, 0.5f * s, 0.1f * s;
    }
    const Transform T_target_source = translation({1.0, 0.5, 0.1});
    const Points3f moved = eadreg::transform_points(T_target_source, line);
    const eadreg::Pipeline<> pipeline(fixture_model(), eadreg::presets::kitti());
    return pipeline.register_pair(line, moved);
  }();
  return r;
}
}  // namespace

TEST_CASE("robustness: collinear points", "[robustness]") {
  const RegistrationResult& r = collinear_result();
  INFO(eadreg::to_string(r.status) << ": " << r.message);
  CHECK(r.source_points > 100);
  CHECK(r.status != Status::ok);
  CHECK(r.T_target_source.allFinite());
}

TEST_CASE("robustness: collinear points are reported as degenerate", "[robustness]") {
  // The shape test on each preprocessed cloud says so before any matching.
  const RegistrationResult& r = collinear_result();
  INFO(eadreg::to_string(r.status) << ": " << r.message);
  CHECK(r.status == Status::degenerate);
  CHECK_THAT(r.message, Catch::StartsWith("the source is collinear"));
}

TEST_CASE("robustness: planar-only scene (flat field)", "[robustness]") {
  // Only the ground plane; the sensor 1.73 m above it moves 3 m forward,
  // 0.5 m left and turns 5 degrees between the scans. In-plane translation
  // and yaw are unconstrained: the dense refinement's information test says so.
  const std::vector<Plane> ground{{Eigen::Vector3d::UnitZ(), 0.0}};
  const Points3f source = scan_planes(ground, pose(0, 0, 1.73, 0), 1);
  const Points3f target = scan_planes(ground, pose(3, 0.5, 1.73, 5), 2);
  const RegistrationResult r = eadreg::align(source, target, default_options());
  INFO(eadreg::to_string(r.status) << ": " << r.message);
  CHECK(r.source_points > 1000);
  CHECK(r.status == Status::degenerate);
  CHECK_THAT(r.message, Catch::Contains("unconstrained"));
  CHECK(r.T_target_source.allFinite());
}

TEST_CASE("robustness: tunnel (degenerate along its axis)", "[robustness]") {
  // A straight tunnel along x: floor, ceiling 6 m up, walls 4 m right and 6 m
  // left of the sensor; the sensor drives 4 m along it. Nothing constrains x:
  // the normal-spread test names that direction, and the answer shifted
  // along it does not refine back (WeakAxisCheck). Without that check (off,
  // or no dense refinement) the answer is reported degenerate, with the
  // cloud's reason.
  const std::vector<Plane> tunnel = straight_tunnel();
  const Transform T_world_source = pose(0, 0, 1.73, 0), T_world_target = pose(4, 0, 1.73, 0);
  const Transform truth = eadreg::inverse_rigid(T_world_target) * T_world_source;
  const RegistrationResult r = eadreg::align(scan_planes(tunnel, T_world_source, 1), scan_planes(tunnel, T_world_target, 2),
                                             default_options());
  INFO(eadreg::to_string(r.status) << ": " << r.message << "; RTE " << rte(r.T_target_source, truth) << " m, RRE "
                                   << rre(r.T_target_source, truth) << " deg");
  // A lambda, not a stored Catch2 matcher: combined matchers keep references to temporaries.
  const auto names_the_axis = [](const std::string& message) {
    return message.find("has surface normals that leave translation along (1.00, ") != std::string::npos ||
           message.find("has surface normals that leave translation along (-1.00, ") != std::string::npos;
  };
  CHECK(r.status == Status::degenerate);
  CHECK(names_the_axis(r.message));
  CHECK_THAT(r.message, Catch::Contains("does not come back"));
  CHECK((r.message.find("; shifted +2.0 m along it") != std::string::npos ||
         r.message.find("; shifted -2.0 m along it") != std::string::npos));
  // The same scans in units of 0.5 m at the scene scale 0.5: the same clouds
  // inside, and the message's lengths in the input's units.
  eadreg::AlignOptions halves = default_options();
  halves.pipeline.input.scale.automatic = false;
  halves.pipeline.input.scale.fixed = 0.5;
  const RegistrationResult h = eadreg::align(scan_planes(tunnel, T_world_source, 1) * 0.5f,
                                             scan_planes(tunnel, T_world_target, 2) * 0.5f, halves);
  INFO(eadreg::to_string(h.status) << ": " << h.message);
  CHECK(h.status == Status::degenerate);
  CHECK((h.message.find("; shifted +1.0 m along it") != std::string::npos ||
         h.message.find("; shifted -1.0 m along it") != std::string::npos));
  eadreg::AlignOptions unchecked = default_options();
  unchecked.pipeline.dense.check.weak_axis.enabled = false;
  const RegistrationResult flagged =
      eadreg::align(scan_planes(tunnel, T_world_source, 1), scan_planes(tunnel, T_world_target, 2), unchecked);
  INFO(eadreg::to_string(flagged.status) << ": " << flagged.message);
  CHECK(flagged.status == Status::degenerate);
  CHECK_THAT(flagged.message, Catch::StartsWith("the source "));
  CHECK(names_the_axis(flagged.message));
  CHECK_THAT(flagged.message, Catch::EndsWith("not checked along it (the weak-axis check is off)"));
  CHECK(flagged.stage_times.back().stage == "dense_refine");  // matched and refined, then flagged
  eadreg::AlignOptions paper = default_options();
  paper.pipeline = eadreg::presets::paper();
  const RegistrationResult unrefined =
      eadreg::align(scan_planes(tunnel, T_world_source, 1), scan_planes(tunnel, T_world_target, 2), paper);
  INFO(eadreg::to_string(unrefined.status) << ": " << unrefined.message);
  CHECK(unrefined.status == Status::degenerate);
  CHECK(names_the_axis(unrefined.message));
  CHECK_THAT(unrefined.message, Catch::EndsWith("not checked along it (no dense refinement)"));
}

TEST_CASE("robustness: tunnel seen by a VLP-16 (stray normals along its axis)", "[robustness]") {
  // The VLP-16's sparse rings give the tunnel's floor normals along its axis
  // (a neighbourhood holding one ring), so the normal spread looks healthy;
  // the cloud still looks alike shifted along that axis, and the pair
  // check finds nothing holding it. Before both tests: `ok`, 4 m off.
  const std::vector<Plane> tunnel = straight_tunnel();
  const auto vlp16 = eadreg::sim::SensorKind::vlp16;
  const Transform T_world_source = pose(0, 0, 1.73, 0), T_world_target = pose(4, 0, 1.73, 0);
  const Transform truth = eadreg::inverse_rigid(T_world_target) * T_world_source;
  const RegistrationResult r = eadreg::align(scan_planes(tunnel, T_world_source, 1, vlp16),
                                             scan_planes(tunnel, T_world_target, 2, vlp16), default_options());
  INFO(eadreg::to_string(r.status) << ": " << r.message << "; RTE " << rte(r.T_target_source, truth) << " m");
  CHECK(r.status == Status::degenerate);
  CHECK_THAT(r.message, Catch::Contains("looks alike shifted 2.0 m along (1.00, ") || Catch::Contains("looks alike shifted 2.0 m along (-1.00, "));
  CHECK_THAT(r.message, Catch::Contains("does not come back"));
}

TEST_CASE("robustness: NaN and Inf coordinates", "[robustness]") {
  const Points3f good = random_cube(300, 20.0f, 3);
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  struct Case {
    const char* what;
    bool in_source;
    Eigen::Index point;
    int axis;
    float value;
  };
  for (const Case& c : {Case{"NaN x in source", true, 17, 0, nan}, Case{"+Inf z in target", false, 0, 2, inf},
                        Case{"-Inf y in target", false, 299, 1, -inf}}) {
    INFO(c.what);
    Points3f bad = good;
    bad(c.axis, c.point) = c.value;
    const std::string expected = std::string("register_pair (") + (c.in_source ? "source" : "target") + "): point " +
                                 std::to_string(c.point) + " has a NaN or infinite coordinate";
    if (c.in_source) {
      CHECK_THROWS_MATCHES(eadreg::align(bad, good, default_options()), eadreg::invalid_argument,
                           Catch::Matchers::Message(expected));
    } else {
      CHECK_THROWS_MATCHES(eadreg::align(good, bad, default_options()), eadreg::invalid_argument,
                           Catch::Matchers::Message(expected));
    }
  }
  // Double input: checked after conversion, same message.
  Points3d bad_double = good.cast<double>();
  bad_double(1, 4) = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_WITH(eadreg::align(bad_double, good, default_options()), Catch::Contains("point 4 has a NaN"));
  // A double too large for float becomes Inf: rejected, not wrapped.
  bad_double = good.cast<double>();
  bad_double(0, 9) = 1e300;
  CHECK_THROWS_WITH(eadreg::align(good, bad_double, default_options()), Catch::Contains("point 9 has a NaN or infinite"));
}

TEST_CASE("robustness: NaN and Inf coordinates in a KITTI .bin file", "[robustness][io]") {
  // The writer refuses non-finite points, so the file is built by hand:
  // float32 x y z intensity per point, little-endian (as on this machine).
  static_assert(sizeof(float) == 4, "KITTI .bin stores float32");
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  const std::vector<float> records{1, 2, 3, 0.5f, 4, 5, 6, 0.5f, 7, nan, 9, 0.5f, 10, 11, inf, 0.5f, 13, 14, 15, 0.5f};
  std::vector<unsigned char> bytes(records.size() * sizeof(float));
  std::memcpy(bytes.data(), records.data(), bytes.size());
  TempDir dir;
  const std::string path = dir.file("nan.bin");
  write_bytes(path, bytes);
  CHECK_THROWS_MATCHES(eadreg::io::read_kitti_bin(path), eadreg::format_error,
                       Catch::Matchers::Predicate<std::exception>([&](const std::exception& e) {
                         const std::string m = e.what();
                         return m.rfind(path + ": point 2, field 'y'", 0) == 0 && m.find("found NaN") != std::string::npos;
                       }, "names the file, point 2 and its field y"));
  const eadreg::io::Scan dropped = eadreg::io::read_kitti_bin(path, eadreg::io::NonFinite::drop);
  CHECK(dropped.xyz.cols() == 3);
  CHECK(dropped.dropped_non_finite == 2);
  CHECK(dropped.xyz.allFinite());
  CHECK(dropped.xyz(2, 2) == 15.0f);
}

namespace {
/// Karlsruhe in UTM zone 32 (where KITTI was recorded) and the round 1e6 m.
const Eigen::Vector3d kUtmKarlsruhe(456000.0, 5429000.0, 115.0);
const Eigen::Vector3d kUtmMillion(1.0e6, 1.0e6, 0.0);

struct UtmRun {
  RegistrationResult result;
  Transform truth;           ///< in the offset frame
  Eigen::Vector3d centre;    ///< where the errors are measured
};

/// The suburban pair with `offset` added to both clouds, in double or float.
UtmRun utm_run(const Eigen::Vector3d& offset, bool as_float) {
  const auto& pair = suburban_pair();
  const Points3d source = pair.source.xyz.cast<double>().colwise() + offset;
  const Points3d target = pair.target.xyz.cast<double>().colwise() + offset;
  UtmRun run;
  run.truth = translation(offset) * pair.T_target_source * translation(-offset);
  run.centre = source.rowwise().mean();
  if (as_float) {
    const Points3f source_f = source.cast<float>(), target_f = target.cast<float>();
    run.result = eadreg::align(source_f, target_f, default_options());
  } else {
    run.result = eadreg::align(source, target, default_options());
  }
  return run;
}

const UtmRun& utm_double() {
  static const UtmRun run = utm_run(kUtmKarlsruhe, false);
  return run;
}
const UtmRun& utm_float() {
  static const UtmRun run = utm_run(kUtmMillion, true);
  return run;
}

/// Errors of a far-from-origin transform measured at `centre` (at the
/// origin, a 0.01 degree error would read as ~1 km of translation).
void check_registered_at(const UtmRun& run, double max_rte_m, double max_rre_deg) {
  const Transform to_local = translation(-run.centre), from_local = translation(run.centre);
  const Transform estimate = to_local * run.result.T_target_source * from_local;
  const Transform truth = to_local * run.truth * from_local;
  INFO(eadreg::to_string(run.result.status) << ": " << run.result.message << "; RTE at the cloud " << rte(estimate, truth)
                                            << " m, RRE " << rre(estimate, truth) << " deg");
  CHECK(run.result.status == Status::ok);
  CHECK(rte(estimate, truth) < max_rte_m);
  CHECK(rre(estimate, truth) < max_rre_deg);
  // The intermediate answers are shifted back too (the fine stage is within
  // the dense refinement's ~1 m basin).
  REQUIRE_FALSE(run.result.T_fine_steps.empty());
  CHECK(rte(to_local * run.result.T_fine_steps.back() * from_local, truth) < 1.0);
  CHECK(rte(to_local * run.result.T_coarse * from_local, truth) < 2.0);
}
}  // namespace

TEST_CASE("robustness: huge coordinates (UTM offsets)", "[robustness]") {
  // register_pair recentres both clouds in double on the target's centroid
  // before the float stages, and shifts every transform back.
  SECTION("double clouds at Karlsruhe's UTM coordinates") { check_registered_at(utm_double(), 0.1, 0.1); }
  SECTION("float clouds 1e6 m from the origin") { check_registered_at(utm_float(), 0.1, 0.1); }
}

TEST_CASE("robustness: mismatched densities (VLP-16 against HDL-64E)", "[robustness]") {
  // One scene, two sensors: a VLP-16 source at frame 0, an HDL-64E target at
  // frame 5 (about 4.5 times as many points).
  eadreg::sim::SimConfig vlp16;
  vlp16.seed = 3;
  vlp16.sensor = eadreg::sim::SensorKind::vlp16;
  eadreg::sim::SimConfig hdl64e = vlp16;
  hdl64e.sensor = eadreg::sim::SensorKind::hdl64e;
  eadreg::sim::Simulator sparse(vlp16), dense(hdl64e);
  const eadreg::sim::SimulatedScan source = sparse.scan(0), target = dense.scan(5);
  const Transform truth = eadreg::inverse_rigid(dense.T_world_sensor(5)) * sparse.T_world_sensor(0);
  REQUIRE(target.xyz.cols() > 3 * source.xyz.cols());
  // The shipped model: the fixture's nearest-descriptor scores are not enough
  // once the ground mask leaves only the structure of the sparse scan.
  const RegistrationResult r =
      eadreg::align(source.xyz, target.xyz, {eadreg::Model::load(std::string(EADREG_SOURCE_DIR) + "/models/eadreg.eadw")});
  INFO(eadreg::to_string(r.status) << ": " << r.message);
  CHECK(r.status == Status::ok);
  CHECK(rte(r.T_target_source, truth) < 0.1);
  CHECK(rre(r.T_target_source, truth) < 0.5);
}

TEST_CASE("robustness: pair with no overlap", "[robustness]") {
  const auto& pair = suburban_pair();
  SECTION("the same road, 400 frames (some 350 m) apart") {
    eadreg::sim::SimConfig config;
    config.seed = 3;
    eadreg::sim::Simulator sim(config);
    const eadreg::sim::SimulatedScan far = sim.scan(400);
    REQUIRE((sim.T_world_sensor(400).topRightCorner<3, 1>() - sim.T_world_sensor(0).topRightCorner<3, 1>()).norm() > 250.0);
    const RegistrationResult r = eadreg::align(pair.source.xyz, far.xyz, default_options());
    INFO(eadreg::to_string(r.status) << ": " << r.message);
    CHECK(r.status != Status::ok);
    CHECK(r.T_target_source.allFinite());
  }
  SECTION("another scene (another seed)") {
    eadreg::sim::SimConfig config;
    config.seed = 11;
    eadreg::sim::Simulator sim(config);
    const RegistrationResult r = eadreg::align(pair.source.xyz, sim.scan(5).xyz, default_options());
    INFO(eadreg::to_string(r.status) << ": " << r.message);
    CHECK(r.status != Status::ok);
    CHECK(r.T_target_source.allFinite());
  }
}

TEST_CASE("robustness: levels larger than the preprocessed cloud or smaller than K and J", "[robustness]") {
  // --levels 1024,16385 threw inside register_local's OpenMP region
  // (std::terminate in an OpenMP build); now the levels are checked first.
  const auto& pair = suburban_pair();
  const auto message = [&](std::vector<std::size_t> levels) {
    eadreg::PipelineOptions options = eadreg::presets::kitti();
    options.levels = std::move(levels);
    const eadreg::Pipeline<> pipeline(fixture_model(), options);
    try {
      (void)pipeline.register_pair(pair.source.xyz, pair.target.xyz);
    } catch (const eadreg::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  CHECK_THAT(message({1024, 16385}), Catch::Contains("level 1 (fine) has 16385 superpoints, more than the 16384 points"));
  CHECK_THAT(message({2, 2}), Catch::Contains("level 0 (coarse) has 2 superpoints, fewer than the 8 candidates (K)"));
  CHECK_THAT(message({1024, 2}), Catch::Contains("level 1 (fine) has 2 superpoints, fewer than the 3 candidates (K)"));
  // check_options() says the same before any input exists.
  eadreg::PipelineOptions options = eadreg::presets::kitti();
  options.levels = {1024, 16385};
  CHECK_THROWS_AS(eadreg::Pipeline<>(fixture_model(), options).check_options(), eadreg::invalid_argument);
}

namespace {
/// A detector that fails on the target only, as any policy may throw.
struct FailingDetector : eadreg::SuperpointDetector<> {
  std::vector<eadreg::SuperpointLevel> operator()(const Points3f& dense) const {
    if (dense.cols() > 0 && dense(0, 0) > 1000.0f) throw eadreg::invalid_argument("FailingDetector: refused");
    return eadreg::SuperpointDetector<>::operator()(dense);
  }
};
}  // namespace

TEST_CASE("robustness: an exception of a stage run per cloud reaches the caller", "[robustness]") {
  // describe() runs in an OpenMP region when threads > 1: the exception is
  // kept and rethrown after it, in every build.
  eadreg::PipelineOptions options = eadreg::presets::kitti();
  options.threads = 2;
  options.input.recentre_beyond_m = 1e12;  // keep the far target where the detector sees it
  const eadreg::Pipeline<FailingDetector> pipeline(fixture_model(), options);
  const auto& pair = suburban_pair();
  const Points3f far_target = pair.target.xyz.array() + 2000.0f;
  CHECK_THROWS_WITH(pipeline.register_pair(pair.source.xyz, far_target), "FailingDetector: refused");
}

TEST_CASE("robustness: clouds 0 to 1e7 m from the origin (local map frames)", "[robustness]") {
  // Between ~150 and 1000 m the dense refinement's information test (its
  // Jacobian [p x n, n] grows with |p|) called right answers degenerate;
  // recentring now starts at recentre_beyond_m = 20 m. 4096 dense points keep it short.
  const auto& pair = suburban_pair();
  eadreg::Pipeline<> pipeline(fixture_model(), eadreg::presets::kitti());
  pipeline.sampler.point_count = 4096;
  const Eigen::Vector3d direction = Eigen::Vector3d(1.0, 1.0, 0.1).normalized();
  Transform at_origin = Transform::Identity();
  for (double distance : {0.0, 200.0, 500.0, 1.0e4, 1.0e7}) {
    const Eigen::Vector3d offset = distance * direction;
    const Points3d source = pair.source.xyz.cast<double>().colwise() + offset;
    const Points3d target = pair.target.xyz.cast<double>().colwise() + offset;
    const RegistrationResult r = pipeline.register_pair(source, target);
    // Errors measured in the sensor frame of the source (the cloud's frame).
    const Transform estimate = translation(-offset) * r.T_target_source * translation(offset);
    INFO("offset " << distance << " m: " << eadreg::to_string(r.status) << ": " << r.message << "; RTE "
                   << rte(estimate, pair.T_target_source) << " m, RRE " << rre(estimate, pair.T_target_source));
    CHECK(r.status == Status::ok);
    CHECK(rte(estimate, pair.T_target_source) < 0.1);
    CHECK(rre(estimate, pair.T_target_source) < 0.1);
    if (distance == 0.0) at_origin = r.T_target_source;
  }
  // Scans in a sensor frame (centroids within 3.6 m of it) are never shifted:
  // the same answer, bit for bit, as with recentring switched off.
  eadreg::Pipeline<> never(fixture_model(), eadreg::presets::kitti());
  never.sampler.point_count = 4096;
  never.options.input.recentre_beyond_m = 1e12;
  REQUIRE(pair.target.xyz.cast<double>().rowwise().mean().norm() < 20.0);
  CHECK(never.register_pair(pair.source.xyz, pair.target.xyz).T_target_source == at_origin);
}

TEST_CASE("robustness: scans and weights that are not regular files", "[robustness][io]") {
  // A symlink to /dev/zero was read until memory ran out, a FIFO blocked.
  TempDir dir;
  const std::string zero = dir.file("zero.bin"), fifo = dir.file("fifo.pcd");
  REQUIRE(symlink("/dev/zero", zero.c_str()) == 0);
  REQUIRE(mkfifo(fifo.c_str(), 0600) == 0);
  CHECK_THROWS_WITH(eadreg::io::read_kitti_bin(zero), Catch::Contains("zero.bin: is a character device"));
  CHECK_THROWS_WITH(eadreg::io::read_point_cloud(fifo), Catch::Contains("fifo.pcd: is a FIFO"));
  CHECK_THROWS_WITH(eadreg::io::read_pcd(fifo), Catch::Contains("fifo.pcd: is a FIFO"));
  CHECK_THROWS_WITH(eadreg::io::read_point_cloud(dir.path.string()), Catch::Contains("is a directory"));
  CHECK_THROWS_AS(eadreg::io::read_regular_file(zero), eadreg::io_error);
}

namespace {
const RegistrationResult& self_result() {
  static const RegistrationResult r = eadreg::align(suburban_pair().source.xyz, suburban_pair().source.xyz, default_options());
  return r;
}
}  // namespace

TEST_CASE("robustness: source equal to target", "[robustness]") {
  const RegistrationResult& r = self_result();
  INFO(eadreg::to_string(r.status) << ": " << r.message << "; max |T - I| "
                                   << (r.T_target_source - Transform::Identity()).cwiseAbs().maxCoeff());
  CHECK(r.status == Status::ok);
  CHECK(r.T_target_source.isApprox(Transform::Identity(), 1e-3));
  CHECK(rte(r.T_target_source, Transform::Identity()) < 1e-3);
  CHECK(rre(r.T_target_source, Transform::Identity()) < 1e-2);
}

TEST_CASE("robustness: source equal to target gives the identity to 1e-6", "[robustness]") {
  // Both clouds use one subset seed, so they are preprocessed identically and
  // every stage's fixpoint is the identity, when every dense point is a
  // refinement target. (With the default even-stride half, the source points
  // between the targets sit a little off their neighbours' planes: within
  // 1 mm, the test above.)
  eadreg::AlignOptions options = default_options();
  options.pipeline.dense.max_target_points = 0;
  const RegistrationResult r = eadreg::align(suburban_pair().source.xyz, suburban_pair().source.xyz, options);
  INFO("max |T - I| " << (r.T_target_source - Transform::Identity()).cwiseAbs().maxCoeff());
  CHECK((r.T_target_source - Transform::Identity()).cwiseAbs().maxCoeff() < 1e-6);
}

TEST_CASE("robustness: weights file truncated, corrupted, of the wrong version or the wrong shapes", "[robustness][weights]") {
  TempDir dir;
  const std::vector<unsigned char> good = eadreg_test::fixture_weights().serialize();
  const std::string good_path = dir.file("good.eadw");
  write_bytes(good_path, good);
  REQUIRE(eadreg::Model::load(good_path)->hyper().descriptor_dim == 33);
  const auto load_fails_with = [&](const std::vector<unsigned char>& bytes, const std::string& expected) {
    const std::string path = dir.file("bad.eadw");
    write_bytes(path, bytes);
    INFO(expected);
    CHECK_THROWS_MATCHES(eadreg::Model::load(path), eadreg::format_error,
                         Catch::Matchers::Predicate<std::exception>([&](const std::exception& e) {
                           const std::string m = e.what();
                           return m.rfind(path + ": ", 0) == 0 && m.find(expected) != std::string::npos;
                         }, "starts with the path and names the problem"));
  };

  SECTION("truncated") {
    load_fails_with({}, "file size: expected at least");
    load_fails_with(std::vector<unsigned char>(good.begin(), good.begin() + 20), "file too short");
    load_fails_with(std::vector<unsigned char>(good.begin(), good.begin() + static_cast<std::ptrdiff_t>(good.size() / 2)),
                    "(file truncated)");
    load_fails_with(std::vector<unsigned char>(good.begin(), good.end() - 1), "(file truncated)");
  }
  SECTION("corrupted") {
    std::vector<unsigned char> bad = good;
    bad[bad.size() - 64] ^= 0x10;  // a tensor value
    load_fails_with(bad, "checksum mismatch: the file is damaged");
    bad = good;
    bad[0] = 'X';
    load_fails_with(bad, "not an eadreg weights file");
  }
  SECTION("wrong version") {
    std::vector<unsigned char> bad = good;
    bad[8] = 3;  // format version, u32 little-endian at offset 8 (1 and 2 are read)
    load_fails_with(bad, "format version: expected 1 to 2");
  }
  SECTION("wrong shapes") {
    const eadreg::WeightsFile fixture = eadreg_test::fixture_weights();
    // The coarse trunk's input width no longer matches the feature layout.
    const auto trunk = fixture.tensor("coarse.trunk.0.weight");
    const eadreg::WeightsFile narrow = with_tensor_shape(fixture, "coarse.trunk.0.weight", {trunk.shape[0], trunk.shape[1] - 1});
    CHECK_THROWS_MATCHES(eadreg::Model::from_weights(narrow), eadreg::format_error,
                         Catch::Matchers::Predicate<std::exception>([](const std::exception& e) {
                           return std::string(e.what()).find("coarse.trunk.0.weight") != std::string::npos;
                         }, "names coarse.trunk.0.weight"));
    // A logit layer fed by more channels than the trunk gives.
    const eadreg::WeightsFile wide = with_tensor_shape(fixture, "fine.logit.weight", {1, 2});
    CHECK_THROWS_WITH(eadreg::Model::from_weights(wide), Catch::Contains("fine.logit.weight' shape: expected [1, 1]"));
    // Hyper-parameters that disagree with the tensors.
    eadreg::WeightsFile mismatch = fixture;
    mismatch.set_int("descriptor_dim", 32);
    CHECK_THROWS_WITH(eadreg::Model::from_weights(mismatch), Catch::Contains("for descriptor_dim 32"));
    // The same through a file on disk.
    const std::string path = dir.file("narrow.eadw");
    narrow.save(path);
    CHECK_THROWS_AS(eadreg::Model::load(path), eadreg::format_error);
  }
  SECTION("missing file") {
    CHECK_THROWS_AS(eadreg::Model::load(dir.file("absent.eadw")), eadreg::io_error);
  }
}

// ---- concurrency and determinism ---------------------------------------------

namespace {
/// Four different pairs of one urban sequence (frames 0-4, 4-8, 8-12, 12-16).
const std::vector<eadreg::sim::ScanPair>& concurrency_pairs() {
  static const std::vector<eadreg::sim::ScanPair> pairs = [] {
    eadreg::sim::SimConfig config;
    config.seed = 2;
    config.style = eadreg::sim::SceneStyle::urban_canyon;
    eadreg::sim::Simulator sim(config);
    std::vector<eadreg::sim::SimulatedScan> scans;
    for (int frame = 0; frame <= 16; frame += 4) scans.push_back(sim.scan(frame));
    std::vector<eadreg::sim::ScanPair> out;
    for (std::size_t i = 0; i + 1 < scans.size(); ++i) {
      eadreg::sim::ScanPair p;
      p.source = scans[i];
      p.target = scans[i + 1];
      p.source_frame = static_cast<int>(4 * i);
      p.target_frame = static_cast<int>(4 * i + 4);
      p.T_target_source = sim.T_target_source(p.source_frame, p.target_frame);
      out.push_back(std::move(p));
    }
    return out;
  }();
  return pairs;
}

/// The default pipeline on 4096 dense points, so that the ThreadSanitizer run stays short.
eadreg::Pipeline<> light_pipeline(std::uint64_t seed = 0, int threads = 1) {
  eadreg::PipelineOptions options = eadreg::presets::kitti();
  options.seed = seed;
  options.threads = threads;
  eadreg::Pipeline<> pipeline(fixture_model(), options);
  pipeline.sampler.point_count = 4096;
  return pipeline;
}

/// Runs job(i) for i in [0, n) on n threads; rethrows the first exception.
template <class Job>
void run_on_threads(std::size_t n, const Job& job) {
  std::vector<std::exception_ptr> errors(n);
  std::vector<std::thread> threads;
  for (std::size_t i = 0; i < n; ++i) {
    threads.emplace_back([&, i] {
      try {
        job(i);
      } catch (...) {
        errors[i] = std::current_exception();
      }
    });
  }
  for (std::thread& t : threads) t.join();
  for (const std::exception_ptr& e : errors) {
    if (e) std::rethrow_exception(e);
  }
}
}  // namespace

TEST_CASE("concurrency: threads registering different pairs with one shared model match serial runs", "[concurrency]") {
  const auto& pairs = concurrency_pairs();
  const eadreg::Pipeline<> shared = light_pipeline();
  std::vector<RegistrationResult> serial;
  for (const auto& p : pairs) serial.push_back(shared.register_pair(p.source.xyz, p.target.xyz));
  // The fixture converges on these pairs, so equal results are meaningful.
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    INFO("pair " << i << ": " << eadreg::to_string(serial[i].status) << " " << serial[i].message);
    CHECK(serial[i].ok());
    CHECK(rte(serial[i].T_target_source, pairs[i].T_target_source) < 0.2);
  }

  SECTION("one shared const pipeline") {
    std::vector<RegistrationResult> threaded(pairs.size());
    run_on_threads(pairs.size(), [&](std::size_t i) { threaded[i] = shared.register_pair(pairs[i].source.xyz, pairs[i].target.xyz); });
    for (std::size_t i = 0; i < pairs.size(); ++i) {
      INFO("pair " << i);
      require_bit_identical(threaded[i], serial[i]);
    }
  }
  SECTION("a pipeline per thread, one shared model") {
    std::vector<RegistrationResult> threaded(pairs.size());
    std::vector<const eadreg::Model*> models(pairs.size());
    run_on_threads(pairs.size(), [&](std::size_t i) {  // no Catch2 assertions off the main thread
      const eadreg::Pipeline<> own = light_pipeline();
      models[i] = &own.model();
      threaded[i] = own.register_pair(pairs[i].source.xyz, pairs[i].target.xyz);
    });
    for (std::size_t i = 0; i < pairs.size(); ++i) {
      INFO("pair " << i);
      REQUIRE(models[i] == &shared.model());
      require_bit_identical(threaded[i], serial[i]);
    }
  }
}

TEST_CASE("determinism: the same input, seed and thread count give a bit-identical result", "[concurrency]") {
  const auto& pair = concurrency_pairs().front();
  SECTION("seed 5, one thread, twice") {
    const eadreg::Pipeline<> pipeline = light_pipeline(5, 1);
    const RegistrationResult a = pipeline.register_pair(pair.source.xyz, pair.target.xyz);
    const RegistrationResult b = pipeline.register_pair(pair.source.xyz, pair.target.xyz);
    CHECK(a.ok());
    require_bit_identical(a, b);
  }
  SECTION("seed 5, two threads, from two model instances loaded from the same bytes") {
    const std::vector<unsigned char> bytes = eadreg_test::fixture_weights().serialize();
    const auto load = [&] { return eadreg::Model::from_weights(eadreg::WeightsFile::parse(bytes.data(), bytes.size(), "fixture")); };
    eadreg::PipelineOptions options = eadreg::presets::kitti();
    options.seed = 5;
    options.threads = 2;
    eadreg::Pipeline<> first(load(), options), second(load(), options);
    first.sampler.point_count = second.sampler.point_count = 4096;
    const RegistrationResult a = first.register_pair(pair.source.xyz, pair.target.xyz);
    const RegistrationResult b = second.register_pair(pair.source.xyz, pair.target.xyz);
    CHECK(a.ok());
    require_bit_identical(a, b);
  }
  SECTION("the seed is an input: another seed draws other subsets") {
    const RegistrationResult a = light_pipeline(5).register_pair(pair.source.xyz, pair.target.xyz);
    const RegistrationResult b = light_pipeline(6).register_pair(pair.source.xyz, pair.target.xyz);
    CHECK(a.ok());
    CHECK(b.ok());
    CHECK(a.T_target_source != b.T_target_source);
    CHECK(rte(a.T_target_source, b.T_target_source) < 0.2);
  }
}

// --- the scene scale (PipelineOptions::input.scale, docs/indoor.md) ---------
// Clouds are divided by s before the stages and the answer is scaled back,
// so that a room-sized or scaled-down scene meets the outdoor settings at
// their size.

namespace {

Transform scaled_translation(Transform T, double factor) {
  T.topRightCorner<3, 1>() *= factor;
  return T;
}

std::shared_ptr<const eadreg::Model> shipped_model() {
  static const std::shared_ptr<const eadreg::Model> model =
      eadreg::Model::load(std::string(EADREG_SOURCE_DIR) + "/models/eadreg.eadw");
  return model;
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
  const auto& pair = suburban_pair();
  CHECK(eadreg::principal_stds(pair.source.xyz)(2) > o.reference_std_m);
}

TEST_CASE("scale: at a fixed scale s a cloud times s gives the answer times s, to the bit", "[scale]") {
  // Halving and doubling are exact in float, so the stages see the same
  // clouds: the rotation is the same and the translation half, bit for bit.
  const auto& pair = suburban_pair();
  const Points3f source_half = pair.source.xyz * 0.5f, target_half = pair.target.xyz * 0.5f;
  const RegistrationResult full = eadreg::ModelPipeline(shipped_model(), fixed_scale(1.0)).register_pair(pair.source.xyz, pair.target.xyz);
  const RegistrationResult half = eadreg::ModelPipeline(shipped_model(), fixed_scale(0.5)).register_pair(source_half, target_half);
  REQUIRE(full.ok());
  REQUIRE(half.ok());
  CHECK(full.scale == 1.0);
  CHECK(half.scale == 0.5);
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
  const auto& pair = suburban_pair();
  const Points3f source = pair.source.xyz * 0.1f, target = pair.target.xyz * 0.1f;
  const Transform truth = scaled_translation(pair.T_target_source, 0.1);
  eadreg::AlignOptions options;
  options.model = shipped_model();
  const RegistrationResult r = eadreg::align(source, target, options);
  INFO(eadreg::to_string(r.status) << ": " << r.message);
  CHECK(r.status == Status::ok);
  CHECK(r.scale < 0.2);
  CHECK(rte(r.T_target_source, truth) < 0.01);
  CHECK(rre(r.T_target_source, truth) < 0.2);

  options.pipeline = fixed_scale(1.0);
  const RegistrationResult refused = eadreg::align(source, target, options);
  CHECK(refused.status == Status::degenerate);
  CHECK_THAT(refused.message, Catch::Contains("the source spans too small a scene") && Catch::Contains("min_scene_std_m"));
  CHECK(refused.stage_times.empty());  // refused before any stage
  CHECK_THAT(eadreg::align(pair.source.xyz, target, options).message, Catch::StartsWith("the target spans"));
  options.pipeline.input.min_scene_std_m = -1.0;
  CHECK_THROWS_WITH(eadreg::align(source, target, options), Catch::Contains("input.min_scene_std_m must be a number in [0, 1000], found -1"));
}

TEST_CASE("scale: frames of one sequence share a scale; bad scales throw", "[scale]") {
  const auto& pair = suburban_pair();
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
  // frame's scale for the frames after it. A corridor may leave one step
  // ambiguous (an honest refusal); none may be ok and wrong.
  eadreg::sim::Simulator sim(eadreg_test::indoor_handheld(8005, eadreg::sim::SensorKind::hdl64e));
  const eadreg::ModelPipeline pipeline(shipped_model());
  const eadreg::ModelPipeline outdoor_only(shipped_model(), fixed_scale(1.0));
  eadreg::Odometry<eadreg::ModelPipeline> odometry(pipeline);
  double first_scale = 0.0;
  int ok_steps = 0;
  for (std::size_t k = 0; k <= 20; k += 5) {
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
    CHECK(step.result.scale == first_scale);
    if (!step.result.ok()) continue;
    ++ok_steps;
    const Transform truth = sim.T_world_sensor(0).inverse() * sim.T_world_sensor(k);
    CHECK(rte(step.T_world_sensor, truth) < 0.05);
    CHECK(rre(step.T_world_sensor, truth) < 0.5);
  }
  CHECK(ok_steps >= 3);
  const eadreg::sim::SimulatedScan a = sim.scan(20), b = sim.scan(25);
  const Transform truth = sim.T_world_sensor(25).inverse() * sim.T_world_sensor(20);
  const RegistrationResult r = pipeline.register_pair(a.xyz, b.xyz);
  INFO(eadreg::to_string(r.status) << ": " << r.message);
  CHECK(r.ok());
  CHECK(rte(r.T_target_source, truth) < 0.05);
  CHECK(rre(r.T_target_source, truth) < 0.5);
  CHECK(outdoor_only.register_pair(a.xyz, b.xyz).status == Status::degenerate);
}

TEST_CASE("robustness: a refinement still moving when its iterations run out goes on (indoor HDL-64E)", "[robustness][indoor]") {
  // Held-out seed 8601, frames 4 -> 14 (docs/result.md): from the fine answer
  // (0.29 m, 7.4 deg off) tilt and height slide together down a slow valley;
  // 20 iterations stopped 0.39 m off, still moving, and that answer passed
  // every final check. The refinement goes on while it has not converged.
  eadreg::sim::Simulator sim(eadreg_test::indoor_handheld(8601, eadreg::sim::SensorKind::hdl64e));
  const eadreg::sim::SimulatedScan source = sim.scan(4), target = sim.scan(14);
  const Transform truth = sim.T_world_sensor(14).inverse() * sim.T_world_sensor(4);

  const RegistrationResult r = eadreg::ModelPipeline(shipped_model()).register_pair(source.xyz, target.xyz);
  INFO(eadreg::to_string(r.status) << ": " << r.message << "; RTE " << rte(r.T_target_source, truth) << " m after "
                                   << r.dense_iterations << " iterations");
  CHECK(r.ok());
  CHECK(r.dense_converged);
  CHECK(r.dense_iterations > eadreg::PointToPlaneIcpOptions{}.max_iterations);
  CHECK(rte(r.T_target_source, truth) < 0.05);
  CHECK(rre(r.T_target_source, truth) < 0.5);

  eadreg::PipelineOptions one_round = eadreg::presets::kitti();
  one_round.dense.unconverged_rounds = 0;
  const RegistrationResult stopped = eadreg::ModelPipeline(shipped_model(), one_round).register_pair(source.xyz, target.xyz);
  CHECK_FALSE(stopped.dense_converged);
  CHECK(rte(stopped.T_target_source, truth) > 0.3);
}

namespace {

/// The cloud mirrored about the horizontal plane z = height: z -> 2 height - z.
Points3f mirrored_about(Points3f cloud, float height) {
  cloud.row(2) = (2.0f * height - cloud.row(2).array()).matrix();
  return cloud;
}

}  // namespace

TEST_CASE("robustness: a scan mirrored about a horizontal plane is never ok", "[robustness][mirror]") {
  // z -> -z (about the sensor) and z -> -z - 3.46 (about the ground, so that
  // the ground lines up) of a simulated HDL-64E scan, against itself and
  // against the scan 5 frames on, with every preset. The walls and facades
  // stay vertical and in place, so without the mirror check the default
  // preset reports such pairs `ok` near the identity.
  const auto& pair = suburban_pair();
  const float ground = -1.73f;  // the simulated HDL-64E's mount height below the sensor
  for (const float plane : {0.0f, ground}) {
    const Points3f source = mirrored_about(pair.source.xyz, plane);
    for (const Points3f* target : {&pair.source.xyz, &pair.target.xyz}) {
      for (const auto& [preset, pipeline_options] : {std::pair{"kitti", eadreg::presets::kitti()},
                                                     std::pair{"odometry", eadreg::presets::odometry()},
                                                     std::pair{"paper", eadreg::presets::paper()}}) {
        eadreg::AlignOptions options{shipped_model(), pipeline_options};
        const RegistrationResult r = eadreg::align(source, *target, options);
        INFO("mirrored about z = " << plane << ", target " << (target == &pair.source.xyz ? "itself" : "5 frames on")
                                   << ", preset " << preset << ": " << eadreg::to_string(r.status) << ": " << r.message);
        CHECK(r.status != Status::ok);
        if (std::string_view(preset) == "paper") continue;
        options.pipeline.dense.check.mirror.enabled = false;
        const RegistrationResult unchecked = eadreg::align(source, *target, options);
        INFO("without the mirror check: " << eadreg::to_string(unchecked.status) << ": " << unchecked.message);
        if (r.status == Status::low_confidence && r.message.find("mirrored") != std::string::npos) {
          CHECK(r.mirror_gain > options.pipeline.dense.check.mirror.max_mirror_gain);
          CHECK(unchecked.status == Status::ok);  // the mirror check is what caught it
        }
      }
    }
  }
  // The pair itself, unmirrored, stays ok with the shipped model.
  eadreg::AlignOptions options;
  options.model = shipped_model();
  const RegistrationResult right = eadreg::align(pair.source.xyz, pair.target.xyz, options);
  INFO(eadreg::to_string(right.status) << ": " << right.message << "; mirror gain " << right.mirror_gain);
  CHECK(right.status == Status::ok);
  CHECK(right.mirror_gain < 0.0);
  for (const double bad : {-0.1, 1.0, std::numeric_limits<double>::quiet_NaN()}) {
    options.pipeline.dense.check.mirror.max_mirror_gain = bad;
    CHECK_THROWS_AS(eadreg::align(pair.source.xyz, pair.target.xyz, options), eadreg::invalid_argument);
  }
}
