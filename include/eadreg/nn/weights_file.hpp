#pragma once
// The flat binary weights file (".eadw"): named float32 tensors plus the
// hyper-parameters the networks were trained with, behind a magic, a format
// version, an endianness mark and a CRC-32. The byte layout, the reserved
// hyper-parameter keys and the tensor naming scheme are specified in
// docs/weights-format.md; training/eadreg_train/weights.py writes the same
// bytes from Python.
//
// The reader trusts nothing: every count, length, shape, offset and size is
// checked against the bytes that are really there before anything is
// allocated, and each fault throws eadreg::format_error naming the file, the
// field, what was expected and what was found.
#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>
#include <sstream>
#include <string>
#include <unordered_map>
#include <utility>
#include <variant>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/io/parse_util.hpp"

namespace eadreg {

static_assert(std::numeric_limits<float>::is_iec559 && std::numeric_limits<double>::is_iec559,
              "the weights format stores IEEE-754 floats");

/// Constants of the on-disk format (docs/weights-format.md).
namespace weights_format {
inline constexpr std::array<unsigned char, 8> magic{{'E', 'A', 'D', 'R', 'E', 'G', 'W', '\0'}};
/// Version 2 adds the learned backbone's `backbone.*` tensors
/// (docs/weights-format.md); a file without them is still written as
/// version 1, so older readers keep reading FPFH models.
inline constexpr std::uint32_t version = 2;
inline constexpr std::uint32_t min_version = 1;
inline constexpr const char* backbone_prefix = "backbone.";
inline constexpr std::uint32_t endian_mark = 0x01020304u;  // stored little-endian: 04 03 02 01
inline constexpr std::size_t preamble_size = 24;           // magic, version, endian mark, file size
inline constexpr std::size_t checksum_size = 4;            // CRC-32 at the very end
inline constexpr std::size_t min_file_size = preamble_size + 4 + 4 + checksum_size;  // no entries, no tensors
inline constexpr std::size_t alignment = 64;               // every tensor's data offset
inline constexpr std::size_t max_name_length = 255;
inline constexpr std::size_t max_string_length = 4096;
inline constexpr std::size_t max_list_length = 65536;
inline constexpr std::size_t max_rank = 8;

/// Type tag of a hyper-parameter entry.
enum class HyperType : std::uint8_t { int64 = 1, float64 = 2, string = 3, int64_list = 4 };
/// Type tag of a tensor's elements (only float32 so far).
enum class DType : std::uint8_t { float32 = 1 };

inline const char* to_string(HyperType type) {
  switch (type) {
    case HyperType::int64: return "int64";
    case HyperType::float64: return "float64";
    case HyperType::string: return "string";
    case HyperType::int64_list: return "int64-list";
  }
  return "unknown";
}

/// The hyper-parameter keys the pipeline reads, with their fixed types.
/// Readers and writers reject a reserved key stored with another type;
/// keys not listed here may hold any type.
struct ReservedKey {
  const char* name;
  HyperType type;
};
inline constexpr std::array<ReservedKey, 15> reserved_keys{{
    {"levels", HyperType::int64_list},          // superpoint counts, coarse first: e.g. [256, 512, 1024]
    {"coarse_k", HyperType::int64},             // K candidates in the coarse stage
    {"fine_k", HyperType::int64},               // K candidates in the fine stage
    {"gmm_components", HyperType::int64},       // J (eq. 1)
    {"bgmm_top_k", HyperType::int64},           // k of the BGMM filter (eq. 2)
    {"sampling_steps", HyperType::int64},       // S, DDIM steps at inference
    {"training_steps", HyperType::int64},       // T, diffusion steps in training
    {"noise_schedule", HyperType::string},      // "cosine" or "linear"
    {"ddim_eta", HyperType::float64},           // eta of the DDIM update
    {"time_embedding_dim", HyperType::int64},   // E of the sinusoidal time embedding
    {"descriptor_type", HyperType::string},     // name of the descriptor, e.g. "fpfh"
    {"descriptor_dim", HyperType::int64},       // D
    {"feature_layout_version", HyperType::int64},  // version of the per-candidate channel order
    {"voxel_size", HyperType::float64},         // metres
    {"point_count", HyperType::int64},          // points after the random subset
}};

/// True and the required type in `type` when `key` is reserved; false for a free key.
inline bool reserved_type(const std::string& key, HyperType& type) {
  for (const ReservedKey& k : reserved_keys) {
    if (key == k.name) {
      type = k.type;
      return true;
    }
  }
  return false;
}

/// CRC-32 (IEEE 802.3, reflected polynomial 0xEDB88320, the one zlib and
/// Python's zlib.crc32 compute) of `size` bytes.
inline std::uint32_t crc32(const unsigned char* data, std::size_t size) {
  static const std::array<std::uint32_t, 256> table = [] {
    std::array<std::uint32_t, 256> t{};
    for (std::uint32_t i = 0; i < 256; ++i) {
      std::uint32_t c = i;
      for (int bit = 0; bit < 8; ++bit) c = (c & 1u) ? (0xEDB88320u ^ (c >> 1)) : (c >> 1);
      t[i] = c;
    }
    return t;
  }();
  std::uint32_t crc = 0xFFFFFFFFu;
  for (std::size_t i = 0; i < size; ++i) crc = table[(crc ^ data[i]) & 0xFFu] ^ (crc >> 8);
  return crc ^ 0xFFFFFFFFu;
}

/// Offsets of the preamble fields, for tools and tests that patch files.
namespace offsets {
inline constexpr std::size_t magic = 0;
inline constexpr std::size_t version = 8;
inline constexpr std::size_t endian_mark = 12;
inline constexpr std::size_t file_size = 16;
inline constexpr std::size_t entry_count = 24;
}  // namespace offsets
}  // namespace weights_format

/// A named float32 tensor; `values` are row-major (C order) over `shape`.
struct Tensor {
  std::string name;
  std::vector<std::int64_t> shape;
  std::vector<float> values;

  std::size_t rank() const { return shape.size(); }
  std::size_t numel() const { return values.size(); }
  /// "[64, 80]" for messages.
  std::string shape_string() const {
    std::string s = "[";
    for (std::size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
    return s + "]";
  }
};

namespace detail {

inline std::string hex_bytes(const unsigned char* p, std::size_t n) {
  static const char* digits = "0123456789abcdef";
  std::string s;
  for (std::size_t i = 0; i < n; ++i) {
    if (i) s += ' ';
    s += digits[p[i] >> 4];
    s += digits[p[i] & 15];
  }
  return s;
}

inline std::string hex32(std::uint32_t v) {
  std::ostringstream os;
  os << "0x" << std::hex;
  os.width(8);
  os.fill('0');
  os << v;
  return os.str();
}

/// A name is 1..255 printable ASCII characters without spaces.
inline bool valid_name(const std::string& name) {
  if (name.empty() || name.size() > weights_format::max_name_length) return false;
  return std::all_of(name.begin(), name.end(), [](char c) { return c > 0x20 && c < 0x7F; });
}

/// Little-endian appends, independent of the host's byte order.
class ByteWriter {
 public:
  void u8(std::uint8_t v) { bytes_.push_back(v); }
  void u32(std::uint32_t v) {
    for (int i = 0; i < 4; ++i) bytes_.push_back(static_cast<unsigned char>(v >> (8 * i)));
  }
  void u64(std::uint64_t v) {
    for (int i = 0; i < 8; ++i) bytes_.push_back(static_cast<unsigned char>(v >> (8 * i)));
  }
  void i64(std::int64_t v) { u64(static_cast<std::uint64_t>(v)); }
  void f64(double v) {
    std::uint64_t bits;
    std::memcpy(&bits, &v, 8);
    u64(bits);
  }
  void f32(float v) {
    std::uint32_t bits;
    std::memcpy(&bits, &v, 4);
    u32(bits);
  }
  void raw(const std::string& s) { bytes_.insert(bytes_.end(), s.begin(), s.end()); }
  void pad_to(std::size_t alignment) {
    while (bytes_.size() % alignment) bytes_.push_back(0);
  }
  void patch_u64(std::size_t at, std::uint64_t v) {
    for (int i = 0; i < 8; ++i) bytes_[at + i] = static_cast<unsigned char>(v >> (8 * i));
  }
  std::size_t size() const { return bytes_.size(); }
  std::vector<unsigned char>& bytes() { return bytes_; }

 private:
  std::vector<unsigned char> bytes_;
};

inline std::uint32_t load_u32(const unsigned char* p) {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}
inline std::uint64_t load_u64(const unsigned char* p) {
  return static_cast<std::uint64_t>(load_u32(p)) | (static_cast<std::uint64_t>(load_u32(p + 4)) << 32);
}

/// Bounds-checked little-endian reads over [begin, end) of a buffer; every
/// short read is reported as a truncated header naming the field.
class ByteReader {
 public:
  ByteReader(const unsigned char* data, std::size_t pos, std::size_t end, const std::string& file)
      : data_(data), pos_(pos), end_(end), file_(file) {}

  void need(std::size_t n, const std::string& field) const {
    if (end_ - pos_ < n) {
      throw format_error(file_ + ": " + field + ": expected " + std::to_string(n) + " more header bytes at offset " +
                         std::to_string(pos_) + ", found only " + std::to_string(end_ - pos_) +
                         " before the checksum (truncated header)");
    }
  }
  std::uint8_t u8(const std::string& field) {
    need(1, field);
    return data_[pos_++];
  }
  std::uint32_t u32(const std::string& field) {
    need(4, field);
    const std::uint32_t v = load_u32(data_ + pos_);
    pos_ += 4;
    return v;
  }
  std::uint64_t u64(const std::string& field) {
    need(8, field);
    const std::uint64_t v = load_u64(data_ + pos_);
    pos_ += 8;
    return v;
  }
  std::int64_t i64(const std::string& field) { return static_cast<std::int64_t>(u64(field)); }
  double f64(const std::string& field) {
    const std::uint64_t bits = u64(field);
    double v;
    std::memcpy(&v, &bits, 8);
    return v;
  }
  std::string str(std::size_t n, const std::string& field) {
    need(n, field);
    std::string s(reinterpret_cast<const char*>(data_ + pos_), n);
    pos_ += n;
    return s;
  }
  std::size_t pos() const { return pos_; }
  std::size_t remaining() const { return end_ - pos_; }

 private:
  const unsigned char* data_;
  std::size_t pos_;
  std::size_t end_;
  const std::string& file_;
};

}  // namespace detail

/// An in-memory weights file: hyper-parameters and tensors, both kept in
/// insertion order, which is also the order they are serialised in (the
/// canonical order that the Python writer follows too, so that both write
/// identical bytes). Loaded models are immutable in practice and safe to
/// share between threads for reading.
class WeightsFile {
 public:
  /// A hyper-parameter value: int64, float64, string or list of int64.
  using HyperValue = std::variant<std::int64_t, double, std::string, std::vector<std::int64_t>>;
  using HyperType = weights_format::HyperType;

  WeightsFile() = default;
  /// `name` is used in error messages (the path, for loaded files).
  explicit WeightsFile(std::string name) : name_(std::move(name)) {}

  /// Reads and validates a file; io_error when it cannot be read,
  /// format_error when its contents are malformed.
  static WeightsFile load(const std::string& path) {
    // Regular files only, read up to their size: a directory, a FIFO or
    // /dev/zero is an io_error naming the path, not a stream exception or a
    // read without end.
    const std::string bytes = io::read_regular_file(path);
    return parse(reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size(), path);
  }

  /// Validates and decodes `size` bytes; `name` labels error messages.
  static WeightsFile parse(const unsigned char* data, std::size_t size, const std::string& name) {
    namespace wf = weights_format;
    using detail::hex_bytes;
    const auto fail = [&](const std::string& field, const std::string& expected, const std::string& found) {
      throw format_error(name + ": " + field + ": expected " + expected + ", found " + found);
    };
    if (data == nullptr && size != 0) throw invalid_argument(name + ": parse() given a null buffer");
    if (size < wf::magic.size()) {
      fail("file size", "at least " + std::to_string(wf::min_file_size) + " bytes (file too short)",
           std::to_string(size) + " bytes");
    }
    if (!std::equal(wf::magic.begin(), wf::magic.end(), data)) {
      fail("magic", "\"EADREGW\\0\" (" + hex_bytes(wf::magic.data(), 8) + ")", hex_bytes(data, 8) + " (not an eadreg weights file)");
    }
    if (size < wf::min_file_size) {
      fail("file size", "at least " + std::to_string(wf::min_file_size) + " bytes (file too short)",
           std::to_string(size) + " bytes");
    }
    const std::uint32_t version = detail::load_u32(data + wf::offsets::version);
    if (version < wf::min_version || version > wf::version) {
      fail("format version",
           std::to_string(wf::min_version) + " to " + std::to_string(wf::version) + " (the versions this reader supports)",
           std::to_string(version));
    }
    const std::uint32_t mark = detail::load_u32(data + wf::offsets::endian_mark);
    if (mark != wf::endian_mark) {
      fail("endianness mark", "bytes 04 03 02 01 (0x01020304 little-endian)",
           hex_bytes(data + wf::offsets::endian_mark, 4) +
               (mark == 0x04030201u ? " (the file was written big-endian)" : ""));
    }
    const std::uint64_t declared_size = detail::load_u64(data + wf::offsets::file_size);
    if (declared_size > size) {
      fail("file size", std::to_string(declared_size) + " bytes as declared in the header",
           std::to_string(size) + " bytes (file truncated)");
    }
    if (declared_size < size) {
      fail("file size", std::to_string(declared_size) + " bytes as declared in the header",
           std::to_string(size) + " bytes (" + std::to_string(size - declared_size) + " trailing bytes)");
    }
    const std::size_t payload_end = size - wf::checksum_size;  // header and data live before the checksum

    WeightsFile model(name);
    model.version_ = version;
    detail::ByteReader reader(data, wf::offsets::entry_count, payload_end, name);

    // Hyper-parameters. The smallest entry (an empty string or list) is
    // 4 + 1 + 1 + 4 bytes, which
    // bounds the count by what is really there before anything is reserved.
    const std::uint32_t entry_count = reader.u32("hyper-parameter count");
    if (entry_count > reader.remaining() / 10) {
      fail("hyper-parameter count", "at most " + std::to_string(reader.remaining() / 10) + " (what the header bytes can hold)",
           std::to_string(entry_count));
    }
    for (std::uint32_t e = 0; e < entry_count; ++e) {
      const std::string where = "hyper-parameter " + std::to_string(e);
      const std::string key = read_name(reader, where, fail);
      const std::string field = where + " '" + key + "'";
      if (model.has_hyper(key)) fail(field + " name", "a unique key", "a duplicate of an earlier entry");
      const std::uint8_t tag = reader.u8(field + " type");
      if (tag < 1 || tag > 4) fail(field + " type", "1 (int64), 2 (float64), 3 (string) or 4 (int64-list)", "tag " + std::to_string(tag));
      const auto type = static_cast<HyperType>(tag);
      HyperType reserved;
      if (wf::reserved_type(key, reserved) && reserved != type) {
        fail(field + " type", std::string(wf::to_string(reserved)) + " (a reserved key)", wf::to_string(type));
      }
      switch (type) {
        case HyperType::int64: model.hyper_.emplace_back(key, reader.i64(field + " value")); break;
        case HyperType::float64: {
          const double v = reader.f64(field + " value");
          if (!std::isfinite(v)) fail(field + " value", "a finite float64", std::to_string(v));
          model.hyper_.emplace_back(key, v);
          break;
        }
        case HyperType::string: {
          const std::uint32_t length = reader.u32(field + " string length");
          if (length > wf::max_string_length || length > reader.remaining()) {
            fail(field + " string length",
                 "at most " + std::to_string(std::min<std::size_t>(wf::max_string_length, reader.remaining())) + " bytes",
                 std::to_string(length));
          }
          std::string value = reader.str(length, field + " string");
          if (value.find('\0') != std::string::npos) fail(field + " string", "no NUL bytes", "a NUL byte");
          model.hyper_.emplace_back(key, std::move(value));
          break;
        }
        case HyperType::int64_list: {
          const std::uint32_t count = reader.u32(field + " list length");
          if (count > wf::max_list_length || count > reader.remaining() / 8) {
            fail(field + " list length",
                 "at most " + std::to_string(std::min<std::size_t>(wf::max_list_length, reader.remaining() / 8)) + " elements",
                 std::to_string(count));
          }
          std::vector<std::int64_t> list(count);
          for (auto& v : list) v = reader.i64(field + " list element");
          model.hyper_.emplace_back(key, std::move(list));
          break;
        }
      }
      model.hyper_index_.emplace(key, model.hyper_.size() - 1);
    }

    // Tensor table: the smallest record is 4 + 1 + 1 + 1 + 8 + 8 + 8 bytes.
    const std::uint32_t tensor_count = reader.u32("tensor count");
    if (tensor_count > reader.remaining() / 31) {
      fail("tensor count", "at most " + std::to_string(reader.remaining() / 31) + " (what the header bytes can hold)",
           std::to_string(tensor_count));
    }
    struct Span {
      std::uint64_t offset, bytes;
      std::size_t index;
    };
    std::vector<Span> spans;
    spans.reserve(tensor_count);
    for (std::uint32_t i = 0; i < tensor_count; ++i) {
      const std::string where = "tensor " + std::to_string(i);
      Tensor t;
      t.name = read_name(reader, where, fail);
      const std::string field = where + " '" + t.name + "'";
      if (model.has_tensor(t.name)) fail(field + " name", "a unique tensor name", "a duplicate of an earlier tensor");
      if (version < 2 && t.name.rfind(wf::backbone_prefix, 0) == 0) {
        fail(field + " name", "no backbone tensor in a format version " + std::to_string(version) + " file",
             "one (backbone tensors need format version 2)");
      }
      const std::uint8_t dtype = reader.u8(field + " dtype");
      if (dtype != static_cast<std::uint8_t>(wf::DType::float32)) fail(field + " dtype", "1 (float32)", "tag " + std::to_string(dtype));
      const std::uint8_t rank = reader.u8(field + " rank");
      if (rank < 1 || rank > wf::max_rank) fail(field + " rank", "1 to " + std::to_string(wf::max_rank), std::to_string(rank));
      // The element count may not exceed what the file could hold; checking
      // by division keeps the product from overflowing.
      const std::uint64_t max_elements = size / 4;
      std::uint64_t elements = 1;
      for (std::uint8_t d = 0; d < rank; ++d) {
        const std::uint64_t dim = reader.u64(field + " shape[" + std::to_string(d) + "]");
        if (dim == 0) fail(field + " shape[" + std::to_string(d) + "]", "a dimension >= 1", "0");
        if (dim > max_elements / elements) {
          fail(field + " shape", "at most " + std::to_string(max_elements) + " elements in all (the file size bounds it)",
               "a shape whose element count overflows that at dimension " + std::to_string(d) + " = " + std::to_string(dim));
        }
        elements *= dim;
        t.shape.push_back(static_cast<std::int64_t>(dim));
      }
      const std::uint64_t offset = reader.u64(field + " offset");
      const std::uint64_t bytes = reader.u64(field + " byte size");
      if (bytes != elements * 4) {
        fail(field + " byte size", std::to_string(elements * 4) + " (4 bytes x " + std::to_string(elements) + " elements of shape " + t.shape_string() + ")",
             std::to_string(bytes));
      }
      if (offset % wf::alignment != 0) {
        fail(field + " offset", "a multiple of " + std::to_string(wf::alignment), std::to_string(offset) + " (not aligned)");
      }
      spans.push_back({offset, bytes, i});
      model.tensor_index_.emplace(t.name, model.tensors_.size());
      model.tensors_.push_back(std::move(t));
    }
    const std::size_t data_begin = reader.pos();

    // Data: every tensor within [end of table, checksum), none overlapping.
    for (const Span& s : spans) {
      const std::string field = "tensor " + std::to_string(s.index) + " '" + model.tensors_[s.index].name + "'";
      if (s.offset < data_begin) {
        fail(field + " offset", "at least " + std::to_string(data_begin) + " (the end of the tensor table)",
             std::to_string(s.offset) + " (out of bounds, inside the header)");
      }
      if (s.offset > payload_end || s.bytes > payload_end - s.offset) {
        fail(field + " offset/byte size", "data ending by byte " + std::to_string(payload_end) + " (the start of the checksum)",
             "offset " + std::to_string(s.offset) + " + " + std::to_string(s.bytes) + " bytes (out of bounds)");
      }
    }
    std::vector<Span> sorted = spans;
    std::sort(sorted.begin(), sorted.end(), [](const Span& a, const Span& b) { return a.offset < b.offset; });
    for (std::size_t i = 1; i < sorted.size(); ++i) {
      const Span& prev = sorted[i - 1];
      const Span& cur = sorted[i];
      if (cur.offset < prev.offset + prev.bytes) {
        fail("tensor " + std::to_string(cur.index) + " '" + model.tensors_[cur.index].name + "' offset",
             "at least " + std::to_string(prev.offset + prev.bytes) + " (the end of tensor '" + model.tensors_[prev.index].name + "')",
             std::to_string(cur.offset) + " (overlapping tensors)");
      }
    }

    // The checksum is verified before tensor values are decoded, so a
    // damaged file is reported as such and not as a NaN in some tensor.
    const std::uint32_t stored = detail::load_u32(data + payload_end);
    const std::uint32_t computed = wf::crc32(data, payload_end);
    if (stored != computed) {
      fail("checksum", "CRC-32 " + detail::hex32(computed) + " of the first " + std::to_string(payload_end) + " bytes",
           detail::hex32(stored) + " (checksum mismatch: the file is damaged)");
    }

    for (const Span& s : spans) {
      Tensor& t = model.tensors_[s.index];
      t.values.resize(static_cast<std::size_t>(s.bytes / 4));
      const unsigned char* p = data + s.offset;
      for (std::size_t k = 0; k < t.values.size(); ++k) {
        const std::uint32_t bits = detail::load_u32(p + 4 * k);
        std::memcpy(&t.values[k], &bits, 4);
        if (!std::isfinite(t.values[k])) {
          fail("tensor " + std::to_string(s.index) + " '" + t.name + "' element " + std::to_string(k), "a finite float32",
               std::to_string(t.values[k]));
        }
      }
    }
    return model;
  }

  /// The bytes of the file, in canonical layout: entries and tensors in
  /// insertion order, the data region starting at the first 64-byte
  /// boundary after the table, each tensor at the next 64-byte boundary,
  /// zero padding, then the CRC-32 right after the last tensor.
  std::vector<unsigned char> serialize() const {
    namespace wf = weights_format;
    detail::ByteWriter w;
    for (unsigned char c : wf::magic) w.u8(c);
    w.u32(required_version());
    w.u32(wf::endian_mark);
    w.u64(0);  // file size, patched below
    w.u32(static_cast<std::uint32_t>(hyper_.size()));
    for (const auto& [key, value] : hyper_) {
      w.u32(static_cast<std::uint32_t>(key.size()));
      w.raw(key);
      w.u8(static_cast<std::uint8_t>(type_of(value)));
      if (const auto* i = std::get_if<std::int64_t>(&value)) {
        w.i64(*i);
      } else if (const auto* f = std::get_if<double>(&value)) {
        w.f64(*f);
      } else if (const auto* s = std::get_if<std::string>(&value)) {
        w.u32(static_cast<std::uint32_t>(s->size()));
        w.raw(*s);
      } else {
        const auto& list = std::get<std::vector<std::int64_t>>(value);
        w.u32(static_cast<std::uint32_t>(list.size()));
        for (std::int64_t v : list) w.i64(v);
      }
    }
    w.u32(static_cast<std::uint32_t>(tensors_.size()));
    // The table's size is known before its offsets are, so lay out first.
    std::size_t table_end = w.size();
    for (const Tensor& t : tensors_) table_end += 4 + t.name.size() + 1 + 1 + 8 * t.shape.size() + 8 + 8;
    std::vector<std::size_t> offsets;
    std::size_t cursor = table_end;
    for (const Tensor& t : tensors_) {
      cursor = align_up(cursor);
      offsets.push_back(cursor);
      cursor += 4 * t.values.size();
    }
    for (std::size_t i = 0; i < tensors_.size(); ++i) {
      const Tensor& t = tensors_[i];
      w.u32(static_cast<std::uint32_t>(t.name.size()));
      w.raw(t.name);
      w.u8(static_cast<std::uint8_t>(wf::DType::float32));
      w.u8(static_cast<std::uint8_t>(t.shape.size()));
      for (std::int64_t d : t.shape) w.u64(static_cast<std::uint64_t>(d));
      w.u64(offsets[i]);
      w.u64(4 * t.values.size());
    }
    for (std::size_t i = 0; i < tensors_.size(); ++i) {
      w.pad_to(wf::alignment);
      for (float v : tensors_[i].values) w.f32(v);
    }
    w.patch_u64(wf::offsets::file_size, w.size() + wf::checksum_size);
    w.u32(wf::crc32(w.bytes().data(), w.size()));
    return std::move(w.bytes());
  }

  /// Writes serialize() to `path`; io_error on failure.
  void save(const std::string& path) const {
    const std::vector<unsigned char> bytes = serialize();
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    if (!out) throw io_error(path + ": cannot open weights file for writing");
    out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
    out.close();
    if (!out) throw io_error(path + ": write error");
  }

  /// The label used in error messages (the path for loaded files).
  const std::string& name() const { return name_; }
  /// The format version the file was read with (the version it would be
  /// written with, for an in-memory file).
  std::uint32_t version() const { return version_ ? version_ : required_version(); }
  /// 2 when a tensor is under `backbone.` (the learned backbone), else 1.
  std::uint32_t required_version() const {
    for (const Tensor& t : tensors_) {
      if (t.name.rfind(weights_format::backbone_prefix, 0) == 0) return 2;
    }
    return 1;
  }

  // ---- hyper-parameters ------------------------------------------------
  // Setting an existing key replaces its value and keeps its position.
  void set_int(const std::string& key, std::int64_t value) { set(key, HyperValue(value)); }
  void set_float(const std::string& key, double value) { set(key, HyperValue(value)); }
  void set_string(const std::string& key, const std::string& value) { set(key, HyperValue(value)); }
  void set_int_list(const std::string& key, const std::vector<std::int64_t>& value) { set(key, HyperValue(value)); }

  bool has_hyper(const std::string& key) const { return hyper_index_.count(key) != 0; }
  /// All entries in file order.
  const std::vector<std::pair<std::string, HyperValue>>& hyper_parameters() const { return hyper_; }

  /// Typed accessors: format_error when the key is missing or has another type.
  std::int64_t get_int(const std::string& key) const { return get<std::int64_t>(key, HyperType::int64); }
  double get_float(const std::string& key) const { return get<double>(key, HyperType::float64); }
  const std::string& get_string(const std::string& key) const { return get<std::string>(key, HyperType::string); }
  const std::vector<std::int64_t>& get_int_list(const std::string& key) const {
    return get<std::vector<std::int64_t>>(key, HyperType::int64_list);
  }
  /// As above, but `fallback` when the key is absent (a wrong type still throws).
  std::int64_t get_int(const std::string& key, std::int64_t fallback) const { return has_hyper(key) ? get_int(key) : fallback; }
  double get_float(const std::string& key, double fallback) const { return has_hyper(key) ? get_float(key) : fallback; }
  std::string get_string(const std::string& key, const std::string& fallback) const {
    return has_hyper(key) ? get_string(key) : fallback;
  }

  // ---- tensors ---------------------------------------------------------
  /// Adds a tensor; `values` are row-major over `shape`. invalid_argument on
  /// a bad or duplicate name, a bad shape, a size mismatch or non-finite values.
  void add_tensor(const std::string& tensor_name, const std::vector<std::int64_t>& shape, std::vector<float> values) {
    if (!detail::valid_name(tensor_name)) {
      throw invalid_argument("WeightsFile::add_tensor: name '" + tensor_name + "' must be 1-255 printable ASCII characters without spaces");
    }
    if (has_tensor(tensor_name)) throw invalid_argument("WeightsFile::add_tensor: duplicate tensor name '" + tensor_name + "'");
    if (shape.empty() || shape.size() > weights_format::max_rank) {
      throw invalid_argument("WeightsFile::add_tensor: '" + tensor_name + "' rank must be 1-8, got " + std::to_string(shape.size()));
    }
    std::size_t elements = 1;
    for (std::int64_t d : shape) {
      if (d < 1) throw invalid_argument("WeightsFile::add_tensor: '" + tensor_name + "' has a dimension < 1");
      elements *= static_cast<std::size_t>(d);
    }
    if (elements != values.size()) {
      throw invalid_argument("WeightsFile::add_tensor: '" + tensor_name + "' shape holds " + std::to_string(elements) +
                             " elements, got " + std::to_string(values.size()) + " values");
    }
    for (float v : values) {
      if (!std::isfinite(v)) throw invalid_argument("WeightsFile::add_tensor: '" + tensor_name + "' has a NaN or Inf value");
    }
    tensor_index_.emplace(tensor_name, tensors_.size());
    tensors_.push_back(Tensor{tensor_name, shape, std::move(values)});
  }
  /// Adds a rows x cols matrix (for a layer: out x in), stored row-major.
  void add_matrix(const std::string& tensor_name, const Eigen::MatrixXf& m) {
    std::vector<float> values(static_cast<std::size_t>(m.size()));
    Eigen::Map<Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(values.data(), m.rows(), m.cols()) = m;
    add_tensor(tensor_name, {m.rows(), m.cols()}, std::move(values));
  }
  /// Adds a vector as a rank-1 tensor.
  void add_vector(const std::string& tensor_name, const Eigen::VectorXf& v) {
    add_tensor(tensor_name, {v.size()}, std::vector<float>(v.data(), v.data() + v.size()));
  }

  bool has_tensor(const std::string& tensor_name) const { return tensor_index_.count(tensor_name) != 0; }
  /// All tensors in file order.
  const std::vector<Tensor>& tensors() const { return tensors_; }

  /// The tensor called `tensor_name`; format_error when absent.
  const Tensor& tensor(const std::string& tensor_name) const {
    const auto it = tensor_index_.find(tensor_name);
    if (it == tensor_index_.end()) {
      throw format_error(name_ + ": tensor '" + tensor_name + "': expected it in the file, found no tensor of that name");
    }
    return tensors_[it->second];
  }
  /// As tensor(), and format_error unless its shape equals `expected_shape`.
  const Tensor& tensor(const std::string& tensor_name, const std::vector<std::int64_t>& expected_shape) const {
    const Tensor& t = tensor(tensor_name);
    if (t.shape != expected_shape) {
      Tensor want{"", expected_shape, {}};
      throw format_error(name_ + ": tensor '" + tensor_name + "' shape: expected " + want.shape_string() + ", found " + t.shape_string());
    }
    return t;
  }
  /// A copy of a rank-2 tensor as an Eigen matrix with rows = shape[0]
  /// (a layer weight: out x in). format_error unless the rank is 2.
  Eigen::MatrixXf matrix(const std::string& tensor_name) const {
    const Tensor& t = tensor(tensor_name);
    if (t.rank() != 2) {
      throw format_error(name_ + ": tensor '" + tensor_name + "' rank: expected 2 (a matrix), found " + std::to_string(t.rank()) +
                         " (shape " + t.shape_string() + ")");
    }
    return Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(t.values.data(), t.shape[0], t.shape[1]);
  }
  /// A copy of a rank-1 tensor. format_error unless the rank is 1.
  Eigen::VectorXf vector(const std::string& tensor_name) const {
    const Tensor& t = tensor(tensor_name);
    if (t.rank() != 1) {
      throw format_error(name_ + ": tensor '" + tensor_name + "' rank: expected 1 (a vector), found " + std::to_string(t.rank()) +
                         " (shape " + t.shape_string() + ")");
    }
    return Eigen::Map<const Eigen::VectorXf>(t.values.data(), t.shape[0]);
  }

 private:
  static std::size_t align_up(std::size_t n) {
    return (n + weights_format::alignment - 1) / weights_format::alignment * weights_format::alignment;
  }

  static HyperType type_of(const HyperValue& v) {
    switch (v.index()) {
      case 0: return HyperType::int64;
      case 1: return HyperType::float64;
      case 2: return HyperType::string;
      default: return HyperType::int64_list;
    }
  }

  template <typename Fail>
  static std::string read_name(detail::ByteReader& reader, const std::string& where, const Fail& fail) {
    const std::uint32_t length = reader.u32(where + " name length");
    if (length < 1 || length > weights_format::max_name_length) {
      fail(where + " name length", "1 to " + std::to_string(weights_format::max_name_length) + " bytes", std::to_string(length));
    }
    std::string key = reader.str(length, where + " name");
    if (!detail::valid_name(key)) {
      fail(where + " name", "printable ASCII without spaces", "a control, space or non-ASCII byte");
    }
    return key;
  }

  void set(const std::string& key, HyperValue value) {
    if (!detail::valid_name(key)) {
      throw invalid_argument("WeightsFile: hyper-parameter key '" + key + "' must be 1-255 printable ASCII characters without spaces");
    }
    const HyperType type = type_of(value);
    HyperType reserved;
    if (weights_format::reserved_type(key, reserved) && reserved != type) {
      throw invalid_argument("WeightsFile: reserved hyper-parameter '" + key + "' must be " + weights_format::to_string(reserved) +
                             ", not " + weights_format::to_string(type));
    }
    if (const auto* f = std::get_if<double>(&value); f && !std::isfinite(*f)) {
      throw invalid_argument("WeightsFile: hyper-parameter '" + key + "' is NaN or Inf");
    }
    if (const auto* s = std::get_if<std::string>(&value)) {
      if (s->size() > weights_format::max_string_length || s->find('\0') != std::string::npos) {
        throw invalid_argument("WeightsFile: string hyper-parameter '" + key + "' must be at most 4096 bytes without NUL");
      }
    }
    if (const auto* l = std::get_if<std::vector<std::int64_t>>(&value); l && l->size() > weights_format::max_list_length) {
      throw invalid_argument("WeightsFile: list hyper-parameter '" + key + "' has more than 65536 elements");
    }
    const auto it = hyper_index_.find(key);
    if (it != hyper_index_.end()) {
      hyper_[it->second].second = std::move(value);
    } else {
      hyper_index_.emplace(key, hyper_.size());
      hyper_.emplace_back(key, std::move(value));
    }
  }

  template <typename T>
  const T& get(const std::string& key, HyperType wanted) const {
    const auto it = hyper_index_.find(key);
    if (it == hyper_index_.end()) {
      throw format_error(name_ + ": hyper-parameter '" + key + "': expected an entry of type " + weights_format::to_string(wanted) +
                         ", found no entry of that name");
    }
    const HyperValue& value = hyper_[it->second].second;
    if (const T* v = std::get_if<T>(&value)) return *v;
    throw format_error(name_ + ": hyper-parameter '" + key + "': expected type " + weights_format::to_string(wanted) +
                       ", found " + weights_format::to_string(type_of(value)));
  }

  std::string name_ = "<in-memory weights>";
  std::uint32_t version_ = 0;  // 0: in memory, not read from bytes
  std::vector<std::pair<std::string, HyperValue>> hyper_;
  std::unordered_map<std::string, std::size_t> hyper_index_;
  std::vector<Tensor> tensors_;
  std::unordered_map<std::string, std::size_t> tensor_index_;
};

}  // namespace eadreg
