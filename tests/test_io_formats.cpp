// Tests of the cloud file formats (io/kitti_bin.hpp, io/ply.hpp, io/pcd.hpp,
// io/point_cloud_file.hpp): round trips through real files, hand-written files
// in every encoding, a binary_compressed file written by Open3D, and bad input
// for every reader.
#include <catch2/catch.hpp>

#include <chrono>
#include <cstring>
#include <iterator>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "eadreg/io/point_cloud_file.hpp"

#include "temp_dir.hpp"

namespace {

namespace fs = std::filesystem;
using eadreg::Points3f;
using eadreg::io::NonFinite;
using eadreg::io::Scan;

using TempDir = eadreg_test::TempDir;

void write_bytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

/// The message of the exception of type E thrown by f (fails if none or another type).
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

template <typename T>
void put(std::string& out, T v) {
  eadreg::io::detail::store_le<T>(out, v);
}

Points3f random_cloud(int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-80.0f, 80.0f);
  Points3f p(3, n);
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < 3; ++k) p(k, i) = u(rng);
  return p;
}

Scan parse_ply_string(const std::string& s, NonFinite policy = NonFinite::reject) {
  return eadreg::io::parse_ply(s.data(), s.size(), "test.ply", policy);
}
Scan parse_pcd_string(const std::string& s, NonFinite policy = NonFinite::reject) {
  return eadreg::io::parse_pcd(s.data(), s.size(), "test.pcd", policy);
}

const float kNaN = std::numeric_limits<float>::quiet_NaN();

}  // namespace

// ---------------------------------------------------------------- KITTI .bin

TEST_CASE("kitti bin: write then read gives the same points and intensities", "[io][kitti_bin]") {
  TempDir dir;
  const Points3f xyz = random_cloud(257, 1);
  Eigen::VectorXf intensity = Eigen::VectorXf::LinSpaced(257, 0.0f, 1.0f);
  eadreg::io::write_kitti_bin(dir.file("a.bin"), xyz, &intensity);
  CHECK(fs::file_size(dir.file("a.bin")) == 257u * 16u);
  const Scan scan = eadreg::io::read_kitti_bin(dir.file("a.bin"));
  CHECK(scan.xyz == xyz);  // float32 on disk: bit-exact
  CHECK(scan.intensity == intensity);
  CHECK(scan.dropped_non_finite == 0);

  eadreg::io::write_kitti_bin(dir.file("b.bin"), xyz);
  const Scan no_intensity = eadreg::io::read_kitti_bin(dir.file("b.bin"));
  CHECK(no_intensity.xyz == xyz);
  CHECK(no_intensity.intensity.size() == 257);
  CHECK(no_intensity.intensity.isZero());
}

TEST_CASE("kitti bin: records are little-endian float32 x y z intensity", "[io][kitti_bin]") {
  Points3f xyz(3, 1);
  xyz << 1.0f, -2.0f, 0.5f;
  Eigen::VectorXf intensity(1);
  intensity << 0.25f;
  const std::string bytes = eadreg::io::encode_kitti_bin(xyz, &intensity);
  const std::string expected("\x00\x00\x80\x3f\x00\x00\x00\xc0\x00\x00\x00\x3f\x00\x00\x80\x3e", 16);
  CHECK(bytes == expected);
}

TEST_CASE("kitti bin: bad input is rejected with a clear error", "[io][kitti_bin]") {
  TempDir dir;
  std::string one_point;
  for (float v : {1.0f, 2.0f, 3.0f, 0.5f}) put(one_point, v);

  SECTION("missing file, or a directory") {
    const std::string msg = message_of<eadreg::io_error>([&] { eadreg::io::read_kitti_bin(dir.file("nope.bin")); });
    CHECK_THAT(msg, Catch::Contains("nope.bin"));
    fs::create_directories(dir.file("folder.bin"));
    for (const std::string ext : {".bin", ".ply", ".pcd"}) {
      fs::create_directories(dir.file("folder" + ext));
      CHECK_THAT(message_of<eadreg::io_error>([&] { eadreg::io::read_point_cloud(dir.file("folder" + ext)); }),
                 Catch::Contains("directory"));
    }
  }
  SECTION("empty file") {
    write_bytes(dir.file("empty.bin"), "");
    const std::string msg = message_of<eadreg::format_error>([&] { eadreg::io::read_kitti_bin(dir.file("empty.bin")); });
    CHECK_THAT(msg, Catch::Contains("empty.bin") && Catch::Contains("empty"));
  }
  SECTION("size not a multiple of 16 names the file and the size") {
    const std::string truncated = one_point + one_point.substr(0, 7);
    write_bytes(dir.file("cut.bin"), truncated);
    const std::string msg = message_of<eadreg::format_error>([&] { eadreg::io::read_kitti_bin(dir.file("cut.bin")); });
    CHECK_THAT(msg, Catch::Contains("cut.bin") && Catch::Contains("23") && Catch::Contains("16"));
  }
  SECTION("NaN coordinates are rejected by default and dropped on request") {
    std::string bad = one_point;
    for (float v : {4.0f, kNaN, 6.0f, 0.0f}) put(bad, v);
    bad += one_point;
    const std::string msg =
        message_of<eadreg::format_error>([&] { eadreg::io::parse_kitti_bin(bad.data(), bad.size(), "nan.bin"); });
    CHECK_THAT(msg, Catch::Contains("nan.bin") && Catch::Contains("point 1") && Catch::Contains("'y'"));
    const Scan kept = eadreg::io::parse_kitti_bin(bad.data(), bad.size(), "nan.bin", NonFinite::drop);
    CHECK(kept.xyz.cols() == 2);
    CHECK(kept.dropped_non_finite == 1);
    CHECK(kept.xyz.allFinite());
  }
  SECTION("infinite intensity is rejected too") {
    std::string bad;
    for (float v : {1.0f, 2.0f, 3.0f, std::numeric_limits<float>::infinity()}) put(bad, v);
    CHECK_THROWS_AS(eadreg::io::parse_kitti_bin(bad.data(), bad.size(), "inf.bin"), eadreg::format_error);
  }
  SECTION("a file of only NaN points is an error even when dropping") {
    std::string bad;
    for (float v : {kNaN, kNaN, kNaN, 0.0f}) put(bad, v);
    const std::string msg = message_of<eadreg::format_error>(
        [&] { eadreg::io::parse_kitti_bin(bad.data(), bad.size(), "allnan.bin", NonFinite::drop); });
    CHECK_THAT(msg, Catch::Contains("all 1 points"));
  }
}

TEST_CASE("writers refuse clouds that the readers would reject", "[io][kitti_bin][ply][pcd]") {
  TempDir dir;
  Points3f with_nan = random_cloud(4, 2);
  with_nan(2, 3) = kNaN;
  const Points3f empty(3, 0);
  const Points3f ok = random_cloud(4, 3);
  const Eigen::VectorXf short_intensity = Eigen::VectorXf::Ones(3);
  for (const std::string ext : {".bin", ".ply", ".pcd"}) {
    INFO(ext);
    CHECK_THROWS_AS(eadreg::io::write_point_cloud(dir.file("x" + ext), with_nan), eadreg::invalid_argument);
    CHECK_THROWS_AS(eadreg::io::write_point_cloud(dir.file("x" + ext), empty), eadreg::invalid_argument);
    CHECK_THROWS_AS(eadreg::io::write_point_cloud(dir.file("x" + ext), ok, &short_intensity),
                    eadreg::invalid_argument);
    CHECK_THROWS_AS(eadreg::io::write_point_cloud(dir.file("no/such/dir/x" + ext), ok), eadreg::io_error);
    CHECK_FALSE(fs::exists(dir.file("x" + ext)));
  }
}

// ---------------------------------------------------------------- PLY

TEST_CASE("ply: write then read round trip, with and without intensity", "[io][ply]") {
  TempDir dir;
  const Points3f xyz = random_cloud(100, 4);
  const Eigen::VectorXf intensity = Eigen::VectorXf::LinSpaced(100, -1.0f, 5.0f);
  eadreg::io::write_ply(dir.file("i.ply"), xyz, &intensity);
  const Scan a = eadreg::io::read_ply(dir.file("i.ply"));
  CHECK(a.xyz == xyz);
  CHECK(a.intensity == intensity);
  eadreg::io::write_ply(dir.file("n.ply"), xyz);
  const Scan b = eadreg::io::read_ply(dir.file("n.ply"));
  CHECK(b.xyz == xyz);
  CHECK(b.intensity.size() == 0);  // the file has no intensity property
}

TEST_CASE("ply: hand-written ascii with extra properties and elements", "[io][ply]") {
  const std::string file =
      "ply\r\n"
      "format ascii 1.0\r\n"
      "comment made by hand; CRLF line ends\r\n"
      "obj_info nothing\r\n"
      "element camera 1\r\n"
      "property list uchar float view\r\n"
      "property int id\r\n"
      "element vertex 3\r\n"
      "property float nx\r\n"
      "property double x\r\n"
      "property double y\r\n"
      "property double z\r\n"
      "property uchar red\r\n"
      "property ushort intensity\r\n"
      "property list uchar int neighbours\r\n"
      "element face 1\r\n"
      "property list uchar int vertex_indices\r\n"
      "end_header\r\n"
      "3 0.5 1.5 2.5 7\r\n"
      "0 1.25 -2 3e2 255 17 2 1 2\r\n"
      "1 +4 5 6 0 65535 0\r\n"
      "-1 -7.5 8 9.0625 12 0 1 0\r\n"
      "3 0 1 2\r\n";
  const Scan s = parse_ply_string(file);
  REQUIRE(s.xyz.cols() == 3);
  Points3f expected(3, 3);
  expected << 1.25f, 4.0f, -7.5f, -2.0f, 5.0f, 8.0f, 300.0f, 6.0f, 9.0625f;
  CHECK(s.xyz == expected);
  REQUIRE(s.intensity.size() == 3);
  CHECK(s.intensity(0) == 17.0f);
  CHECK(s.intensity(1) == 65535.0f);
  CHECK(s.intensity(2) == 0.0f);
}

TEST_CASE("ply: hand-written binary with double coordinates and mixed types", "[io][ply]") {
  // Header: a skipped element before the vertices, with a list; vertices of
  // double xyz, uchar rgb, float normals and an int8 intensity.
  std::string file =
      "ply\nformat binary_little_endian 1.0\n"
      "element meta 2\nproperty list ushort short tags\nproperty double scale\n"
      "element vertex 2\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
      "property float64 x\nproperty float64 y\nproperty float64 z\n"
      "property float nx\nproperty float ny\nproperty float nz\nproperty char intensity\n"
      "element face 5\nproperty list uchar uint vertex_index\n"
      "end_header\n";
  // meta rows: 3 tags, then 0 tags.
  put<std::uint16_t>(file, 3);
  put<std::int16_t>(file, 1);
  put<std::int16_t>(file, -2);
  put<std::int16_t>(file, 3);
  put<double>(file, 0.5);
  put<std::uint16_t>(file, 0);
  put<double>(file, 2.0);
  const double coords[2][3] = {{123456.78901, -0.001, 1e-3}, {-9.5, 8.25, 7.125}};
  const std::int8_t intens[2] = {-5, 100};
  for (int i = 0; i < 2; ++i) {
    for (int k = 0; k < 3; ++k) put<std::uint8_t>(file, static_cast<std::uint8_t>(10 * i + k));
    for (int k = 0; k < 3; ++k) put<double>(file, coords[i][k]);
    for (int k = 0; k < 3; ++k) put<float>(file, 0.0f);
    put<std::int8_t>(file, intens[i]);
  }
  // The face element is never read, so it may be missing entirely.
  const Scan s = parse_ply_string(file);
  REQUIRE(s.xyz.cols() == 2);
  for (int i = 0; i < 2; ++i)
    for (int k = 0; k < 3; ++k) CHECK(s.xyz(k, i) == static_cast<float>(coords[i][k]));
  CHECK(s.intensity(0) == -5.0f);
  CHECK(s.intensity(1) == 100.0f);

  SECTION("truncating any byte of the vertex data is reported") {
    for (std::size_t cut = 1; cut <= 2 * (3 + 24 + 12 + 1); ++cut) {
      const std::string truncated = file.substr(0, file.size() - cut);
      const std::string msg = message_of<eadreg::format_error>([&] { parse_ply_string(truncated); });
      CHECK_THAT(msg, Catch::Contains("truncated"));
    }
  }
}

TEST_CASE("ply: Open3D-style ascii file (double xyz, normals, colours)", "[io][ply]") {
  // The layout Open3D 0.16 writes with write_ascii=True.
  const std::string file =
      "ply\nformat ascii 1.0\ncomment Created by Open3D\nelement vertex 2\n"
      "property double x\nproperty double y\nproperty double z\n"
      "property double nx\nproperty double ny\nproperty double nz\n"
      "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
      "1.5 -2.25 3 0 0 1 255 0 0\n0.125 4 -1 0 0 1 0 255 0\n";
  const Scan s = parse_ply_string(file);
  REQUIRE(s.xyz.cols() == 2);
  CHECK(s.xyz.col(0) == Eigen::Vector3f(1.5f, -2.25f, 3.0f));
  CHECK(s.xyz.col(1) == Eigen::Vector3f(0.125f, 4.0f, -1.0f));
}

TEST_CASE("ply: bad input is rejected with a clear error", "[io][ply]") {
  const std::string head = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\n";
  const std::string good = head + "end_header\n1 2 3\n4 5 6\n";
  REQUIRE(parse_ply_string(good).xyz.cols() == 2);

  struct Case {
    const char* what;
    std::string file;
    const char* expect;
  };
  const std::vector<Case> cases = {
      {"empty file", "", "empty"},
      {"wrong magic", "PLY\nformat ascii 1.0\n", "magic"},
      {"big endian", "ply\nformat binary_big_endian 1.0\nend_header\n", "binary_big_endian"},
      {"bad version", "ply\nformat ascii 2.0\nend_header\n", "version"},
      {"no end_header", head + "1 2 3\n", "line 7"},
      {"header never ends", head, "end_header"},
      {"property before element", "ply\nformat ascii 1.0\nproperty float x\nend_header\n", "before any 'element'"},
      {"unknown type", "ply\nformat ascii 1.0\nelement vertex 1\nproperty real x\nend_header\n", "'real'"},
      {"float list count", "ply\nformat ascii 1.0\nelement vertex 1\nproperty list float int a\nend_header\n",
       "integer count type"},
      {"duplicate property", head + "property float x\nend_header\n", "given twice"},
      {"negative count", "ply\nformat ascii 1.0\nelement vertex -1\nend_header\n", "'-1'"},
      {"count overflow", "ply\nformat ascii 1.0\nelement vertex 99999999999999999999999\nend_header\n",
       "non-negative count"},
      {"no vertex element", "ply\nformat ascii 1.0\nelement face 0\nend_header\n", "no 'vertex'"},
      {"no z", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n",
       "'z'"},
      {"integer x", "ply\nformat ascii 1.0\nelement vertex 1\nproperty int x\nproperty float y\nproperty float z\n"
                    "end_header\n1 2 3\n",
       "float or double"},
      {"list x", "ply\nformat ascii 1.0\nelement vertex 1\nproperty list uchar float x\nproperty float y\n"
                 "property float z\nend_header\n1 1 2 3\n",
       "list"},
      {"zero vertices", "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n"
                        "property float z\nend_header\n",
       "none"},
      {"truncated ascii", head + "end_header\n1 2 3\n4 5\n", "truncated"},
      {"garbage number", head + "end_header\n1 2 3\n4 five 6\n", "'five'"},
      {"NaN coordinate", head + "end_header\n1 2 3\n4 nan 6\n", "NaN"},
      {"overflowing float", head + "end_header\n1 2 3\n4 1e39 6\n", "float range"},
      {"huge vertex count, tiny data",
       "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float y\n"
       "property float z\nend_header\n0123456789ab",
       "1000000000000"},
      {"huge skipped element",
       "ply\nformat binary_little_endian 1.0\nelement junk 18446744073709551615\nproperty uchar a\n"
       "element vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0123456789ab",
       "'junk'"},
  };
  for (const Case& c : cases) {
    INFO(c.what);
    const std::string msg = message_of<eadreg::format_error>([&] { parse_ply_string(c.file); });
    CHECK_THAT(msg, Catch::Contains("test.ply") && Catch::Contains(c.expect));
  }

  SECTION("binary NaN") {
    std::string nan_file =
        "ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
        "property float z\nend_header\n";
    put(nan_file, 1.0f);
    put(nan_file, 2.0f);
    put(nan_file, kNaN);
    CHECK_THAT(message_of<eadreg::format_error>([&] { parse_ply_string(nan_file); }),
               Catch::Contains("point 0") && Catch::Contains("'z'"));
    CHECK_THAT(message_of<eadreg::format_error>([&] { parse_ply_string(nan_file, NonFinite::drop); }),
               Catch::Contains("all 1 points"));
  }
  SECTION("negative and overlong list lengths in a skipped element") {
    std::string file =
        "ply\nformat binary_little_endian 1.0\nelement junk 1\nproperty list char int v\nelement vertex 1\n"
        "property float x\nproperty float y\nproperty float z\nend_header\n";
    std::string negative = file;
    put<std::int8_t>(negative, -1);
    for (int k = 0; k < 3; ++k) put(negative, 1.0f);
    CHECK_THAT(message_of<eadreg::format_error>([&] { parse_ply_string(negative); }), Catch::Contains("non-negative"));
    std::string overlong = file;
    put<std::int8_t>(overlong, 100);
    for (int k = 0; k < 3; ++k) put(overlong, 1.0f);
    CHECK_THAT(message_of<eadreg::format_error>([&] { parse_ply_string(overlong); }), Catch::Contains("truncated"));
  }
  SECTION("missing file") {
    CHECK_THROWS_AS(eadreg::io::read_ply("/nonexistent/eadreg/x.ply"), eadreg::io_error);
  }
}

// ---------------------------------------------------------------- PCD

namespace {

/// LZF literal runs (at most 32 bytes each) for `raw`.
std::string lzf_literals(const std::string& raw) {
  std::string out;
  for (std::size_t i = 0; i < raw.size(); i += 32) {
    const std::size_t n = std::min<std::size_t>(32, raw.size() - i);
    out += static_cast<char>(n - 1);
    out += raw.substr(i, n);
  }
  return out;
}

/// An LZF back-reference copying `length` (>= 3) bytes from `distance` back.
std::string lzf_backref(std::size_t distance, std::size_t length) {
  const std::size_t offset = distance - 1;
  std::string out;
  if (length - 2 < 7) {
    out += static_cast<char>(((length - 2) << 5) | (offset >> 8));
  } else {
    out += static_cast<char>((7 << 5) | (offset >> 8));
    out += static_cast<char>(length - 9);
  }
  out += static_cast<char>(offset & 0xff);
  return out;
}

std::string compressed_block(const std::string& lzf, std::uint32_t uncompressed) {
  std::string out;
  put<std::uint32_t>(out, static_cast<std::uint32_t>(lzf.size()));
  put<std::uint32_t>(out, uncompressed);
  return out + lzf;
}

const std::string kPcdXyzI =
    "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
    "WIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\n";

}  // namespace

TEST_CASE("pcd: write then read round trip, with and without intensity", "[io][pcd]") {
  TempDir dir;
  const Points3f xyz = random_cloud(77, 5);
  const Eigen::VectorXf intensity = Eigen::VectorXf::LinSpaced(77, 3.0f, 4.0f);
  eadreg::io::write_pcd(dir.file("i.pcd"), xyz, &intensity);
  const Scan a = eadreg::io::read_pcd(dir.file("i.pcd"));
  CHECK(a.xyz == xyz);
  CHECK(a.intensity == intensity);
  eadreg::io::write_pcd(dir.file("n.pcd"), xyz);
  const Scan b = eadreg::io::read_pcd(dir.file("n.pcd"));
  CHECK(b.xyz == xyz);
  CHECK(b.intensity.size() == 0);
}

TEST_CASE("pcd: hand-written ascii with multi-valued and extra fields", "[io][pcd]") {
  const std::string file =
      "# comment line\nVERSION .7\nFIELDS rgb x y z normal intensity\nSIZE 4 4 4 8 4 2\nTYPE U F F F F U\n"
      "COUNT 1 1 1 1 3 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n"
      "4278190335 1.5 -2 3.25e1 0 0 1 1000\n"
      "0 -0.125 7 -8 nan nan nan 65535\n";
  const Scan s = parse_pcd_string(file);
  REQUIRE(s.xyz.cols() == 2);
  CHECK(s.xyz.col(0) == Eigen::Vector3f(1.5f, -2.0f, 32.5f));
  CHECK(s.xyz.col(1) == Eigen::Vector3f(-0.125f, 7.0f, -8.0f));
  REQUIRE(s.intensity.size() == 2);
  CHECK(s.intensity(0) == 1000.0f);
  CHECK(s.intensity(1) == 65535.0f);
}

TEST_CASE("pcd: hand-written binary with double xyz, padding and integer fields", "[io][pcd]") {
  std::string file =
      "VERSION 0.7\nFIELDS _ x y z label intensity\nSIZE 1 8 8 8 4 1\nTYPE U F F F I U\nCOUNT 3 1 1 1 1 1\n"
      "WIDTH 1\nHEIGHT 2\nPOINTS 2\nDATA binary\n";
  const double c[2][3] = {{1.0e5 + 0.5, -2.0, 3.0}, {4.0, 5.0, -6.75}};
  for (int i = 0; i < 2; ++i) {
    file += std::string(3, '\x7f');  // padding bytes
    for (int k = 0; k < 3; ++k) put<double>(file, c[i][k]);
    put<std::int32_t>(file, -7);
    put<std::uint8_t>(file, static_cast<std::uint8_t>(200 + i));
  }
  const Scan s = parse_pcd_string(file);
  REQUIRE(s.xyz.cols() == 2);
  for (int i = 0; i < 2; ++i)
    for (int k = 0; k < 3; ++k) CHECK(s.xyz(k, i) == static_cast<float>(c[i][k]));
  CHECK(s.intensity(0) == 200.0f);
  CHECK(s.intensity(1) == 201.0f);

  SECTION("every truncation is reported") {
    for (std::size_t cut = 1; cut <= 2 * 32; ++cut) {
      const std::string truncated = file.substr(0, file.size() - cut);
      CHECK_THAT(message_of<eadreg::format_error>([&] { parse_pcd_string(truncated); }),
                 Catch::Contains("truncated"));
    }
  }
}

TEST_CASE("pcd: binary_compressed decodes literal runs and back-references", "[io][pcd]") {
  // Struct-of-arrays layout: all x, then all y, all z, all intensity.
  std::string soa;
  for (float v : {1.0f, 2.0f, 3.0f}) put(soa, v);   // x
  for (int i = 0; i < 3; ++i) put(soa, 0.5f);      // y, a run
  for (float v : {-1.0f, -2.0f, -3.0f}) put(soa, v);  // z
  for (int i = 0; i < 3; ++i) put(soa, 0.5f);      // intensity, equal to y
  REQUIRE(soa.size() == 48);

  SECTION("literal runs only") {
    const std::string file = kPcdXyzI + "DATA binary_compressed\n" + compressed_block(lzf_literals(soa), 48);
    const Scan s = parse_pcd_string(file);
    REQUIRE(s.xyz.cols() == 3);
    CHECK(s.xyz.row(0) == Eigen::RowVector3f(1, 2, 3));
    CHECK(s.xyz.row(1) == Eigen::RowVector3f(0.5f, 0.5f, 0.5f));
    CHECK(s.xyz.row(2) == Eigen::RowVector3f(-1, -2, -3));
    CHECK(s.intensity == Eigen::Vector3f(0.5f, 0.5f, 0.5f));
  }
  SECTION("overlapping and distant back-references") {
    // x literal, y = one literal float then an overlapping copy of 8 bytes
    // at distance 4, z literal, intensity = a 12-byte copy of y (distance 24).
    std::string lzf = lzf_literals(soa.substr(0, 16));
    lzf += lzf_backref(4, 8);
    lzf += lzf_literals(soa.substr(24, 12));
    lzf += lzf_backref(24, 12);
    const std::string file = kPcdXyzI + "DATA binary_compressed\n" + compressed_block(lzf, 48);
    const Scan s = parse_pcd_string(file);
    CHECK(s.xyz.row(1) == Eigen::RowVector3f(0.5f, 0.5f, 0.5f));
    CHECK(s.xyz.row(2) == Eigen::RowVector3f(-1, -2, -3));
    CHECK(s.intensity == Eigen::Vector3f(0.5f, 0.5f, 0.5f));
  }
  SECTION("corrupt streams are rejected") {
    struct Case {
      const char* what;
      std::string lzf;
      std::uint32_t uncompressed;
      const char* expect;
    };
    const std::vector<Case> cases = {
        {"reference before the start", lzf_literals(soa.substr(0, 4)) + lzf_backref(5, 44), 48, "before the start"},
        {"literal run past the input", std::string("\x1f\x01\x02", 3), 48, "end of the input"},
        {"output too short", lzf_literals(soa.substr(0, 40)), 48, "expected 48"},
        {"output overflow", lzf_literals(soa) + lzf_backref(4, 4), 48, "overflows"},
        {"missing offset byte", lzf_literals(soa.substr(0, 40)) + std::string("\x40", 1), 48, "offset byte"},
        {"missing length byte", lzf_literals(soa.substr(0, 40)) + std::string("\xe0", 1), 48, "length byte"},
        {"wrong uncompressed size", lzf_literals(soa), 47, "uncompressed size"},
    };
    for (const Case& c : cases) {
      INFO(c.what);
      const std::string file = kPcdXyzI + "DATA binary_compressed\n" + compressed_block(c.lzf, c.uncompressed);
      CHECK_THAT(message_of<eadreg::format_error>([&] { parse_pcd_string(file); }), Catch::Contains(c.expect));
    }
    std::string lying = kPcdXyzI + "DATA binary_compressed\n";
    put<std::uint32_t>(lying, 4000000000u);  // more compressed bytes than the file holds
    put<std::uint32_t>(lying, 48);
    lying += lzf_literals(soa);
    CHECK_THAT(message_of<eadreg::format_error>([&] { parse_pcd_string(lying); }), Catch::Contains("truncated"));
    const std::string no_sizes = kPcdXyzI + "DATA binary_compressed\n\x01\x02";
    CHECK_THAT(message_of<eadreg::format_error>([&] { parse_pcd_string(no_sizes); }), Catch::Contains("8-byte"));
  }
}

TEST_CASE("pcd: binary_compressed files written by Open3D 0.16", "[io][pcd]") {
  // Written by open3d.io.write_point_cloud(..., compressed=True): six points
  // with normals and packed rgb; the stream uses literals, short and long
  // back-references.
  const char small[] =
    "# .PCD v0.7 - Point Cloud Data file format\n"
    "VERSION 0.7\n"
    "FIELDS x y z normal_x normal_y normal_z rgb\n"
    "SIZE 4 4 4 4 4 4 4\n"
    "TYPE F F F F F F F\n"
    "COUNT 1 1 1 1 1 1 1\n"
    "WIDTH 6\n"
    "HEIGHT 1\n"
    "VIEWPOINT 0 0 0 1 0 0 0\n"
    "POINTS 6\n"
    "DATA binary_compressed\n"
    "\x58\x00\x00\x00\xa8\x00\x00\x00\x0b\x00\x00\xc0\x3f\x00\x00\x00\x3e\x00\x00\x20\x41\x20\x07\x01"
    "\xbf\x00\x60\x0f\x40\x13\x08\x10\xc0\x00\x00\x80\x40\x00\x00\xa0\x20\x17\x00\x80\x20\x1f\x40\x0f"
    "\x40\x03\x00\x40\x20\x13\x04\x80\xbf\x00\x00\xf0\x20\x17\x00\xf8\x20\x0b\x40\x0f\x40\x03\xe0\x27"
    "\x00\x00\x80\x20\x77\xe0\x0b\x03\x00\xff\xc0\x02\x06\x00\x80\x80\x80\x00\xff\xff\x20\x0f\x20\x00";
  const Scan s = parse_pcd_string(std::string(small, sizeof(small) - 1));
  Points3f expected(3, 6);
  expected << 1.5f, 0.125f, 10.0f, -0.5f, 1.5f, 1.5f,  //
      -2.25f, 4.0f, 20.0f, 0.25f, -2.25f, -2.25f,      //
      3.0f, -1.0f, 30.0f, 7.75f, 3.0f, 3.0f;
  CHECK(s.xyz == expected);
  CHECK(s.intensity.size() == 0);

  // 300 points (x = i mod 3, y = 1, z = -2): 3600 bytes from 69, mostly long back-references.
  const char repetitive[] =
    "# .PCD v0.7 - Point Cloud Data file format\n"
    "VERSION 0.7\n"
    "FIELDS x y z\n"
    "SIZE 4 4 4\n"
    "TYPE F F F\n"
    "COUNT 1 1 1\n"
    "WIDTH 300\n"
    "HEIGHT 1\n"
    "VIEWPOINT 0 0 0 1 0 0 0\n"
    "POINTS 300\n"
    "DATA binary_compressed\n"
    "\x45\x00\x00\x00\x10\x0e\x00\x00\x01\x00\x00\x40\x00\x01\x80\x3f\x20\x05\x00\x40\x20\x03\x20\x00"
    "\xe0\xff\x0b\xe1\xff\x07\xe1\xff\x07\xe1\xff\x07\xe1\x77\x07\x40\x7f\xe0\xff\x03\xe1\xff\x07\xe1"
    "\xff\x07\xe1\xff\x07\xe1\x83\x07\x01\x00\xc0\xe0\xff\x03\xe1\xff\x07\xe1\xff\x07\xe1\xff\x07\xe1"
    "\x81\x07\x01\x00\xc0";
  const Scan r = parse_pcd_string(std::string(repetitive, sizeof(repetitive) - 1));
  REQUIRE(r.xyz.cols() == 300);
  for (int i = 0; i < 300; ++i) {
    INFO(i);
    CHECK(r.xyz.col(i) == Eigen::Vector3f(static_cast<float>(i % 3), 1.0f, -2.0f));
  }
}

TEST_CASE("pcd: organized clouds with NaN padding", "[io][pcd]") {
  const std::string file =
      "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 2\nDATA ascii\n"
      "1 2 3\nnan nan nan\n4 5 6\n7 NaN 9\n";
  const std::string msg = message_of<eadreg::format_error>([&] { parse_pcd_string(file); });
  CHECK_THAT(msg, Catch::Contains("point 1") && Catch::Contains("NaN"));
  const Scan s = parse_pcd_string(file, NonFinite::drop);
  REQUIRE(s.xyz.cols() == 2);
  CHECK(s.dropped_non_finite == 2);
  CHECK(s.xyz.col(0) == Eigen::Vector3f(1, 2, 3));
  CHECK(s.xyz.col(1) == Eigen::Vector3f(4, 5, 6));
}

TEST_CASE("pcd: bad input is rejected with a clear error", "[io][pcd]") {
  const std::string fields = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n";
  const std::string good = fields + "WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 3\n";
  REQUIRE(parse_pcd_string(good).xyz.cols() == 1);
  struct Case {
    const char* what;
    std::string file;
    const char* expect;
  };
  const std::vector<Case> cases = {
      {"empty file", "", "empty"},
      {"no DATA", fields + "WIDTH 1\n", "no 'DATA'"},
      {"unknown DATA", fields + "WIDTH 1\nDATA binary_lz4\n", "'binary_lz4'"},
      {"unknown keyword", "FIELDS x y z\nCOLOUR 1\n", "'COLOUR'"},
      {"no FIELDS", "SIZE 4\nTYPE F\nWIDTH 1\nDATA ascii\n1\n", "no 'FIELDS'"},
      {"no WIDTH", fields + "DATA ascii\n1 2 3\n", "no 'WIDTH'"},
      {"FIELDS twice", fields + "FIELDS x y z\n", "given twice"},
      {"SIZE too short", "FIELDS x y z\nSIZE 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 2 3\n", "'SIZE'"},
      {"COUNT too long", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1 1\nWIDTH 1\nDATA ascii\n1 2 3\n",
       "'COUNT'"},
      {"SIZE 3", "FIELDS x y z\nSIZE 4 4 3\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 2 3\n", "1, 2, 4 or 8"},
      {"TYPE Q", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F Q\nWIDTH 1\nDATA ascii\n1 2 3\n", "F, I or U"},
      {"half float", "FIELDS x y z\nSIZE 4 4 2\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 2 3\n", "SIZE 4 or 8"},
      {"integer x", "FIELDS x y z\nSIZE 4 4 4\nTYPE I F F\nWIDTH 1\nDATA ascii\n1 2 3\n", "TYPE F"},
      {"x with COUNT 2", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 2 1 1\nWIDTH 1\nDATA ascii\n1 1 2 3\n",
       "COUNT 1"},
      {"COUNT 0", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 0 1\nWIDTH 1\nDATA ascii\n1 2 3\n",
       "positive integer"},
      {"no z", "FIELDS x y\nSIZE 4 4\nTYPE F F\nWIDTH 1\nDATA ascii\n1 2\n", "'z'"},
      {"duplicate x", "FIELDS x y z x\nSIZE 4 4 4 4\nTYPE F F F F\nWIDTH 1\nDATA ascii\n1 2 3 4\n", "twice"},
      {"POINTS mismatch", fields + "WIDTH 2\nHEIGHT 2\nPOINTS 3\nDATA ascii\n", "WIDTH x HEIGHT = 4"},
      {"WIDTH x HEIGHT overflow", fields + "WIDTH 4294967296\nHEIGHT 4294967296\nDATA binary\n", "exceeds"},
      {"WIDTH garbage", fields + "WIDTH many\nDATA ascii\n", "'many'"},
      {"zero points", fields + "WIDTH 0\nDATA ascii\n", "POINTS 0"},
      {"truncated ascii", fields + "WIDTH 2\nDATA ascii\n1 2 3\n4 5\n", "truncated"},
      {"garbage value", fields + "WIDTH 1\nDATA ascii\n1 2 x3\n", "'x3'"},
      {"infinite value", fields + "WIDTH 1\nDATA ascii\n1 inf 3\n", "'y'"},
      {"huge POINTS, tiny binary data", fields + "WIDTH 1000000000\nHEIGHT 1\nDATA binary\n0123456789ab", "truncated"},
      {"huge POINTS, tiny ascii data", fields + "WIDTH 2000000000\nDATA ascii\n1 2 3\n", "truncated"},
      {"huge COUNT", "FIELDS x y z pad\nSIZE 4 4 4 8\nTYPE F F F U\nCOUNT 1 1 1 999999999999999\nWIDTH 1\n"
                     "DATA binary\n",
       "COUNT"},
      {"bad VIEWPOINT", fields + "WIDTH 1\nVIEWPOINT 0 0 0 1 0 0\nDATA ascii\n1 2 3\n", "VIEWPOINT"},
  };
  for (const Case& c : cases) {
    INFO(c.what);
    const std::string msg = message_of<eadreg::format_error>([&] { parse_pcd_string(c.file); });
    CHECK_THAT(msg, Catch::Contains("test.pcd") && Catch::Contains(c.expect));
  }
  CHECK_THROWS_AS(eadreg::io::read_pcd("/nonexistent/eadreg/x.pcd"), eadreg::io_error);
}

// ---------------------------------------------------------------- dispatch

TEST_CASE("read_point_cloud dispatches on the extension", "[io]") {
  TempDir dir;
  const Points3f xyz = random_cloud(10, 6);
  eadreg::io::write_kitti_bin(dir.file("a.bin"), xyz);
  eadreg::io::write_ply(dir.file("a.PLY"), xyz);
  eadreg::io::write_pcd(dir.file("a.pcd"), xyz);
  for (const std::string name : {"a.bin", "a.PLY", "a.pcd"}) {
    INFO(name);
    CHECK(eadreg::io::read_point_cloud(dir.file(name)).xyz == xyz);
  }
  CHECK_THAT(message_of<eadreg::invalid_argument>([&] { eadreg::io::read_point_cloud(dir.file("a.xyz")); }),
             Catch::Contains("'.xyz'") && Catch::Contains(".pcd"));
  CHECK_THAT(message_of<eadreg::invalid_argument>([&] { eadreg::io::read_point_cloud(dir.file("dot.d/noext")); }),
             Catch::Contains("has no extension"));
  CHECK_THROWS_AS(eadreg::io::write_point_cloud(dir.file("a.las"), xyz), eadreg::invalid_argument);
  // A directory, with or without an extension, is named as one.
  fs::create_directories(dir.file("scans"));
  CHECK_THAT(message_of<eadreg::io_error>([&] { eadreg::io::read_point_cloud(dir.file("scans")); }),
             Catch::Contains("scans: is a directory"));
}

// ---------------------------------------------------------------- rows

TEST_CASE("ascii ply and pcd: a row with a missing or an extra value is an error naming its line", "[io][ply][pcd]") {
  // Tokens used to be read across lines, so one short row shifted every
  // later point silently.
  const std::string ply_header =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
  const std::string pcd_header = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 3\nHEIGHT 1\nDATA ascii\n";
  REQUIRE(parse_ply_string(ply_header + "1 2 3\n4 5 6\n7 8 9\n").xyz.cols() == 3);
  REQUIRE(parse_pcd_string(pcd_header + "1 2 3\n\n4 5 6\r\n7 8 9").xyz.cols() == 3);  // blank lines, CRLF
  // Line 9 of the PLY (header 7 lines) and line 8 of the PCD hold the short row.
  const std::string missing = "1 2 3\n4 5\n6 7 8\n9 10 11\n";
  const std::string extra = "1 2 3\n4 5 6 7\n8 9 10\n";
  CHECK_THAT(message_of<eadreg::format_error>([&] { parse_ply_string(ply_header + missing); }),
             Catch::Contains("line 9: element 'vertex' row 1, property 'z'") && Catch::Contains("after 2 values"));
  CHECK_THAT(message_of<eadreg::format_error>([&] { parse_ply_string(ply_header + extra); }),
             Catch::Contains("line 9: element 'vertex' row 1: expected 3 values, found more (next: '7'"));
  CHECK_THAT(message_of<eadreg::format_error>([&] { parse_pcd_string(pcd_header + missing); }),
             Catch::Contains("line 8: point 1: expected 3 values") && Catch::Contains("found 2"));
  CHECK_THAT(message_of<eadreg::format_error>([&] { parse_pcd_string(pcd_header + extra); }),
             Catch::Contains("line 8: point 1: expected 3 values") && Catch::Contains("found more (next: '7')"));
  // A list row (faces) is one line too.
  const std::string with_faces =
      "ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int vertex_indices\nelement vertex 1\n"
      "property float x\nproperty float y\nproperty float z\nend_header\n3 0 1\n2\n1 2 3\n";
  CHECK_THAT(message_of<eadreg::format_error>([&] { parse_ply_string(with_faces); }),
             Catch::Contains("line 10: element 'face' row 0"));
}

TEST_CASE("non-finite points: dropped where the format allows them (PCD), rejected elsewhere", "[io][pcd][ply][kitti_bin]") {
  // An organized PCD (HEIGHT 2) padded with NaN, as PCL writes is_dense false clouds.
  const std::string organized =
      "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 2\nDATA ascii\n1 2 3\nnan nan nan\n4 5 6\nnan nan nan\n";
  const Scan pcd = parse_pcd_string(organized, NonFinite::drop_where_allowed);
  CHECK(pcd.xyz.cols() == 2);
  CHECK(pcd.dropped_non_finite == 2);
  CHECK_THROWS_AS(parse_pcd_string(organized), eadreg::format_error);  // the default still rejects
  TempDir dir;
  eadreg::io::write_pcd(dir.file("binary.pcd"), random_cloud(4, 2));
  std::string bytes;
  {
    std::ifstream in(dir.file("binary.pcd"), std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(&bytes[bytes.size() - 12], &nan, 4);  // x of the last point
  write_bytes(dir.file("binary.pcd"), bytes);
  const Scan binary = eadreg::io::read_point_cloud(dir.file("binary.pcd"), NonFinite::drop_where_allowed);
  CHECK(binary.xyz.cols() == 3);
  CHECK(binary.dropped_non_finite == 1);
  // PLY and KITTI .bin have no invalid points: NaN stays an error there.
  const std::string ply =
      "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
      "1 2 3\nnan 0 0\n";
  CHECK_THAT(message_of<eadreg::format_error>([&] { parse_ply_string(ply, NonFinite::drop_where_allowed); }),
             Catch::Contains("point 1, field 'x'"));
  std::string bin;
  for (float v : {1.0f, 2.0f, 3.0f, 0.0f, nan, 0.0f, 0.0f, 0.0f}) put<float>(bin, v);
  CHECK_THROWS_AS(eadreg::io::parse_kitti_bin(bin.data(), bin.size(), "x.bin", NonFinite::drop_where_allowed),
                  eadreg::format_error);
}
