// Tests of the KITTI odometry layout (io/kitti_dataset.hpp): calib, poses and
// pair-list parsers, the pair-list writer, and KittiSequence on a small
// sequence the tests generate. One optional test reads the real sequence 00
// from the shared data folder and skips with a message when it is absent.
#include <catch2/catch.hpp>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "eadreg/io/kitti_correction.hpp"
#include "eadreg/io/kitti_dataset.hpp"

#include "temp_dir.hpp"

namespace {

namespace fs = std::filesystem;
using eadreg::Transform;
using eadreg::io::FramePair;

using TempDir = eadreg_test::TempDir;

template <typename E, typename F>
std::string message_of(F&& f) {
  try {
    f();
  } catch (const E& e) {
    return e.what();
  } catch (const std::exception& e) {
    FAIL("wrong exception type: " << e.what());
  }
  FAIL("no exception thrown");
  return "";
}

void write_text(const fs::path& path, const std::string& text) {
  fs::create_directories(path.parent_path());
  std::ofstream out(path, std::ios::binary);
  out << text;
}

Transform random_rigid(std::mt19937_64& rng, double max_translation) {
  std::normal_distribution<double> n(0.0, 1.0);
  std::uniform_real_distribution<double> angle(-3.0, 3.0);
  const Eigen::Vector3d axis = Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
  Transform T = Transform::Identity();
  T.topLeftCorner<3, 3>() = Eigen::AngleAxisd(angle(rng), axis).toRotationMatrix();
  T.topRightCorner<3, 1>() = max_translation * Eigen::Vector3d(n(rng), n(rng), n(rng));
  return T;
}

std::string row_major_12(const Transform& T) {
  std::ostringstream s;
  s << std::setprecision(17);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) s << (r || c ? " " : "") << T(r, c);
  return s.str();
}

/// A small KITTI root: sequence "07" with calibration, `frames` poses and scans.
struct FakeKitti {
  TempDir dir;
  Transform Tr;
  std::vector<Transform> poses;
  std::string root() const { return dir.path.string(); }

  explicit FakeKitti(int frames, unsigned seed = 7) {
    std::mt19937_64 rng(seed);
    Tr = random_rigid(rng, 0.5);
    std::string calib;
    for (int k = 0; k < 4; ++k) {
      calib += 'P';
      calib += std::to_string(k);
      calib += ": 718.856 0 607.1928 45.38 0 718.856 185.2 0 0 0 1 0\n";
    }
    calib += "Tr: " + row_major_12(Tr) + "\n";
    write_text(dir.path / "sequences/07/calib.txt", calib);
    std::string pose_text;
    for (int i = 0; i < frames; ++i) {
      poses.push_back(random_rigid(rng, 20.0));
      pose_text += row_major_12(poses.back()) + "\n";
    }
    write_text(dir.path / "poses/07.txt", pose_text);
  }
};

double rotation_error_deg(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B) {
  const double c = std::max(-1.0, std::min(1.0, ((A.transpose() * B).trace() - 1.0) / 2.0));
  return std::acos(c) * 180.0 / M_PI;
}

}  // namespace

TEST_CASE("kitti calib: Tr is read as T_camera_velodyne, other lines checked", "[io][kitti]") {
  FakeKitti kitti(3);
  const Transform Tr = eadreg::io::read_calib(kitti.root() + "/sequences/07/calib.txt");
  CHECK((Tr - kitti.Tr).cwiseAbs().maxCoeff() < 1e-15);
  CHECK(Tr.row(3) == Eigen::RowVector4d(0, 0, 0, 1));
}

TEST_CASE("kitti calib: malformed files name the file, line and field", "[io][kitti]") {
  const std::string tr = "Tr: 1 0 0 0.5 0 1 0 0 0 0 1 0\n";
  const std::string p0 = "P0: 7 0 6 0 0 7 1 0 0 0 1 0\n";
  REQUIRE(eadreg::io::parse_calib(tr.data(), tr.size(), "c.txt")(0, 3) == 0.5);
  struct Case {
    const char* what;
    std::string text;
    const char* expect;
  };
  const std::vector<Case> cases = {
      {"empty", "", "empty"},
      {"no Tr", p0, "'Tr:'"},
      {"11 numbers", p0 + "Tr: 1 0 0 0 0 1 0 0 0 0 1\n", "line 2: field 'Tr': expected 12 numbers, found 11"},
      {"13 numbers", p0 + "Tr: 1 0 0 0 0 1 0 0 0 0 1 0 5\n", "expected 12 numbers, found 13"},
      {"not a number", "Tr: 1 0 0 0 0 1 0 0 0 0 one 0\n", "line 1: field 'Tr' value 11 of 12: expected a finite number, found 'one'"},
      {"NaN", "Tr: 1 0 0 0 0 nan 0 0 0 0 1 0\n", "'nan'"},
      {"no colon", "Tr 1 0 0 0 0 1 0 0 0 0 1 0\n", "line 1: expected 'KEY:'"},
      {"bad other line", tr + "P2: 1 2 x\n", "line 2: field 'P2' value 3"},
      {"Tr twice", tr + p0 + tr, "line 3: field 'Tr' given twice (first on line 1)"},
      {"not rigid", "Tr: 2 0 0 0 0 1 0 0 0 0 1 0\n", "rotation"},
      {"reflection", "Tr: -1 0 0 0 0 1 0 0 0 0 1 0\n", "reflection"},
  };
  for (const Case& c : cases) {
    INFO(c.what);
    const std::string msg =
        message_of<eadreg::format_error>([&] { eadreg::io::parse_calib(c.text.data(), c.text.size(), "c.txt"); });
    CHECK_THAT(msg, Catch::Contains("c.txt") && Catch::Contains(c.expect));
  }
  CHECK_THROWS_AS(eadreg::io::read_calib("/nonexistent/eadreg/calib.txt"), eadreg::io_error);
}

TEST_CASE("kitti poses: one rigid 3x4 per line, blank lines only at the end", "[io][kitti]") {
  const std::string a = "1 0 0 1 0 1 0 2 0 0 1 3\n";
  const std::string b = "0 -1 0 4 1 0 0 5 0 0 1 6\r\n";
  const std::string text = a + b + "\n  \n";
  const std::vector<Transform> poses = eadreg::io::parse_poses(text.data(), text.size(), "p.txt");
  REQUIRE(poses.size() == 2);
  CHECK(poses[0].topRightCorner<3, 1>() == Eigen::Vector3d(1, 2, 3));
  CHECK(poses[1](0, 1) == -1.0);
  CHECK(poses[1](3, 3) == 1.0);

  struct Case {
    const char* what;
    std::string text;
    const char* expect;
  };
  const std::vector<Case> cases = {
      {"empty", "", "empty"},
      {"only blanks", "\n\n", "at least one pose"},
      {"short line", a + "1 0 0 1 0 1 0 2 0 0 1\n", "line 2: field 'pose of frame 1': expected 12 numbers, found 11"},
      {"garbage", a + a + "1 0 0 1 0 1 0 2 0 0 1 3e\n", "line 3: field 'pose of frame 2' value 12 of 12"},
      {"blank line inside", a + "\n" + a, "line 2"},
      {"infinite", "1 0 0 inf 0 1 0 2 0 0 1 3\n", "'inf'"},
      {"not rigid", "1 1 0 0 0 1 0 0 0 0 1 0\n", "rotation"},
  };
  for (const Case& c : cases) {
    INFO(c.what);
    const std::string msg =
        message_of<eadreg::format_error>([&] { eadreg::io::parse_poses(c.text.data(), c.text.size(), "p.txt"); });
    CHECK_THAT(msg, Catch::Contains("p.txt") && Catch::Contains(c.expect));
  }
}

TEST_CASE("kitti pair lists: parse, write at full precision, read back bit-identical", "[io][kitti]") {
  TempDir dir;
  std::mt19937_64 rng(11);
  std::vector<FramePair> pairs;
  for (std::size_t i = 0; i < 20; ++i) {
    FramePair p;
    p.source = i * 3;
    p.target = i * 3 + 10;
    p.T_target_source = random_rigid(rng, 10.0);
    pairs.push_back(p);
  }
  const std::string path = (dir.path / "pairs.txt").string();
  eadreg::io::write_pair_list(path, pairs);
  const std::vector<FramePair> back = eadreg::io::read_pair_list(path);
  REQUIRE(back.size() == pairs.size());
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    CHECK(back[i].source == pairs[i].source);
    CHECK(back[i].target == pairs[i].target);
    CHECK(back[i].T_target_source == pairs[i].T_target_source);  // exact
    CHECK(back[i].origin == FramePair::Origin::pair_list);
  }

  // The line format itself: "src dst" then 12 numbers.
  const std::string text = "0 10 1 0 0 -7.5 0 1 0 0.25 0 0 1 0\n\n 5   15 1 0 0 0 0 1 0 0 0 0 1 1e-3 \n";
  const std::vector<FramePair> parsed = eadreg::io::parse_pair_list(text.data(), text.size(), "l.txt");
  REQUIRE(parsed.size() == 2);
  CHECK(parsed[0].source == 0);
  CHECK(parsed[0].target == 10);
  CHECK(parsed[0].T_target_source(0, 3) == -7.5);
  CHECK(parsed[0].T_target_source(1, 3) == 0.25);
  CHECK(parsed[1].source == 5);
  CHECK(parsed[1].target == 15);
  CHECK(parsed[1].T_target_source(2, 3) == 1e-3);
}

TEST_CASE("kitti pair lists: malformed lines and unwritable transforms", "[io][kitti]") {
  const std::string good = "0 10 1 0 0 0 0 1 0 0 0 0 1 0\n";
  struct Case {
    const char* what;
    std::string text;
    const char* expect;
  };
  const std::vector<Case> cases = {
      {"empty", "", "empty"},
      {"missing dst", good + "3\n", "line 2: field 'dst': expected a frame index"},
      {"negative src", "-1 10 1 0 0 0 0 1 0 0 0 0 1 0\n", "field 'src'"},
      {"fractional dst", "1 1.5 1 0 0 0 0 1 0 0 0 0 1 0\n", "'1.5'"},
      {"huge index", "99999999999999999999 1 1 0 0 0 0 1 0 0 0 0 1 0\n", "field 'src'"},
      {"short transform", "0 10 1 0 0 0 0 1 0 0 0 0 1\n", "field 'T_target_source': expected 12 numbers, found 11"},
      {"long transform", "0 10 1 0 0 0 0 1 0 0 0 0 1 0 0\n", "found 13"},
      {"garbage value", "0 10 1 0 0 0 0 1 0 0 0 0 1 zero\n", "value 12 of 12"},
      {"NaN", "0 10 1 0 0 0 0 1 0 0 0 0 NaN 0\n", "finite"},
      {"not rigid", "0 10 1 0 0 0 0 0 0 0 0 0 1 0\n", "rotation"},
      {"listed twice", good + good, "line 2: pair (0, 10) listed twice (first on line 1)"},
  };
  for (const Case& c : cases) {
    INFO(c.what);
    const std::string msg =
        message_of<eadreg::format_error>([&] { eadreg::io::parse_pair_list(c.text.data(), c.text.size(), "l.txt"); });
    CHECK_THAT(msg, Catch::Contains("l.txt") && Catch::Contains(c.expect));
  }

  FramePair bad;
  bad.T_target_source(1, 2) = std::nan("");
  CHECK_THROWS_AS(eadreg::io::encode_pair_list({bad}), eadreg::invalid_argument);
  bad.T_target_source = Transform::Identity();
  bad.T_target_source(3, 0) = 1.0;
  CHECK_THROWS_AS(eadreg::io::encode_pair_list({bad}), eadreg::invalid_argument);
  bad.T_target_source = Transform::Identity() * 2.0;
  bad.T_target_source(3, 3) = 1.0;
  CHECK_THROWS_AS(eadreg::io::encode_pair_list({bad}), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::io::write_pair_list("/nonexistent/eadreg/pairs.txt", {FramePair{}}), eadreg::io_error);
}

TEST_CASE("KittiSequence: paths, calibration, poses and T_target_source", "[io][kitti]") {
  FakeKitti kitti(25);
  const eadreg::io::KittiSequence seq(kitti.root(), 7);
  CHECK(seq.sequence() == "07");
  CHECK(seq.scan_path(42) == kitti.root() + "/sequences/07/velodyne/000042.bin");
  CHECK(seq.num_poses() == 25);
  CHECK((seq.T_camera_velodyne() - kitti.Tr).cwiseAbs().maxCoeff() < 1e-15);

  // Frames checked by their meaning, not by the formula: a source Velodyne
  // point and its image under T_target_source land on the same world point.
  const Transform T = seq.T_target_source(3, 13);
  const Eigen::Vector4d p_source(4.0, -2.5, 1.25, 1.0);
  const Eigen::Vector4d world_from_source = kitti.poses[3] * kitti.Tr * p_source;
  const Eigen::Vector4d world_from_target = kitti.poses[13] * kitti.Tr * (T * p_source);
  CHECK((world_from_source - world_from_target).norm() < 1e-9);
  CHECK((seq.T_target_source(5, 5) - Transform::Identity()).cwiseAbs().maxCoeff() < 1e-12);
  CHECK((seq.T_target_source(13, 3) * T - Transform::Identity()).cwiseAbs().maxCoeff() < 1e-12);
  CHECK_THROWS_AS(seq.T_target_source(3, 25), eadreg::invalid_argument);

  // Scans are read from the velodyne folder.
  eadreg::Points3f xyz(3, 2);
  xyz << 1, 2, 3, 4, 5, 6;
  fs::create_directories(kitti.dir.path / "sequences/07/velodyne");
  eadreg::io::write_kitti_bin(seq.scan_path(3), xyz);
  CHECK(seq.read_scan(3).xyz == xyz);
  CHECK_THROWS_AS(seq.read_scan(4), eadreg::io_error);
}

TEST_CASE("KittiSequence: pairs at an interval, overridden by a pair list", "[io][kitti]") {
  FakeKitti kitti(25);
  const eadreg::io::KittiSequence seq(kitti.root(), "07");
  const std::vector<FramePair> from_poses = seq.pairs(10);
  REQUIRE(from_poses.size() == 15);  // sources 0..14
  for (std::size_t i = 0; i < from_poses.size(); ++i) {
    CHECK(from_poses[i].source == i);
    CHECK(from_poses[i].target == i + 10);
    CHECK(from_poses[i].origin == FramePair::Origin::poses);
    CHECK(from_poses[i].T_target_source == seq.T_target_source(i, i + 10));
  }
  CHECK(seq.pairs(24).size() == 1);
  CHECK(seq.pairs(25).empty());
  CHECK_THROWS_AS(seq.pairs(0), eadreg::invalid_argument);

  std::vector<FramePair> list(3);
  list[0].source = 4;  // overrides (4, 14)
  list[0].target = 14;
  list[0].T_target_source(0, 3) = 1.5;
  list[1].source = 2;  // other interval: ignored
  list[1].target = 7;
  list[2].source = 30;  // beyond the poses: added
  list[2].target = 40;
  const std::vector<FramePair> merged = seq.pairs(10, list);
  REQUIRE(merged.size() == 16);
  CHECK(merged[4].origin == FramePair::Origin::pair_list);
  CHECK(merged[4].T_target_source(0, 3) == 1.5);
  CHECK(merged[3].origin == FramePair::Origin::poses);
  CHECK(merged.back().source == 30);
  CHECK(merged.back().target == 40);
}

TEST_CASE("KittiSequence: missing and malformed files", "[io][kitti]") {
  FakeKitti kitti(5);
  CHECK_THROWS_AS(eadreg::io::KittiSequence(kitti.root(), 8), eadreg::io_error);  // no calib.txt
  CHECK_THROWS_AS(eadreg::io::KittiSequence(kitti.root(), 100), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::io::KittiSequence(kitti.root(), ""), eadreg::invalid_argument);

  // A test sequence (no poses) still opens; pose-derived pairs are then empty.
  fs::create_directories(kitti.dir.path / "sequences/11");
  fs::copy_file(kitti.dir.path / "sequences/07/calib.txt", kitti.dir.path / "sequences/11/calib.txt");
  const eadreg::io::KittiSequence test_seq(kitti.root(), 11);
  CHECK_FALSE(test_seq.has_poses());
  CHECK(test_seq.pairs(10).empty());
  CHECK_THROWS_AS(test_seq.T_target_source(0, 10), eadreg::invalid_argument);

  write_text(kitti.dir.path / "poses/07.txt", "1 0 0 0 0 1 0 0 0 0 1\n");
  const std::string msg = message_of<eadreg::format_error>([&] { eadreg::io::KittiSequence(kitti.root(), 7); });
  CHECK_THAT(msg, Catch::Contains("07.txt") && Catch::Contains("line 1"));
}

TEST_CASE("KittiSequence on the real sequence 00: poses agree with the pair list", "[io][kitti][data]") {
  std::string root = std::string(EADREG_SHARED_DIR) + "/data/kitti00";
  if (const char* env = std::getenv("EADREG_KITTI_ROOT")) root = env;
  if (!fs::exists(fs::path(root) / "sequences/00/calib.txt")) {
    WARN("skipped: no KITTI sequence 00 at " << root << " (set EADREG_KITTI_ROOT to run this test)");
    return;
  }
  const eadreg::io::KittiSequence seq(root, 0);
  REQUIRE(seq.num_poses() >= 101);
  const std::vector<FramePair> listed = eadreg::io::read_pair_list(seq.pair_list_path());
  REQUIRE(listed.size() == 91);
  double worst_t = 0.0, worst_r = 0.0;
  for (const FramePair& p : listed) {
    INFO("pair " << p.source << " -> " << p.target);
    REQUIRE(p.target == p.source + 10);
    const Transform from_poses = seq.T_target_source(p.source, p.target);
    const double dt = (from_poses.topRightCorner<3, 1>() - p.T_target_source.topRightCorner<3, 1>()).norm();
    const double dr = rotation_error_deg(from_poses.topLeftCorner<3, 3>(), p.T_target_source.topLeftCorner<3, 3>());
    CHECK(dt < 0.5);
    CHECK(dr < 1.0);
    worst_t = std::max(worst_t, dt);
    worst_r = std::max(worst_r, dr);
  }
  // pairs() keeps the listed (GICP-refined) ground truth over the poses.
  const std::vector<FramePair> merged = seq.pairs(10, listed);
  REQUIRE(merged.size() == 91);
  for (const FramePair& p : merged) CHECK(p.origin == FramePair::Origin::pair_list);
  const eadreg::io::Scan scan = seq.read_scan(0);
  CHECK(scan.xyz.cols() > 100000);
  WARN("kitti00: poses vs pair list, worst " << worst_t << " m and " << worst_r << " deg over 91 pairs");
}

TEST_CASE("correct_vertical_angle raises each point's elevation and keeps its range and azimuth", "[io][kitti]") {
  using eadreg::io::correct_vertical_angle;
  const double a = eadreg::io::kitti_vertical_angle_offset_deg * EIGEN_PI / 180.0;
  eadreg::Points3f xyz(3, 3);
  xyz.col(0) << 10.0f, 0.0f, 0.0f;
  xyz.col(1) << -3.0f, 4.0f, -1.5f;
  xyz.col(2) << 0.0f, 0.0f, 2.0f;  // on the z axis: no azimuth, unchanged
  const eadreg::Points3f before = xyz;
  correct_vertical_angle(xyz);
  CHECK(xyz(0, 0) == Approx(10.0 * std::cos(a)).epsilon(1e-6));
  CHECK(xyz(1, 0) == Approx(0.0).margin(1e-9));
  CHECK(xyz(2, 0) == Approx(10.0 * std::sin(a)).epsilon(1e-5));
  for (int i = 0; i < 2; ++i) {
    CHECK(xyz.col(i).norm() == Approx(before.col(i).norm()).epsilon(1e-6));
    CHECK(std::atan2(xyz(1, i), xyz(0, i)) == Approx(std::atan2(before(1, i), before(0, i))).epsilon(1e-6));
    const double elevation_before = std::atan2(before(2, i), before.col(i).head<2>().norm());
    const double elevation_after = std::atan2(xyz(2, i), xyz.col(i).head<2>().norm());
    CHECK(elevation_after - elevation_before == Approx(a).epsilon(1e-4));
  }
  CHECK(xyz.col(2) == before.col(2));
}

TEST_CASE("correct_vertical_angle flattens the cone that a low elevation makes of flat ground", "[io][kitti]") {
  // Flat ground 1.73 m below the sensor, seen by beams 0.205 degrees lower
  // than their coordinates say: the recorded points rise with range.
  eadreg::Points3f ground(3, 400);
  for (int i = 0; i < 400; ++i) {
    const double range = 5.0 + 0.15 * i, azimuth = 0.37 * i;
    ground.col(i) << static_cast<float>(range * std::cos(azimuth)), static_cast<float>(range * std::sin(azimuth)), -1.73f;
  }
  eadreg::Points3f recorded = ground;
  eadreg::io::correct_vertical_angle(recorded, -eadreg::io::kitti_vertical_angle_offset_deg);
  CHECK(recorded.row(2).maxCoeff() - recorded.row(2).minCoeff() > 0.2f);  // a cone, 0.2 m over 60 m
  eadreg::io::correct_vertical_angle(recorded);
  CHECK((recorded - ground).cwiseAbs().maxCoeff() < 1e-4f);
}

TEST_CASE("correct_vertical_angle rejects an angle that is not a small finite number", "[io][kitti]") {
  eadreg::Points3f xyz = eadreg::Points3f::Ones(3, 4);
  CHECK_THROWS_WITH(eadreg::io::correct_vertical_angle(xyz, 45.0), Catch::Contains("|degrees| <= 10"));
  CHECK_THROWS_AS(eadreg::io::correct_vertical_angle(xyz, std::nan("")), eadreg::invalid_argument);
  CHECK(xyz == eadreg::Points3f::Ones(3, 4));
}
