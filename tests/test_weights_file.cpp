// The flat binary weights file: round trip, an independent encoder of the
// documented byte layout, one corruption per field with its own message,
// mutation robustness, and byte parity with the Python writer.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <eadreg/nn/weights_file.hpp>

namespace {

using Bytes = std::vector<unsigned char>;

// Same formula as tests/python/write_weights.py: exactly representable floats.
std::vector<float> fixture_values(std::size_t count, int seed) {
  std::vector<float> v(count);
  for (std::size_t i = 0; i < count; ++i) {
    v[i] = static_cast<float>(static_cast<double>((static_cast<long long>(i) * 37 + seed * 11) % 201 - 100) / 64.0);
  }
  return v;
}

// The model that tests/python/write_weights.py builds in `fixture` mode.
eadreg::WeightsFile make_fixture() {
  eadreg::WeightsFile w;
  w.set_int_list("levels", {256, 512, 1024});
  w.set_int("coarse_k", 8);
  w.set_int("fine_k", 3);
  w.set_int("gmm_components", 8);
  w.set_int("bgmm_top_k", 3);
  w.set_int("sampling_steps", 3);
  w.set_int("training_steps", 1000);
  w.set_string("noise_schedule", "cosine");
  w.set_float("ddim_eta", 0.0);
  w.set_int("time_embedding_dim", 16);
  w.set_string("descriptor_type", "fpfh");
  w.set_int("descriptor_dim", 33);
  w.set_int("feature_layout_version", 1);
  w.set_float("voxel_size", 0.3);
  w.set_int("point_count", 16384);
  w.set_string("note", "fixture, not a trained model");
  w.set_int_list("empty_list", {});
  w.set_int("negative", -5);
  w.set_int("big", (std::int64_t{1} << 62) + 1);
  w.set_float("pi", 3.141592653589793);
  w.set_int("coarse_k", 8);  // re-setting keeps the first position
  const std::vector<std::pair<std::string, std::vector<std::int64_t>>> shapes{
      {"net.trunk.0.weight", {5, 3}}, {"net.trunk.0.bias", {5}}, {"cube", {2, 3, 4}}, {"one", {1}}, {"wide", {1, 70}}};
  int seed = 0;
  for (const auto& [name, shape] : shapes) {
    std::size_t n = 1;
    for (auto d : shape) n *= static_cast<std::size_t>(d);
    w.add_tensor(name, shape, fixture_values(n, seed++));
  }
  return w;
}

// ---- an independent encoder of docs/weights-format.md ---------------------
// Every field is explicit so that a test can set any one of them to a bad
// value; the defaults give a valid file.
struct RawEntry {
  std::string name;
  std::uint8_t type;
  Bytes value;
  std::int64_t name_length = -1;  // -1: name.size()
};
struct RawTensor {
  std::string name;
  std::vector<std::uint64_t> dims;
  std::vector<float> data;
  std::uint8_t dtype = 1;
  int rank = -1;                 // -1: dims.size()
  std::int64_t offset = -1;      // -1: where the data is placed
  std::int64_t byte_size = -1;   // -1: 4 * data.size()
};
struct RawFile {
  Bytes magic{'E', 'A', 'D', 'R', 'E', 'G', 'W', 0};
  std::uint32_t version = 1;
  Bytes endian{0x04, 0x03, 0x02, 0x01};
  std::int64_t file_size = -1;     // -1: the real size
  std::int64_t entry_count = -1;   // -1: entries.size()
  std::vector<RawEntry> entries;
  std::int64_t tensor_count = -1;  // -1: tensors.size()
  bool omit_tensor_count = false;  // header ends after the entries
  std::vector<RawTensor> tensors;
  bool corrupt_checksum = false;

  static void put32(Bytes& b, std::uint64_t v) {
    for (int i = 0; i < 4; ++i) b.push_back(static_cast<unsigned char>(v >> (8 * i)));
  }
  static void put64(Bytes& b, std::uint64_t v) {
    for (int i = 0; i < 8; ++i) b.push_back(static_cast<unsigned char>(v >> (8 * i)));
  }
  // resize + memcpy rather than vector::insert, which g++ 12 -O3 in C++20
  // misreads as an overflow (-Wstringop-overflow false positive).
  static void append(Bytes& b, const void* data, std::size_t n) {
    if (n == 0) return;
    const std::size_t at = b.size();
    b.resize(at + n);
    std::memcpy(b.data() + at, data, n);
  }
  static void append(Bytes& b, const std::string& s) { append(b, s.data(), s.size()); }
  static void append(Bytes& b, const Bytes& more) { append(b, more.data(), more.size()); }
  static Bytes i64(std::int64_t v) {
    Bytes b;
    put64(b, static_cast<std::uint64_t>(v));
    return b;
  }
  static Bytes f64(double v) {
    std::uint64_t bits;
    std::memcpy(&bits, &v, 8);
    Bytes b;
    put64(b, bits);
    return b;
  }
  static Bytes str(const std::string& s) {
    Bytes b(4 + s.size());
    for (std::size_t i = 0; i < 4; ++i) b[i] = static_cast<unsigned char>(s.size() >> (8 * i));
    for (std::size_t i = 0; i < s.size(); ++i) b[4 + i] = static_cast<unsigned char>(s[i]);
    return b;
  }
  static Bytes list(const std::vector<std::int64_t>& v) {
    Bytes b;
    put32(b, v.size());
    for (auto x : v) put64(b, static_cast<std::uint64_t>(x));
    return b;
  }

  Bytes build() const {
    Bytes b = magic;
    put32(b, version);
    append(b, endian);
    const std::size_t size_at = b.size();
    put64(b, 0);
    put32(b, entry_count < 0 ? entries.size() : static_cast<std::uint64_t>(entry_count));
    for (const RawEntry& e : entries) {
      put32(b, e.name_length < 0 ? e.name.size() : static_cast<std::uint64_t>(e.name_length));
      append(b, e.name);
      b.push_back(e.type);
      append(b, e.value);
    }
    if (!omit_tensor_count) put32(b, tensor_count < 0 ? tensors.size() : static_cast<std::uint64_t>(tensor_count));
    std::size_t table_end = b.size();
    for (const RawTensor& t : tensors) table_end += 4 + t.name.size() + 2 + 8 * t.dims.size() + 16;
    std::vector<std::size_t> placed;
    std::size_t cursor = table_end;
    for (const RawTensor& t : tensors) {
      cursor = (cursor + 63) / 64 * 64;
      placed.push_back(cursor);
      cursor += 4 * t.data.size();
    }
    for (std::size_t i = 0; i < tensors.size(); ++i) {
      const RawTensor& t = tensors[i];
      put32(b, t.name.size());
      append(b, t.name);
      b.push_back(t.dtype);
      b.push_back(static_cast<unsigned char>(t.rank < 0 ? static_cast<int>(t.dims.size()) : t.rank));
      for (auto d : t.dims) put64(b, d);
      put64(b, t.offset < 0 ? placed[i] : static_cast<std::uint64_t>(t.offset));
      put64(b, t.byte_size < 0 ? 4 * t.data.size() : static_cast<std::uint64_t>(t.byte_size));
    }
    for (std::size_t i = 0; i < tensors.size(); ++i) {
      b.resize(placed[i], 0);
      for (float v : tensors[i].data) {
        std::uint32_t bits;
        std::memcpy(&bits, &v, 4);
        put32(b, bits);
      }
    }
    const std::uint64_t total = b.size() + 4;
    for (int i = 0; i < 8; ++i) b[size_at + i] = static_cast<unsigned char>((file_size < 0 ? total : static_cast<std::uint64_t>(file_size)) >> (8 * i));
    std::uint32_t crc = eadreg::weights_format::crc32(b.data(), b.size());
    if (corrupt_checksum) crc ^= 0x00010000u;
    put32(b, crc);
    return b;
  }
};

RawFile valid_raw() {
  RawFile f;
  f.entries.push_back({"coarse_k", 1, RawFile::i64(8)});
  f.entries.push_back({"voxel_size", 2, RawFile::f64(0.3)});
  f.entries.push_back({"noise_schedule", 3, RawFile::str("cosine")});
  f.entries.push_back({"levels", 4, RawFile::list({256, 512, 1024})});
  f.tensors.push_back({"a.weight", {2, 3}, {1, 2, 3, 4, 5, 6}});
  f.tensors.push_back({"a.bias", {2}, {-1, 0.5f}});
  return f;
}

eadreg::WeightsFile valid_model() {
  eadreg::WeightsFile w;
  w.set_int("coarse_k", 8);
  w.set_float("voxel_size", 0.3);
  w.set_string("noise_schedule", "cosine");
  w.set_int_list("levels", {256, 512, 1024});
  w.add_tensor("a.weight", {2, 3}, {1, 2, 3, 4, 5, 6});
  w.add_tensor("a.bias", {2}, {-1, 0.5f});
  return w;
}

eadreg::WeightsFile parse(const Bytes& b) { return eadreg::WeightsFile::parse(b.data(), b.size(), "corrupt.eadw"); }

// The parse must fail with format_error whose message names the file and
// contains every given fragment.
void require_error(const Bytes& b, const std::vector<std::string>& fragments) {
  try {
    parse(b);
  } catch (const eadreg::format_error& e) {
    const std::string what = e.what();
    INFO("message: " << what);
    CHECK(what.find("corrupt.eadw") != std::string::npos);
    for (const auto& f : fragments) {
      INFO("fragment: " << f);
      CHECK(what.find(f) != std::string::npos);
    }
    return;
  }
  FAIL("expected a format_error mentioning " << fragments.front());
}

void fix_checksum(Bytes& b) {
  const std::uint32_t crc = eadreg::weights_format::crc32(b.data(), b.size() - 4);
  for (int i = 0; i < 4; ++i) b[b.size() - 4 + i] = static_cast<unsigned char>(crc >> (8 * i));
}

std::filesystem::path temp_dir() {
  std::random_device rd;
  const auto dir = std::filesystem::temp_directory_path() /
                   ("eadreg_weights_test_" + std::to_string(rd()) + std::to_string(rd()));
  std::filesystem::create_directories(dir);
  return dir;
}

Bytes read_bytes(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return Bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

}  // namespace

TEST_CASE("weights file: CRC-32 matches the standard check value", "[weights]") {
  const std::string check = "123456789";
  CHECK(eadreg::weights_format::crc32(reinterpret_cast<const unsigned char*>(check.data()), check.size()) == 0xCBF43926u);
}

TEST_CASE("weights file: the writer follows the documented layout byte for byte", "[weights]") {
  // The independent encoder above is written from docs/weights-format.md.
  CHECK(valid_model().serialize() == valid_raw().build());
  const Bytes b = valid_model().serialize();
  CHECK(b.size() % 4 == 0);
  // Tensor data 64-byte aligned, checksum right after the last tensor.
  const eadreg::WeightsFile back = parse(b);
  CHECK(back.tensor("a.bias").values == std::vector<float>{-1, 0.5f});
}

TEST_CASE("weights file: round trip keeps entries, tensors and their order", "[weights]") {
  const eadreg::WeightsFile model = make_fixture();
  const Bytes bytes = model.serialize();
  const eadreg::WeightsFile back = parse(bytes);
  CHECK(back.serialize() == bytes);
  REQUIRE(back.hyper_parameters().size() == model.hyper_parameters().size());
  for (std::size_t i = 0; i < model.hyper_parameters().size(); ++i) {
    CHECK(back.hyper_parameters()[i].first == model.hyper_parameters()[i].first);
    CHECK(back.hyper_parameters()[i].second == model.hyper_parameters()[i].second);
  }
  CHECK(back.hyper_parameters()[1].first == "coarse_k");
  CHECK(back.get_int_list("levels") == std::vector<std::int64_t>{256, 512, 1024});
  CHECK(back.get_int("big") == (std::int64_t{1} << 62) + 1);
  CHECK(back.get_int("negative") == -5);
  CHECK(back.get_float("voxel_size") == 0.3);
  CHECK(back.get_string("note") == "fixture, not a trained model");
  CHECK(back.get_int_list("empty_list").empty());
  REQUIRE(back.tensors().size() == 5);
  for (std::size_t i = 0; i < 5; ++i) {
    CHECK(back.tensors()[i].name == model.tensors()[i].name);
    CHECK(back.tensors()[i].shape == model.tensors()[i].shape);
    CHECK(back.tensors()[i].values == model.tensors()[i].values);
  }

  const auto dir = temp_dir();
  const std::string path = (dir / "model.eadw").string();
  model.save(path);
  const eadreg::WeightsFile loaded = eadreg::WeightsFile::load(path);
  CHECK(loaded.serialize() == bytes);
  CHECK(loaded.name() == path);
  CHECK_THROWS_AS(eadreg::WeightsFile::load(dir.string()), eadreg::io_error);  // a directory
  std::filesystem::remove_all(dir);
  CHECK_THROWS_AS(eadreg::WeightsFile::load(path), eadreg::io_error);
}

TEST_CASE("weights file: empty model and tensor views", "[weights]") {
  const eadreg::WeightsFile empty;
  const Bytes b = empty.serialize();
  CHECK(b.size() == eadreg::weights_format::min_file_size);
  CHECK(parse(b).tensors().empty());

  const eadreg::WeightsFile w = parse(valid_model().serialize());
  const Eigen::MatrixXf m = w.matrix("a.weight");
  Eigen::MatrixXf expected(2, 3);
  expected << 1, 2, 3, 4, 5, 6;  // row-major: out x in
  CHECK(m == expected);
  CHECK(w.vector("a.bias") == Eigen::Vector2f(-1, 0.5f));
  CHECK(w.tensor("a.weight", {2, 3}).numel() == 6);
  CHECK_THROWS_WITH(w.tensor("a.weight", {3, 2}), Catch::Contains("shape: expected [3, 2], found [2, 3]"));
  CHECK_THROWS_WITH(w.matrix("a.bias"), Catch::Contains("rank: expected 2"));
  CHECK_THROWS_WITH(w.vector("a.weight"), Catch::Contains("rank: expected 1"));
  CHECK_THROWS_WITH(w.tensor("missing"), Catch::Contains("'missing'"));

  eadreg::WeightsFile built;
  built.add_matrix("m", expected);
  CHECK(built.tensor("m").values == std::vector<float>{1, 2, 3, 4, 5, 6});
  CHECK(built.matrix("m") == expected);
}

TEST_CASE("weights file: typed accessors name the key and the types", "[weights]") {
  const eadreg::WeightsFile w = parse(valid_model().serialize());
  CHECK(w.get_int("coarse_k") == 8);
  CHECK(w.get_string("noise_schedule") == "cosine");
  CHECK_THROWS_AS(w.get_int("fine_k"), eadreg::format_error);
  CHECK_THROWS_WITH(w.get_int("fine_k"), Catch::Contains("'fine_k'") && Catch::Contains("no entry"));
  CHECK_THROWS_WITH(w.get_float("coarse_k"), Catch::Contains("expected type float64, found int64"));
  CHECK_THROWS_WITH(w.get_int_list("noise_schedule"), Catch::Contains("expected type int64-list, found string"));
  CHECK_THROWS_WITH(w.get_string("levels"), Catch::Contains("expected type string, found int64-list"));
  CHECK(w.get_int("fine_k", 3) == 3);
  CHECK(w.get_float("ddim_eta", 0.5) == 0.5);
  CHECK(w.get_string("descriptor_type", "fpfh") == "fpfh");
  CHECK_THROWS_AS(w.get_float("coarse_k", 1.0), eadreg::format_error);  // present but of another type
}

TEST_CASE("weights file: the writer rejects what the reader would reject", "[weights]") {
  eadreg::WeightsFile w;
  CHECK_THROWS_AS(w.set_float("coarse_k", 8.0), eadreg::invalid_argument);      // reserved key, wrong type
  CHECK_THROWS_AS(w.set_int("ddim_eta", 0), eadreg::invalid_argument);
  CHECK_THROWS_AS(w.set_int("has space", 1), eadreg::invalid_argument);
  CHECK_THROWS_AS(w.set_int("", 1), eadreg::invalid_argument);
  CHECK_THROWS_AS(w.set_float("x", std::nan("")), eadreg::invalid_argument);
  CHECK_THROWS_AS(w.set_string("s", std::string("a\0b", 3)), eadreg::invalid_argument);
  w.add_tensor("t", {2}, {1, 2});
  CHECK_THROWS_AS(w.add_tensor("t", {2}, {1, 2}), eadreg::invalid_argument);
  CHECK_THROWS_AS(w.add_tensor("u", {3}, {1, 2}), eadreg::invalid_argument);
  CHECK_THROWS_AS(w.add_tensor("u", {0}, {}), eadreg::invalid_argument);
  CHECK_THROWS_AS(w.add_tensor("u", {}, {}), eadreg::invalid_argument);
  CHECK_THROWS_AS(w.add_tensor("u", {1}, {std::numeric_limits<float>::infinity()}), eadreg::invalid_argument);
  w.set_int("free_key", 1);
  w.set_float("free_key", 2.5);  // free keys may change type
  CHECK(w.get_float("free_key") == 2.5);
}

TEST_CASE("weights file: every corrupted field has its own error", "[weights]") {
  SECTION("the valid raw file parses") { CHECK_NOTHROW(parse(valid_raw().build())); }
  SECTION("file too short") {
    require_error(Bytes{}, {"file size", "file too short"});
    Bytes b = valid_raw().build();
    b.resize(20);
    require_error(b, {"file size", "file too short"});
  }
  SECTION("bad magic") {
    RawFile f = valid_raw();
    f.magic[7] = 'X';
    require_error(f.build(), {"magic", "not an eadreg weights file"});
  }
  SECTION("unsupported version") {
    RawFile f = valid_raw();
    f.version = 3;
    require_error(f.build(), {"format version", "expected 1 to 2", "found 3"});
    f.version = 0;
    require_error(f.build(), {"format version", "expected 1 to 2", "found 0"});
  }
  SECTION("wrong endianness mark") {
    RawFile f = valid_raw();
    f.endian = {0x01, 0x02, 0x03, 0x04};
    require_error(f.build(), {"endianness mark", "big-endian"});
    f.endian = {0x00, 0x00, 0x00, 0x00};
    require_error(f.build(), {"endianness mark", "found 00 00 00 00"});
  }
  SECTION("truncated file") {
    Bytes b = valid_raw().build();
    b.resize(b.size() - 9);
    require_error(b, {"file size", "file truncated"});
  }
  SECTION("trailing bytes") {
    Bytes b = valid_raw().build();
    b.push_back(0);
    b.push_back(0);
    require_error(b, {"file size", "2 trailing bytes"});
  }
  SECTION("truncated header") {
    RawFile f = valid_raw();
    f.tensors.clear();
    f.omit_tensor_count = true;
    require_error(f.build(), {"tensor count", "truncated header"});
  }
  SECTION("entry count larger than the header can hold") {
    RawFile f = valid_raw();
    f.entry_count = 0xFFFFFFFFll;
    require_error(f.build(), {"hyper-parameter count", "found 4294967295"});
  }
  SECTION("entry name length") {
    RawFile f = valid_raw();
    f.entries[0].name_length = 0;
    require_error(f.build(), {"hyper-parameter 0 name length", "found 0"});
    f.entries[0].name_length = 100000;
    require_error(f.build(), {"hyper-parameter 0 name length", "found 100000"});
  }
  SECTION("entry name characters") {
    RawFile f = valid_raw();
    f.entries[1].name = "voxel size";
    require_error(f.build(), {"hyper-parameter 1 name", "printable ASCII"});
  }
  SECTION("duplicate entry") {
    RawFile f = valid_raw();
    f.entries.push_back(f.entries[0]);
    require_error(f.build(), {"hyper-parameter 4 'coarse_k' name", "duplicate"});
  }
  SECTION("unknown entry type") {
    RawFile f = valid_raw();
    f.entries[0].type = 9;
    require_error(f.build(), {"hyper-parameter 0 'coarse_k' type", "tag 9"});
  }
  SECTION("reserved key of the wrong type") {
    RawFile f = valid_raw();
    f.entries[0] = {"coarse_k", 2, RawFile::f64(8.0)};
    require_error(f.build(), {"'coarse_k' type", "int64 (a reserved key)", "found float64"});
  }
  SECTION("non-finite float entry") {
    RawFile f = valid_raw();
    f.entries[1].value = RawFile::f64(std::numeric_limits<double>::quiet_NaN());
    require_error(f.build(), {"'voxel_size' value", "finite float64"});
  }
  SECTION("bad string length") {
    RawFile f = valid_raw();
    f.entries[2].value = RawFile::str("cosine");
    f.entries[2].value[0] = 0xFF;
    f.entries[2].value[1] = 0xFF;
    require_error(f.build(), {"'noise_schedule' string length", "found 65535"});
  }
  SECTION("NUL inside a string") {
    RawFile f = valid_raw();
    f.entries[2].value = RawFile::str(std::string("cos\0ne", 6));
    require_error(f.build(), {"'noise_schedule' string", "NUL"});
  }
  SECTION("bad list length") {
    RawFile f = valid_raw();
    f.entries[3].value[3] = 0x7F;
    require_error(f.build(), {"'levels' list length"});
  }
  SECTION("tensor count larger than the header can hold") {
    RawFile f = valid_raw();
    f.tensor_count = 1000000;
    require_error(f.build(), {"tensor count", "found 1000000"});
  }
  SECTION("duplicate tensor name") {
    RawFile f = valid_raw();
    f.tensors[1].name = "a.weight";
    require_error(f.build(), {"tensor 1 'a.weight' name", "duplicate"});
  }
  SECTION("tensor name length") {
    RawFile f = valid_raw();
    f.tensors[0].name = std::string(300, 'x');
    require_error(f.build(), {"tensor 0 name length", "found 300"});
  }
  SECTION("unknown dtype") {
    RawFile f = valid_raw();
    f.tensors[1].dtype = 7;
    require_error(f.build(), {"'a.bias' dtype", "1 (float32)", "tag 7"});
  }
  SECTION("rank out of range") {
    RawFile f = valid_raw();
    f.tensors[0].rank = 0;
    require_error(f.build(), {"'a.weight' rank", "found 0"});
    f.tensors[0].rank = 9;
    require_error(f.build(), {"'a.weight' rank", "found 9"});
  }
  SECTION("zero dimension") {
    RawFile f = valid_raw();
    f.tensors[0].dims = {2, 0};
    require_error(f.build(), {"'a.weight' shape[1]", "found 0"});
  }
  SECTION("shape overflow") {
    RawFile f = valid_raw();
    f.tensors[0].dims = {std::uint64_t{1} << 40, std::uint64_t{1} << 40};
    require_error(f.build(), {"'a.weight' shape", "overflows"});
    f.tensors[0].dims = {std::numeric_limits<std::uint64_t>::max(), 3};
    require_error(f.build(), {"'a.weight' shape", "overflows"});
  }
  SECTION("byte size disagrees with the shape") {
    RawFile f = valid_raw();
    f.tensors[0].byte_size = 20;
    require_error(f.build(), {"'a.weight' byte size", "expected 24", "found 20"});
  }
  SECTION("offset not aligned") {
    RawFile f = valid_raw();
    f.tensors[1].offset = 200;
    require_error(f.build(), {"'a.bias' offset", "multiple of 64", "not aligned"});
  }
  SECTION("offset inside the header") {
    RawFile f = valid_raw();
    f.tensors[0].offset = 64;
    require_error(f.build(), {"'a.weight' offset", "end of the tensor table", "out of bounds"});
  }
  SECTION("offset past the end") {
    RawFile f = valid_raw();
    f.tensors[1].offset = 1 << 20;
    require_error(f.build(), {"'a.bias' offset/byte size", "out of bounds"});
    f.tensors[1].offset = static_cast<std::int64_t>(0x7FFFFFFFFFFFFFC0);
    require_error(f.build(), {"'a.bias' offset/byte size", "out of bounds"});
  }
  SECTION("overlapping tensors") {
    RawFile f = valid_raw();
    // The data region starts at 256; both tensors there.
    f.tensors[1].offset = 256;
    f.tensors[0].offset = 256;
    require_error(f.build(), {"overlapping tensors"});
  }
  SECTION("checksum mismatch") {
    RawFile f = valid_raw();
    f.corrupt_checksum = true;
    require_error(f.build(), {"checksum", "mismatch"});
    Bytes b = valid_raw().build();
    b[b.size() - 10] ^= 0x40;  // a bit of tensor data
    require_error(b, {"checksum", "mismatch"});
  }
  SECTION("non-finite tensor value") {
    RawFile f = valid_raw();
    f.tensors[1].data[1] = std::numeric_limits<float>::infinity();
    require_error(f.build(), {"'a.bias' element 1", "finite float32"});
  }
}

TEST_CASE("weights file: every truncation and single-byte change is rejected cleanly", "[weights]") {
  const Bytes good = make_fixture().serialize();
  for (std::size_t n = 0; n < good.size(); ++n) {
    const Bytes cut(good.begin(), good.begin() + static_cast<std::ptrdiff_t>(n));
    CHECK_THROWS_AS(parse(cut), eadreg::format_error);
  }
  // With the checksum repaired the mutation reaches the structure checks:
  // each one either parses (a value changed) or throws format_error.
  std::mt19937_64 rng(7);
  int rejected = 0;
  for (std::size_t i = 0; i + 4 < good.size(); ++i) {
    for (int trial = 0; trial < 3; ++trial) {
      Bytes b = good;
      b[i] = static_cast<unsigned char>(b[i] ^ (1u + rng() % 255u));
      fix_checksum(b);
      try {
        parse(b);
      } catch (const eadreg::format_error&) {
        ++rejected;
      }
    }
    Bytes b = good;
    b[i] ^= 0x01;
    CHECK_THROWS_WITH(parse(b), Catch::Contains("corrupt.eadw"));  // checksum or an earlier field
  }
  CHECK(rejected > 0);
}

TEST_CASE("weights file: the Python writer produces identical bytes", "[weights][python]") {
  const std::string python = EADREG_PYTHON;
  const std::string script = std::string(EADREG_SOURCE_DIR) + "/tests/python/write_weights.py";
  if (std::system((python + " -c \"import numpy\" > /dev/null 2>&1").c_str()) != 0) {
    WARN("skipped: " << python << " cannot import numpy");
    return;
  }
  const auto dir = temp_dir();
  const std::string cpp_path = (dir / "cpp.eadw").string();
  const std::string py_path = (dir / "py.eadw").string();
  const std::string rt_path = (dir / "roundtrip.eadw").string();
  const eadreg::WeightsFile model = make_fixture();
  model.save(cpp_path);

  REQUIRE(std::system((python + " '" + script + "' fixture '" + py_path + "'").c_str()) == 0);
  CHECK(read_bytes(py_path) == read_bytes(cpp_path));
  const eadreg::WeightsFile from_python = eadreg::WeightsFile::load(py_path);
  CHECK(from_python.get_float("pi") == 3.141592653589793);
  CHECK(from_python.tensor("wide").values == model.tensor("wide").values);

  // The Python reader decodes the C++ file and writes it back unchanged.
  REQUIRE(std::system((python + " '" + script + "' roundtrip '" + cpp_path + "' '" + rt_path + "'").c_str()) == 0);
  CHECK(read_bytes(rt_path) == read_bytes(cpp_path));

  // A damaged file is rejected by the Python reader too.
  Bytes damaged = read_bytes(cpp_path);
  damaged[40] ^= 0x10;
  {
    std::ofstream out(dir / "damaged.eadw", std::ios::binary);
    out.write(reinterpret_cast<const char*>(damaged.data()), static_cast<std::streamsize>(damaged.size()));
  }
  CHECK(std::system((python + " '" + script + "' roundtrip '" + (dir / "damaged.eadw").string() + "' '" +
                     (dir / "x.eadw").string() + "' 2> /dev/null").c_str()) != 0);
  std::filesystem::remove_all(dir);
}

TEST_CASE("Format version 2 holds the backbone; files without it stay version 1", "[weights][backbone]") {
  eadreg::WeightsFile plain;
  plain.add_tensor("coarse.trunk.0.weight", {2, 2}, {1, 2, 3, 4});
  CHECK(plain.required_version() == 1);
  std::vector<unsigned char> bytes = plain.serialize();
  CHECK(bytes[8] == 1);
  CHECK(eadreg::WeightsFile::parse(bytes.data(), bytes.size(), "v1").version() == 1);

  eadreg::WeightsFile learned = plain;
  learned.add_tensor("backbone.local.0.weight", {2, 2}, {1, 0, 0, 1});
  CHECK(learned.required_version() == 2);
  bytes = learned.serialize();
  CHECK(bytes[8] == 2);
  const eadreg::WeightsFile back = eadreg::WeightsFile::parse(bytes.data(), bytes.size(), "v2");
  CHECK(back.version() == 2);
  CHECK(back.tensor("backbone.local.0.weight").values == std::vector<float>{1, 0, 0, 1});

  // The same bytes labelled version 1 (checksum recomputed): a version-1
  // file cannot hold backbone tensors.
  bytes[8] = 1;
  const std::size_t end = bytes.size() - 4;
  const std::uint32_t crc = eadreg::weights_format::crc32(bytes.data(), end);
  for (int i = 0; i < 4; ++i) bytes[end + i] = static_cast<unsigned char>(crc >> (8 * i));
  CHECK_THROWS_WITH(eadreg::WeightsFile::parse(bytes.data(), bytes.size(), "v1b"),
                    Catch::Contains("'backbone.local.0.weight' name") && Catch::Contains("format version 1"));
}
