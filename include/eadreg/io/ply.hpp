#pragma once
// PLY point clouds: reads ascii and binary_little_endian files whose "vertex"
// element has float or double x y z (an optional "intensity" property of any
// scalar type is kept; every other property, list properties included, and
// every other element is skipped). Writes binary_little_endian float32.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/io/parse_util.hpp"
#include "eadreg/io/scan.hpp"

namespace eadreg {
namespace io {
namespace detail {

enum class PlyType { int8, uint8, int16, uint16, int32, uint32, float32, float64 };

inline bool ply_type_from_name(const Token& t, PlyType& type) {
  struct Entry {
    const char* name;
    PlyType type;
  };
  static const Entry table[] = {
      {"char", PlyType::int8},     {"int8", PlyType::int8},       {"uchar", PlyType::uint8},
      {"uint8", PlyType::uint8},   {"short", PlyType::int16},     {"int16", PlyType::int16},
      {"ushort", PlyType::uint16}, {"uint16", PlyType::uint16},   {"int", PlyType::int32},
      {"int32", PlyType::int32},   {"uint", PlyType::uint32},     {"uint32", PlyType::uint32},
      {"float", PlyType::float32}, {"float32", PlyType::float32}, {"double", PlyType::float64},
      {"float64", PlyType::float64}};
  for (const Entry& e : table) {
    if (t.equals(e.name)) {
      type = e.type;
      return true;
    }
  }
  return false;
}

inline std::size_t ply_type_size(PlyType type) {
  switch (type) {
    case PlyType::int8:
    case PlyType::uint8: return 1;
    case PlyType::int16:
    case PlyType::uint16: return 2;
    case PlyType::int32:
    case PlyType::uint32:
    case PlyType::float32: return 4;
    case PlyType::float64: return 8;
  }
  return 0;
}

inline bool ply_type_is_integer(PlyType type) { return type != PlyType::float32 && type != PlyType::float64; }

/// Decodes one little-endian binary value; the caller has checked the bytes.
inline double ply_load(PlyType type, const unsigned char* p) {
  switch (type) {
    case PlyType::int8: return load_le<std::int8_t>(p);
    case PlyType::uint8: return load_le<std::uint8_t>(p);
    case PlyType::int16: return load_le<std::int16_t>(p);
    case PlyType::uint16: return load_le<std::uint16_t>(p);
    case PlyType::int32: return load_le<std::int32_t>(p);
    case PlyType::uint32: return load_le<std::uint32_t>(p);
    case PlyType::float32: return load_le<float>(p);
    case PlyType::float64: return load_le<double>(p);
  }
  return 0.0;
}

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::float32;  // item type for a list
  bool is_list = false;
  PlyType count_type = PlyType::uint8;
  int slot = -1;  // 0..3 = x y z intensity in the vertex element, -1 = skipped
};

struct PlyElement {
  std::string name;
  std::uint64_t count = 0;
  std::vector<PlyProperty> properties;
  /// Fewest bytes a binary row can take (every list empty).
  std::uint64_t min_row_bytes() const {
    std::uint64_t n = 0;
    for (const PlyProperty& p : properties) n += ply_type_size(p.is_list ? p.count_type : p.type);
    return n;
  }
};

struct PlyHeader {
  bool binary = false;
  std::vector<PlyElement> elements;
  std::size_t data_offset = 0;   // first byte after end_header's newline
  std::size_t header_lines = 0;  // lines up to and including end_header
};

inline PlyHeader parse_ply_header(const char* data, std::size_t size, const std::string& name) {
  if (size == 0) throw format_error(name + ": empty file, expected a PLY header starting with 'ply'");
  PlyHeader header;
  LineReader lines(data, size);
  Line line{};
  auto fail = [&](const std::string& what) {
    throw format_error(name + ": header line " + std::to_string(line.number) + ": " + what);
  };
  if (!lines.next(line) || !(line.size == 3 && std::memcmp(line.data, "ply", 3) == 0)) {
    throw format_error(name + ": line 1: expected the magic 'ply', found " + quote(line.data, line.size));
  }
  bool have_format = false;
  bool ended = false;
  while (lines.next(line)) {
    Tokenizer tok(line.data, line.size, line.number);
    const Token keyword = tok.next();
    if (keyword.empty()) continue;
    if (keyword.equals("comment") || keyword.equals("obj_info")) continue;
    if (keyword.equals("end_header")) {
      if (!tok.at_end()) fail("expected nothing after 'end_header'");
      ended = true;
      break;
    }
    if (keyword.equals("format")) {
      if (have_format) fail("'format' given twice");
      const Token kind = tok.next();
      const Token version = tok.next();
      if (kind.equals("ascii")) {
        header.binary = false;
      } else if (kind.equals("binary_little_endian")) {
        header.binary = true;
      } else {
        fail("field 'format': expected 'ascii' or 'binary_little_endian', found " + quote(kind.str()));
      }
      if (!version.equals("1.0")) fail("field 'format': expected version '1.0', found " + quote(version.str()));
      if (!tok.at_end()) fail("field 'format': unexpected text after the version");
      have_format = true;
      continue;
    }
    if (!have_format) fail("expected 'format' before " + quote(keyword.str()));
    if (keyword.equals("element")) {
      PlyElement element;
      const Token element_name = tok.next();
      const Token count = tok.next();
      if (element_name.empty()) fail("field 'element': expected a name");
      element.name = element_name.str();
      if (!parse_uint(count.data, count.size, element.count)) {
        fail("element '" + element.name + "': expected a non-negative count, found " + quote(count.str()));
      }
      if (!tok.at_end()) fail("element '" + element.name + "': unexpected text after the count");
      header.elements.push_back(std::move(element));
      continue;
    }
    if (keyword.equals("property")) {
      if (header.elements.empty()) fail("'property' before any 'element'");
      PlyElement& element = header.elements.back();
      PlyProperty property;
      Token type = tok.next();
      if (type.equals("list")) {
        property.is_list = true;
        const Token count_type = tok.next();
        if (!ply_type_from_name(count_type, property.count_type) || !ply_type_is_integer(property.count_type)) {
          fail("list property: expected an integer count type, found " + quote(count_type.str()));
        }
        type = tok.next();
      }
      if (!ply_type_from_name(type, property.type)) {
        fail("field 'property': expected a PLY type (char uchar short ushort int uint float double), found " +
             quote(type.str()));
      }
      const Token property_name = tok.next();
      if (property_name.empty()) fail("field 'property': expected a name");
      if (!tok.at_end()) fail("property " + quote(property_name.str()) + ": unexpected text after the name");
      property.name = property_name.str();
      for (const PlyProperty& p : element.properties) {
        if (p.name == property.name) fail("element '" + element.name + "': property '" + p.name + "' given twice");
      }
      element.properties.push_back(std::move(property));
      continue;
    }
    fail("expected 'format', 'element', 'property', 'comment' or 'end_header', found " + quote(keyword.str()));
  }
  if (!have_format) throw format_error(name + ": header has no 'format' line");
  if (!ended) throw format_error(name + ": header is not terminated by 'end_header'");
  header.data_offset = lines.position();
  header.header_lines = line.number;
  return header;
}

/// Reads one binary row starting at `pos`, storing wanted scalars in `values`.
inline void ply_binary_row(const PlyElement& e, const unsigned char* bytes, std::size_t size, std::size_t& pos,
                           std::uint64_t row, double* values, const std::string& name) {
  auto truncated = [&](const PlyProperty& p) {
    throw format_error(name + ": truncated data: element '" + e.name + "' row " + std::to_string(row) +
                       ", property '" + p.name + "' extends past the end of the file (" + std::to_string(size) +
                       " bytes)");
  };
  for (const PlyProperty& p : e.properties) {
    if (!p.is_list) {
      const std::size_t n = ply_type_size(p.type);
      if (size - pos < n) truncated(p);
      if (p.slot >= 0) values[p.slot] = ply_load(p.type, bytes + pos);
      pos += n;
      continue;
    }
    const std::size_t count_size = ply_type_size(p.count_type);
    if (size - pos < count_size) truncated(p);
    const double count = ply_load(p.count_type, bytes + pos);
    pos += count_size;
    if (count < 0) {
      throw format_error(name + ": element '" + e.name + "' row " + std::to_string(row) + ", list '" + p.name +
                         "': expected a non-negative length, found " + std::to_string(static_cast<long long>(count)));
    }
    const std::size_t item = ply_type_size(p.type);
    // count fits in 32 bits, so count * item cannot overflow 64 bits.
    const std::uint64_t need = static_cast<std::uint64_t>(count) * item;
    if (size - pos < need) truncated(p);
    pos += static_cast<std::size_t>(need);
  }
}

/// Reads one ascii row from the tokenizer, storing wanted scalars in `values`.
/// A row is one line: a value missing from it or one too many is an error
/// naming the line (never a shift of every later row).
inline void ply_ascii_row(const PlyElement& e, Tokenizer& tok, std::uint64_t row, double* values,
                          const std::string& name) {
  bool first = true;
  std::size_t row_line = 0;
  std::size_t read = 0;
  auto next = [&]() {
    const Token t = first ? tok.next() : tok.next_on_line();
    if (first && !t.empty()) row_line = t.line;
    if (!t.empty()) first = false;
    return t;
  };
  auto short_row = [&](const PlyProperty& p, const char* what) {
    throw format_error(name + ": line " + std::to_string(row_line) + ": element '" + e.name + "' row " +
                       std::to_string(row) + ", property '" + p.name + "': expected " + what + ", found the end of " +
                       "the line after " + std::to_string(read) + " values (one row per line)");
  };
  auto number = [&](const PlyProperty& p, const char* what) {
    const Token t = next();
    if (t.empty() && !first) short_row(p, what);
    if (t.empty()) {
      throw format_error(name + ": truncated data: element '" + e.name + "' row " + std::to_string(row) +
                         ", property '" + p.name + "': expected " + what + ", found end of file");
    }
    ++read;
    double v = 0.0;
    if (!parse_real(t.data, t.size, v)) {
      throw format_error(name + ": line " + std::to_string(t.line) + ": element '" + e.name + "' row " +
                         std::to_string(row) + ", property '" + p.name + "': expected " + what + ", found " +
                         quote(t.data, t.size));
    }
    return v;
  };
  for (const PlyProperty& p : e.properties) {
    if (!p.is_list) {
      const double v = number(p, "a number");
      if (p.slot >= 0) values[p.slot] = v;
      continue;
    }
    const Token t = next();
    if (t.empty() && !first) short_row(p, "a list length");
    ++read;
    std::uint64_t count = 0;
    if (!parse_uint(t.data, t.size, count)) {
      throw format_error(name + ": line " + std::to_string(t.line) + ": element '" + e.name + "' row " +
                         std::to_string(row) + ", list '" + p.name + "': expected a non-negative integer length, found " +
                         (t.empty() ? std::string("end of file") : quote(t.data, t.size)));
    }
    // Each item consumes a token or throws, so a huge length cannot spin.
    for (std::uint64_t k = 0; k < count; ++k) number(p, "a list item");
  }
  if (!tok.line_ended()) {
    throw format_error(name + ": line " + std::to_string(row_line) + ": element '" + e.name + "' row " +
                       std::to_string(row) + ": expected " + std::to_string(read) + " values, found more (next: " +
                       quote(tok.next_on_line().str()) + "; one row per line)");
  }
  tok.skip_line();
}

}  // namespace detail

/// Parses a PLY image held in memory; `name` is used in error messages.
/// format_error for a malformed header, a vertex element without float/double
/// x y z, truncated or non-numeric data, no points, or NaN/Inf values (unless
/// `policy` is NonFinite::drop). Elements after "vertex" are not read.
inline Scan parse_ply(const char* data, std::size_t size, const std::string& name,
                      NonFinite policy = NonFinite::reject) {
  using namespace detail;
  PlyHeader header = parse_ply_header(data, size, name);
  std::size_t vertex_index = header.elements.size();
  for (std::size_t i = 0; i < header.elements.size(); ++i) {
    if (header.elements[i].name == "vertex") {
      vertex_index = i;
      break;
    }
  }
  if (vertex_index == header.elements.size()) throw format_error(name + ": header has no 'vertex' element");
  PlyElement& vertex = header.elements[vertex_index];
  bool has_intensity = false;
  const char* slot_names[4] = {"x", "y", "z", "intensity"};
  for (PlyProperty& p : vertex.properties) {
    for (int s = 0; s < 4; ++s) {
      if (p.name != slot_names[s]) continue;
      if (p.is_list) throw format_error(name + ": vertex property '" + p.name + "': expected a scalar, found a list");
      if (s < 3 && p.type != PlyType::float32 && p.type != PlyType::float64) {
        throw format_error(name + ": vertex property '" + p.name + "': expected type float or double");
      }
      p.slot = s;
      if (s == 3) has_intensity = true;
    }
  }
  for (int s = 0; s < 3; ++s) {
    bool found = false;
    for (const PlyProperty& p : vertex.properties) found = found || p.slot == s;
    if (!found) throw format_error(name + ": vertex element: expected a property '" + slot_names[s] + "', found none");
  }

  const unsigned char* bytes = reinterpret_cast<const unsigned char*>(data);
  std::size_t pos = header.data_offset;
  Tokenizer tok(data + header.data_offset, size - header.data_offset, header.header_lines + 1);
  double values[4] = {0, 0, 0, 0};

  // Elements before the vertex element are parsed only to be skipped.
  for (std::size_t i = 0; i < vertex_index; ++i) {
    const PlyElement& e = header.elements[i];
    if (e.properties.empty()) continue;  // rows of zero bytes
    const std::uint64_t remaining = header.binary ? size - pos : tok.remaining();
    const std::uint64_t min_row = header.binary ? e.min_row_bytes() : e.properties.size();
    if (e.count > remaining / min_row) {
      throw format_error(name + ": truncated data: element '" + e.name + "' declares " + std::to_string(e.count) +
                         " rows but only " + std::to_string(remaining) + " bytes remain");
    }
    for (std::uint64_t r = 0; r < e.count; ++r) {
      if (header.binary) {
        ply_binary_row(e, bytes, size, pos, r, values, name);
      } else {
        ply_ascii_row(e, tok, r, values, name);
      }
    }
  }

  // Prove the vertex count against the bytes present before allocating:
  // a binary row needs min_row_bytes, an ascii row one token per property
  // (k tokens need at least 2k-1 bytes).
  const std::uint64_t remaining = header.binary ? size - pos : tok.remaining();
  const std::uint64_t max_rows = header.binary ? remaining / vertex.min_row_bytes()
                                                : (remaining + 1) / (2 * vertex.properties.size());
  if (vertex.count > max_rows) {
    throw format_error(name + ": truncated data: header declares " + std::to_string(vertex.count) +
                       " vertices but only " + std::to_string(remaining) + " bytes of data follow");
  }
  if (vertex.count > kMaxPoints) throw format_error(name + ": too many vertices (" + std::to_string(vertex.count) + ")");
  ScanBuilder builder(name, static_cast<std::size_t>(vertex.count), has_intensity, policy);
  for (std::uint64_t r = 0; r < vertex.count; ++r) {
    if (header.binary) {
      ply_binary_row(vertex, bytes, size, pos, r, values, name);
    } else {
      ply_ascii_row(vertex, tok, r, values, name);
    }
    builder.add(static_cast<std::size_t>(r), values[0], values[1], values[2], values[3]);
  }
  return builder.finish();
}

/// Reads a PLY file; io_error when it cannot be read, format_error as parse_ply.
inline Scan read_ply(const std::string& path, NonFinite policy = NonFinite::reject) {
  const std::string bytes = detail::read_file_bytes(path);
  return parse_ply(bytes.data(), bytes.size(), path, policy);
}

/// Encodes a cloud as binary_little_endian PLY with float x y z and, when
/// given, a float intensity property.
inline std::string encode_ply(const Points3f& xyz, const Eigen::VectorXf* intensity = nullptr,
                              const std::string& name = "ply") {
  detail::check_writable(name, xyz, intensity);
  std::string out = "ply\nformat binary_little_endian 1.0\ncomment written by eadreg\nelement vertex " +
                    std::to_string(xyz.cols()) + "\nproperty float x\nproperty float y\nproperty float z\n";
  if (intensity != nullptr) out += "property float intensity\n";
  out += "end_header\n";
  out.reserve(out.size() + static_cast<std::size_t>(xyz.cols()) * (intensity != nullptr ? 16 : 12));
  for (Eigen::Index i = 0; i < xyz.cols(); ++i) {
    for (int k = 0; k < 3; ++k) detail::store_le<float>(out, xyz(k, i));
    if (intensity != nullptr) detail::store_le<float>(out, (*intensity)(i));
  }
  return out;
}

/// Writes a binary_little_endian PLY file. invalid_argument for an empty or
/// non-finite cloud or a mismatched intensity size; io_error on write failure.
inline void write_ply(const std::string& path, const Points3f& xyz, const Eigen::VectorXf* intensity = nullptr) {
  detail::write_file_bytes(path, encode_ply(xyz, intensity, path));
}

}  // namespace io
}  // namespace eadreg
