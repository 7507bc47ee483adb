// Tests of the LiDAR scan simulator (include/eadreg/sim).
#include <catch2/catch.hpp>

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "eadreg/io/kitti_dataset.hpp"
#include "eadreg/search/kdtree.hpp"
#include "eadreg/sim/kitti_writer.hpp"
#include "eadreg/sim/simulator.hpp"
#include "indoor_walk.hpp"

namespace sim = eadreg::sim;
using eadreg_test::indoor_handheld;

namespace {

double median(std::vector<double> v) {
  REQUIRE(!v.empty());
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

// Columns of `scan` whose label passes `keep` and whose range is below max_range.
template <typename Keep>
eadreg::Points3f select(const sim::SimulatedScan& scan, Keep keep, double max_range = 1e9) {
  std::vector<Eigen::Index> cols;
  for (Eigen::Index i = 0; i < scan.xyz.cols(); ++i) {
    if (keep(scan.label[static_cast<std::size_t>(i)]) && scan.xyz.col(i).norm() < max_range) cols.push_back(i);
  }
  eadreg::Points3f out(3, static_cast<Eigen::Index>(cols.size()));
  for (std::size_t k = 0; k < cols.size(); ++k) out.col(static_cast<Eigen::Index>(k)) = scan.xyz.col(cols[k]);
  return out;
}

// Median distance from each (subsampled) query point to its nearest neighbour in the tree.
double median_nn(const eadreg::KdTree3f& tree, const eadreg::Points3f& queries) {
  std::vector<double> d;
  const Eigen::Index step = std::max<Eigen::Index>(1, queries.cols() / 4000);
  for (Eigen::Index i = 0; i < queries.cols(); i += step) {
    d.push_back(std::sqrt(static_cast<double>(tree.nearest(queries.col(i)).second)));
  }
  return median(d);
}

// Median distance from each (subsampled) query point to the plane fitted to
// its 8 nearest neighbours in the tree: the residual of a point on a surface.
double median_point_to_plane(const eadreg::KdTree3f& tree, const eadreg::Points3f& queries) {
  std::vector<double> d;
  const Eigen::Index step = std::max<Eigen::Index>(1, queries.cols() / 3000);
  std::uint32_t idx[8];
  float sq[8];
  for (Eigen::Index i = 0; i < queries.cols(); i += step) {
    const Eigen::Vector3f q = queries.col(i);
    const std::size_t n = tree.knn(q, 8, idx, sq);
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (std::size_t k = 0; k < n; ++k) mean += tree.points().col(idx[k]).cast<double>();
    mean /= static_cast<double>(n);
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (std::size_t k = 0; k < n; ++k) {
      const Eigen::Vector3d e = tree.points().col(idx[k]).cast<double>() - mean;
      cov += e * e.transpose();
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
    d.push_back(std::abs(eig.eigenvectors().col(0).dot(q.cast<double>() - mean)));
  }
  return median(d);
}

bool is_static(sim::PointLabel l) { return !sim::is_moving(l); }
// Static structure with well-defined surfaces (foliage is stochastic; the
// flat ground matches itself under any shift along it).
bool is_structure(sim::PointLabel l) {
  return !sim::is_moving(l) && !sim::is_ground(l) && l != sim::PointLabel::vegetation;
}

}  // namespace

TEST_CASE("sim: sensor models have the documented rings and elevation ranges", "[sim]") {
  struct Expect {
    sim::SensorKind kind;
    int rings;
    double top, bottom;
  };
  const Expect expected[] = {{sim::SensorKind::hdl64e, 64, 2.0, -24.8},
                             {sim::SensorKind::vlp32c, 32, 15.0, -25.0},
                             {sim::SensorKind::vlp16, 16, 15.0, -15.0},
                             {sim::SensorKind::os1_128, 128, 22.5, -22.5}};
  for (const Expect& e : expected) {
    const sim::SensorModel s = sim::sensor_model(e.kind);
    INFO(s.name);
    CHECK(s.rings() == e.rings);
    CHECK(s.max_elevation_deg() == Approx(e.top).margin(1e-9));
    CHECK(s.min_elevation_deg() == Approx(e.bottom).margin(1e-9));
    CHECK(sim::parse_sensor(s.name) == e.kind);
    CHECK_NOTHROW(sim::validate_sensor(s));
  }
}

TEST_CASE("sim: every ring of every sensor returns points at its beam elevation", "[sim]") {
  for (sim::SensorKind kind : {sim::SensorKind::hdl64e, sim::SensorKind::vlp32c, sim::SensorKind::vlp16,
                               sim::SensorKind::os1_128}) {
    sim::SimConfig cfg;
    cfg.seed = 11;
    cfg.style = sim::SceneStyle::urban_canyon;  // buildings on both sides: upward beams return too
    cfg.sensor = kind;
    sim::Simulator simulator(cfg);
    const sim::SimulatedScan scan = simulator.scan(3);
    const sim::SensorModel& s = simulator.sensor();
    INFO(s.name);
    REQUIRE(scan.size() > static_cast<std::size_t>(s.rings() * s.azimuth_steps / 3));
    REQUIRE(scan.ring.size() == scan.size());
    REQUIRE(scan.label.size() == scan.size());
    REQUIRE(static_cast<std::size_t>(scan.intensity.size()) == scan.size());
    std::vector<int> per_ring(static_cast<std::size_t>(s.rings()), 0);
    double worst_elevation_error = 0.0;
    for (std::size_t i = 0; i < scan.size(); ++i) {
      REQUIRE(scan.ring[i] < s.rings());
      const Eigen::Vector3f p = scan.xyz.col(static_cast<Eigen::Index>(i));
      const double range = (p.cast<double>() - Eigen::Vector3d(0, 0, s.ring_height(scan.ring[i]))).norm();
      REQUIRE(range >= s.min_range - 1e-3);
      REQUIRE(range <= s.max_range + 1e-3);
      REQUIRE(scan.intensity(static_cast<Eigen::Index>(i)) >= 0.0f);
      REQUIRE(scan.intensity(static_cast<Eigen::Index>(i)) <= 1.0f);
      const int ring = scan.ring[i];
      if (i > 0) REQUIRE(ring >= scan.ring[i - 1]);  // ring-major order
      ++per_ring[static_cast<std::size_t>(ring)];
      // Elevation seen from the ring's laser, which may sit above the origin.
      const Eigen::Vector3d from_laser = p.cast<double>() - Eigen::Vector3d(0, 0, s.ring_height(ring));
      const double elevation = std::asin(from_laser.z() / from_laser.norm()) * 180.0 / 3.14159265358979323846;
      worst_elevation_error = std::max(worst_elevation_error, std::abs(elevation - s.elevation_deg[static_cast<std::size_t>(ring)]));
    }
    CHECK(worst_elevation_error < 0.01);
    for (int r = 0; r < s.rings(); ++r) {
      INFO("ring " << r);
      CHECK(per_ring[static_cast<std::size_t>(r)] > s.azimuth_steps / 10);
    }
  }
}

TEST_CASE("sim: the same seed gives identical scans, in any order of frames", "[sim]") {
  sim::SimConfig cfg;
  cfg.seed = 5;
  cfg.style = sim::SceneStyle::suburban;
  cfg.sensor = sim::SensorKind::vlp32c;
  sim::Simulator a(cfg), b(cfg);
  (void)b.scan(300);  // fills b's tile cache far away first
  const sim::SimulatedScan sa = a.scan(20), sb = b.scan(20);
  REQUIRE(sa.size() == sb.size());
  CHECK((sa.xyz.array() == sb.xyz.array()).all());
  CHECK((sa.intensity.array() == sb.intensity.array()).all());
  CHECK(sa.label == sb.label);
  CHECK(sa.ring == sb.ring);
  CHECK(sa.T_world_sensor == sb.T_world_sensor);

  cfg.seed = 6;
  sim::Simulator c(cfg);
  const sim::SimulatedScan sc = c.scan(20);
  CHECK((sc.size() != sa.size() || !(sc.xyz.array() == sa.xyz.array()).all()));
}

TEST_CASE("sim: static points of the source land on the target's surfaces under the ground truth", "[sim]") {
  for (sim::SceneStyle style : {sim::SceneStyle::suburban, sim::SceneStyle::urban_canyon}) {
    sim::SimConfig cfg;
    cfg.seed = 3;
    cfg.style = style;
    const sim::ScanPair pair = sim::make_pair(cfg, 0, 10);
    INFO(sim::style_name(style));
    // KITTI-like motion over 1 s: metres of translation, a few degrees of yaw.
    const double travel = pair.T_target_source.topRightCorner<3, 1>().norm();
    CHECK(travel > 3.0);
    CHECK(travel < 16.0);
    const double yaw = std::abs(std::atan2(pair.T_target_source(1, 0), pair.T_target_source(0, 0))) * 180.0 / 3.14159;
    CHECK(yaw < 10.0);

    const eadreg::KdTree3f target_static(select(pair.target, is_static));
    const eadreg::Points3f source_structure = select(pair.source, is_structure, 30.0);
    REQUIRE(source_structure.cols() > 1000);
    const double before = median_point_to_plane(target_static, source_structure);
    const double after =
        median_point_to_plane(target_static, eadreg::transform_points(pair.T_target_source, source_structure));
    eadreg::Transform off = pair.T_target_source;
    off(1, 3) += 0.2;  // 20 cm sideways must be clearly worse
    const double shifted = median_point_to_plane(target_static, eadreg::transform_points(off, source_structure));
    CAPTURE(before, after, shifted);
    // Within the 2 cm range noise of both scans.
    CHECK(after < 0.035);
    CHECK(shifted > 2.0 * after);
    CHECK(before > 5.0 * after);
    // The ground too (all static points, point-to-plane).
    const double ground_after = median_point_to_plane(
        target_static, eadreg::transform_points(pair.T_target_source, select(pair.source, is_static, 30.0)));
    CAPTURE(ground_after);
    CHECK(ground_after < 0.035);
  }
}

TEST_CASE("sim: moving objects are flagged and do not follow the ground truth", "[sim]") {
  sim::SimConfig cfg;
  cfg.seed = 3;
  cfg.style = sim::SceneStyle::urban_canyon;
  const sim::ScanPair pair = sim::make_pair(cfg, 0, 10);
  const eadreg::Points3f moving_source = select(pair.source, [](sim::PointLabel l) { return sim::is_moving(l); });
  REQUIRE(moving_source.cols() > 200);
  const eadreg::KdTree3f target_all(pair.target.xyz);
  const double static_after =
      median_nn(target_all, eadreg::transform_points(pair.T_target_source, select(pair.source, is_static, 30.0)));
  const double moving_after = median_nn(target_all, eadreg::transform_points(pair.T_target_source, moving_source));
  CAPTURE(static_after, moving_after);
  CHECK(moving_after > 0.3);
  CHECK(moving_after > 5.0 * static_after);
}

TEST_CASE("sim: motion distortion moves all but the first column of the sweep", "[sim]") {
  sim::SimConfig cfg;
  cfg.seed = 8;
  cfg.sensor = sim::SensorKind::vlp16;
  cfg.min_speed = 10.0;
  cfg.max_speed = 12.0;
  sim::Simulator plain(cfg);
  cfg.motion_distortion = true;
  sim::Simulator distorted(cfg);
  const sim::SimulatedScan a = plain.scan(4), b = distorted.scan(4);
  const auto azimuth_step = [](const Eigen::Vector3f& p, int steps) {
    double az = std::atan2(static_cast<double>(p.y()), static_cast<double>(p.x()));
    if (az < 0) az += 2.0 * 3.14159265358979323846;
    return static_cast<int>(az / (2.0 * 3.14159265358979323846) * steps);
  };
  const int steps = plain.sensor().azimuth_steps;
  // Points fired in column 0 (at the reference time) are the same in both.
  std::vector<Eigen::Vector3f> first_a, first_b;
  for (Eigen::Index i = 0; i < a.xyz.cols(); ++i) {
    if (azimuth_step(a.xyz.col(i), steps) == 0) first_a.push_back(a.xyz.col(i));
  }
  for (Eigen::Index i = 0; i < b.xyz.cols(); ++i) {
    if (azimuth_step(b.xyz.col(i), steps) == 0) first_b.push_back(b.xyz.col(i));
  }
  REQUIRE(first_a.size() >= 4);
  REQUIRE(first_a.size() == first_b.size());
  for (std::size_t i = 0; i < first_a.size(); ++i) CHECK((first_a[i] - first_b[i]).norm() < 1e-5f);
  // Over the whole sweep the vehicle drives about a metre: the clouds differ.
  const eadreg::KdTree3f tree(a.xyz);
  CHECK(median_nn(tree, b.xyz) > 0.02);
}

TEST_CASE("sim: every style makes plausible HDL-64E scans", "[sim]") {
  for (sim::SceneStyle style : {sim::SceneStyle::urban_canyon, sim::SceneStyle::suburban, sim::SceneStyle::rural_road,
                                sim::SceneStyle::parking_lot}) {
    sim::SimConfig cfg;
    cfg.seed = 21;
    cfg.style = style;
    sim::Simulator simulator(cfg);
    const sim::SimulatedScan scan = simulator.scan(0);
    INFO(sim::style_name(style) << ": " << scan.size() << " points");
    CHECK(scan.size() > 60000);
    CHECK(scan.size() < 133312);  // 64 x 2083 rays
    std::size_t ground = 0;
    for (sim::PointLabel l : scan.label) ground += sim::is_ground(l) ? 1 : 0;
    CHECK(ground > scan.size() / 4);
    CHECK(sim::parse_style(sim::style_name(style)) == style);
  }
}

TEST_CASE("sim: scene memory stays bounded along a long drive", "[sim]") {
  sim::SimConfig cfg;
  cfg.seed = 2;
  cfg.sensor = sim::SensorKind::vlp16;
  cfg.min_speed = cfg.max_speed = 15.0;
  sim::Simulator simulator(cfg);
  for (int frame = 0; frame < 3000; frame += 300) {
    (void)simulator.scan(frame);
    CHECK(simulator.scene().cached_tiles() <= sim::Scene::kMaxCachedTiles);
  }
}

TEST_CASE("sim: bad arguments throw eadreg::invalid_argument", "[sim]") {
  CHECK_THROWS_AS(sim::parse_style("downtown"), eadreg::invalid_argument);
  CHECK_THROWS_AS(sim::parse_sensor("hdl32"), eadreg::invalid_argument);
  sim::SimConfig cfg;
  cfg.min_speed = 8.0;
  cfg.max_speed = 4.0;
  CHECK_THROWS_AS(sim::Simulator(cfg), eadreg::invalid_argument);
  cfg.min_speed = -1.0;
  cfg.max_speed = 4.0;
  CHECK_THROWS_AS(sim::validate_config(cfg), eadreg::invalid_argument);
  cfg.min_speed = 5.0;
  cfg.max_speed = 16.0;
  CHECK_THROWS_AS(sim::make_pair(cfg, 0, 10), eadreg::invalid_argument);
  cfg.max_speed = 10.0;
  cfg.lead_vehicle_probability = 1.5;
  CHECK_THROWS_AS(sim::validate_config(cfg), eadreg::invalid_argument);
  cfg.lead_vehicle_probability = 0.5;
  CHECK_THROWS_AS(sim::make_pair(cfg, 0, 0), eadreg::invalid_argument);
  CHECK_THROWS_AS(sim::make_pair(cfg, -1, 10), eadreg::invalid_argument);
  CHECK_THROWS_AS(sim::make_pair(cfg, 5, -6), eadreg::invalid_argument);
  sim::Simulator simulator(cfg);
  CHECK_THROWS_AS(simulator.scan(-3), eadreg::invalid_argument);
  sim::SensorModel broken = sim::vlp16();
  broken.elevation_deg.clear();
  CHECK_THROWS_AS(sim::Scanner(broken), eadreg::invalid_argument);
  broken = sim::vlp16();
  std::reverse(broken.elevation_deg.begin(), broken.elevation_deg.end());
  CHECK_THROWS_AS(sim::validate_sensor(broken), eadreg::invalid_argument);
  broken = sim::vlp16();
  broken.max_range = broken.min_range;
  CHECK_THROWS_AS(sim::validate_sensor(broken), eadreg::invalid_argument);
  sim::SequenceOptions options;
  options.sequence = "0a";
  CHECK_THROWS_AS(sim::write_sequence(cfg, "unused", options), eadreg::invalid_argument);
  options.sequence = "00";
  options.frames = 0;
  CHECK_THROWS_AS(sim::write_sequence(cfg, "unused", options), eadreg::invalid_argument);
  options.frames = 3;
  options.gaps = {0};
  CHECK_THROWS_AS(sim::write_sequence(cfg, "unused", options), eadreg::invalid_argument);
}

TEST_CASE("sim: a written sequence reads back through the KITTI reader with the same ground truth", "[sim]") {
  namespace fs = std::filesystem;
  const fs::path root = fs::temp_directory_path() /
                        ("eadreg_sim_test_" + std::to_string(std::chrono::steady_clock::now().time_since_epoch().count()));
  sim::SimConfig cfg;
  cfg.seed = 4;
  cfg.style = sim::SceneStyle::rural_road;
  cfg.sensor = sim::SensorKind::vlp16;
  sim::SequenceOptions options;
  options.sequence = "07";
  options.frames = 13;
  options.gaps = {10, 2};
  options.labels = true;
  const std::size_t written = sim::write_sequence(cfg, root.string(), options);
  CHECK(written == 3 + 11);

  const eadreg::io::KittiSequence seq(root.string(), "07");
  REQUIRE(seq.num_poses() == 13);
  sim::Simulator simulator(cfg);
  const eadreg::Transform expected = simulator.T_target_source(1, 11);
  CHECK((seq.T_target_source(1, 11) - expected).cwiseAbs().maxCoeff() < 1e-9);
  const std::vector<eadreg::io::FramePair> listed = eadreg::io::read_pair_list(seq.pair_list_path());
  REQUIRE(listed.size() == written);
  for (const eadreg::io::FramePair& p : listed) {
    const eadreg::Transform truth = simulator.T_target_source(static_cast<int>(p.source), static_cast<int>(p.target));
    CHECK((p.T_target_source - truth).cwiseAbs().maxCoeff() < 1e-12);
  }
  const sim::SimulatedScan scan = simulator.scan(12);
  const eadreg::io::Scan read = seq.read_scan(12);
  REQUIRE(read.xyz.cols() == scan.xyz.cols());
  CHECK((read.xyz.array() == scan.xyz.array()).all());
  CHECK((read.intensity.array() == scan.intensity.array()).all());
  CHECK(fs::file_size(root / "sequences" / "07" / "labels" / "000012.label") == 4 * scan.size());
  fs::remove_all(root);
}

// --- indoor scenes and the handheld trajectory ---------------------------------

namespace {

// True when the point lies inside the primitive (at its reference time).
bool inside(const sim::Primitive& p, const Eigen::Vector3d& q) {
  if (q.z() < p.z0 || q.z() > p.z1) return false;
  const double dx = q.x() - p.cx, dy = q.y() - p.cy;
  if (p.shape == sim::Shape::cylinder) return dx * dx + dy * dy <= p.hx * p.hx;
  const double lx = p.cos_yaw * dx + p.sin_yaw * dy, ly = -p.sin_yaw * dx + p.cos_yaw * dy;
  if (p.shape == sim::Shape::box) return std::abs(lx) <= p.hx && std::abs(ly) <= p.hy;
  const double hz = 0.5 * (p.z1 - p.z0), lz = q.z() - 0.5 * (p.z0 + p.z1);
  return lx * lx / (p.hx * p.hx) + ly * ly / (p.hy * p.hy) + lz * lz / (hz * hz) <= 1.0;
}

}  // namespace

TEST_CASE("sim: indoor scenes give room-sized scans with floor, walls and ceiling for every sensor", "[sim][indoor]") {
  for (sim::SensorKind kind : {sim::SensorKind::hdl64e, sim::SensorKind::vlp32c, sim::SensorKind::vlp16,
                               sim::SensorKind::os1_128}) {
    sim::Simulator simulator(indoor_handheld(31, kind));
    const sim::SimulatedScan scan = simulator.scan(0);
    const sim::SensorModel& s = simulator.sensor();
    INFO(s.name << ": " << scan.size() << " points");
    // Walls all round: most rays return (the rest leave through doorways or drop out).
    CHECK(scan.size() > static_cast<std::size_t>(0.6 * s.rings() * s.azimuth_steps));
    std::size_t floor = 0, ceiling = 0, wall = 0, near = 0, outdoor = 0;
    for (std::size_t i = 0; i < scan.size(); ++i) {
      const sim::PointLabel l = scan.label[i];
      floor += l == sim::PointLabel::floor ? 1 : 0;
      ceiling += l == sim::PointLabel::ceiling ? 1 : 0;
      wall += l == sim::PointLabel::wall ? 1 : 0;
      near += scan.xyz.col(static_cast<Eigen::Index>(i)).norm() < 20.0f ? 1 : 0;
      outdoor += l == sim::PointLabel::road || l == sim::PointLabel::vegetation || sim::is_moving(l) ? 1 : 0;
    }
    CHECK(outdoor == 0);
    CHECK(floor > scan.size() / 50);
    CHECK(wall > scan.size() / 3);
    CHECK(near > scan.size() * 8 / 10);  // room-sized: a few far returns through aligned doorways
    // Upward beams meet the ceiling where the walls are far enough (near
    // walls stop a 15-degree beam before it climbs the 1.2-1.9 m above the sensor).
    if (s.max_elevation_deg() > 10.0) CHECK(ceiling > 0);
  }
  CHECK(sim::parse_style("indoor") == sim::SceneStyle::indoor);
  CHECK(sim::style_name(sim::SceneStyle::indoor) == "indoor");
}

TEST_CASE("sim: the handheld trajectory walks with pauses, turns about all axes and stays in free space", "[sim][indoor]") {
  for (std::uint64_t seed : {41u, 42u}) {
    sim::SimConfig cfg = indoor_handheld(seed, sim::SensorKind::vlp16);
    sim::Simulator simulator(cfg);
    const sim::Trajectory& traj = simulator.trajectory();
    REQUIRE(traj.kind() == sim::TrajectoryKind::handheld);
    double max_step = 0.0, yaw_lo = 1e9, yaw_hi = -1e9, pitch_lo = 1e9, pitch_hi = -1e9, roll_lo = 1e9, roll_hi = -1e9;
    int paused = 0, walking = 0, collisions = 0;
    std::vector<sim::Primitive> prims;
    Eigen::Vector3d last = simulator.T_world_sensor(0).topRightCorner<3, 1>();
    for (int f = 1; f <= 1200; ++f) {  // two minutes
      const eadreg::Transform T = simulator.T_world_sensor(f);
      const Eigen::Vector3d p = T.topRightCorner<3, 1>();
      const double step = (p - last).head<2>().norm();
      last = p;
      max_step = std::max(max_step, step);
      paused += step < 0.005 ? 1 : 0;
      walking += step > 0.07 ? 1 : 0;
      const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
      const double yaw = std::atan2(R(1, 0), R(0, 0)), pitch = -std::asin(R(2, 0)), roll = std::atan2(R(2, 1), R(2, 2));
      yaw_lo = std::min(yaw_lo, yaw), yaw_hi = std::max(yaw_hi, yaw);
      pitch_lo = std::min(pitch_lo, pitch), pitch_hi = std::max(pitch_hi, pitch);
      roll_lo = std::min(roll_lo, roll), roll_hi = std::max(roll_hi, roll);
      CHECK(std::abs(p.y()) < 0.35);          // the walking line, through every doorway
      CHECK((p.z() > 1.0 && p.z() < 1.7));    // chest height above the level floor
      if (f % 5 == 0) {
        prims.clear();
        simulator.scene().static_primitives(p.x() - 1.0, p.x() + 1.0, prims);
        for (const sim::Primitive& q : prims) collisions += inside(q, p) ? 1 : 0;
      }
    }
    const double deg = 180.0 / 3.14159265358979;
    CAPTURE(seed, max_step, paused, walking, yaw_hi - yaw_lo, pitch_hi - pitch_lo, roll_hi - roll_lo);
    CHECK(collisions == 0);
    CHECK(max_step < cfg.max_walk_speed / 10.0 + 0.01);  // walking speed, 10 Hz
    CHECK(paused >= 10);                                  // at least a second of standing still
    CHECK(walking > 600);
    CHECK((yaw_hi - yaw_lo) * deg > 20.0);
    CHECK((pitch_hi - pitch_lo) * deg > 4.0);
    CHECK((roll_hi - roll_lo) * deg > 4.0);
  }
}

TEST_CASE("sim: indoor handheld pairs are exact and deterministic", "[sim][indoor]") {
  const sim::SimConfig cfg = indoor_handheld(33, sim::SensorKind::vlp32c);
  const sim::ScanPair pair = sim::make_pair(cfg, 0, 10);
  // Walking for a second: about a metre and some degrees about every axis.
  const double travel = pair.T_target_source.topRightCorner<3, 1>().norm();
  const double angle = Eigen::AngleAxisd(Eigen::Matrix3d(pair.T_target_source.topLeftCorner<3, 3>())).angle() * 180.0 / 3.14159;
  CAPTURE(travel, angle);
  CHECK(travel > 0.5);
  CHECK(travel < 1.8);
  CHECK(angle > 1.0);
  const eadreg::KdTree3f target_static(select(pair.target, is_static));
  const eadreg::Points3f source_structure = select(pair.source, is_structure, 15.0);
  REQUIRE(source_structure.cols() > 1000);
  const double before = median_point_to_plane(target_static, source_structure);
  const double after = median_point_to_plane(target_static, eadreg::transform_points(pair.T_target_source, source_structure));
  eadreg::Transform off = pair.T_target_source;
  off(1, 3) += 0.1;
  const double shifted = median_point_to_plane(target_static, eadreg::transform_points(off, source_structure));
  CAPTURE(before, after, shifted);
  CHECK(after < 0.03);
  CHECK(shifted > 2.0 * after);
  CHECK(before > 3.0 * after);

  // Same seed, other frame order: identical.
  sim::Simulator a(cfg);
  (void)a.scan(200);
  const sim::SimulatedScan again = a.scan(10);
  REQUIRE(again.size() == pair.target.size());
  CHECK((again.xyz.array() == pair.target.xyz.array()).all());
  CHECK(again.label == pair.target.label);

  // A handheld walk outdoors works too (no lead car, no ego occlusion).
  sim::SimConfig out = cfg;
  out.style = sim::SceneStyle::suburban;
  out.sensor = sim::SensorKind::vlp16;
  sim::Simulator walker(out);
  CHECK(walker.scan(0).moving_count() < walker.scan(0).size() / 5);
  CHECK(walker.T_target_source(0, 10).topRightCorner<3, 1>().norm() < 1.8);
}

TEST_CASE("sim: bad indoor and handheld arguments throw", "[sim][indoor]") {
  CHECK_THROWS_AS(sim::parse_trajectory("drone"), eadreg::invalid_argument);
  CHECK(sim::parse_trajectory("handheld") == sim::TrajectoryKind::handheld);
  CHECK(sim::trajectory_name(sim::TrajectoryKind::vehicle) == "vehicle");
  sim::SimConfig cfg = indoor_handheld(1, sim::SensorKind::vlp16);
  cfg.min_walk_speed = 2.0;
  cfg.max_walk_speed = 1.0;
  CHECK_THROWS_AS(sim::Simulator(cfg), eadreg::invalid_argument);
  cfg.min_walk_speed = 0.5;
  cfg.max_walk_speed = 4.0;
  CHECK_THROWS_AS(sim::validate_config(cfg), eadreg::invalid_argument);
  eadreg::sim::Scene scene(1, sim::SceneStyle::indoor);
  CHECK_THROWS_AS(sim::Trajectory::handheld(scene, 1, -1.0, 1.0), eadreg::invalid_argument);
}
