#pragma once
// PCL's PCD point clouds (format v0.7): reads DATA ascii, binary and
// binary_compressed (LZF, decoded here), with float32/float64 x y z; an
// "intensity" field of any numeric type is kept, every other field is skipped.
// VIEWPOINT is parsed but not applied: points are returned as stored.
// Writes DATA binary with float32 fields.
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

/// Decodes an LZF stream (liblzf's format, as PCD's binary_compressed uses):
/// a control byte c < 32 starts a run of c+1 literal bytes; otherwise the top
/// three bits give a length (7 means "add the next byte"), the low five bits
/// and the next byte an offset back into the output, and length+2 bytes are
/// copied from there. Every read and write is bounds-checked; the output must
/// come out exactly `out.size()` bytes long.
inline void lzf_decompress(const unsigned char* in, std::size_t in_size, std::vector<unsigned char>& out,
                           const std::string& name) {
  auto fail = [&](const std::string& what, std::size_t at) {
    throw format_error(name + ": corrupt binary_compressed data at compressed byte " + std::to_string(at) + ": " +
                       what);
  };
  std::size_t ip = 0;
  std::size_t op = 0;
  const std::size_t out_size = out.size();
  while (ip < in_size) {
    const std::size_t ctrl_at = ip;
    const unsigned c = in[ip++];
    if (c < 32) {
      const std::size_t run = c + 1u;
      if (in_size - ip < run) fail("literal run of " + std::to_string(run) + " bytes passes the end of the input", ctrl_at);
      if (out_size - op < run) fail("literal run overflows the declared uncompressed size", ctrl_at);
      for (std::size_t k = 0; k < run; ++k) out[op + k] = in[ip + k];
      ip += run;
      op += run;
      continue;
    }
    std::size_t length = c >> 5;
    if (length == 7) {
      if (ip >= in_size) fail("back-reference length byte missing", ctrl_at);
      length += in[ip++];
    }
    if (ip >= in_size) fail("back-reference offset byte missing", ctrl_at);
    const std::size_t distance = ((static_cast<std::size_t>(c & 0x1f) << 8) | in[ip++]) + 1;
    length += 2;
    if (distance > op) fail("back-reference points before the start of the output", ctrl_at);
    if (out_size - op < length) fail("back-reference overflows the declared uncompressed size", ctrl_at);
    // Byte by byte: source and destination may overlap (run-length repeats).
    for (std::size_t k = 0; k < length; ++k) out[op + k] = out[op - distance + k];
    op += length;
  }
  if (op != out_size) {
    throw format_error(name + ": binary_compressed data: expected " + std::to_string(out_size) +
                       " uncompressed bytes, found " + std::to_string(op));
  }
}

struct PcdField {
  std::string name;
  std::uint64_t size = 4;
  char type = 'F';
  std::uint64_t count = 1;
  std::uint64_t offset = 0;  // byte offset inside one point (binary), or first token index (ascii)
};

enum class PcdData { ascii, binary, binary_compressed };

struct PcdHeader {
  std::vector<PcdField> fields;
  std::uint64_t width = 0, height = 0, points = 0;
  std::uint64_t point_bytes = 0;   // bytes of one point in binary layout
  std::uint64_t point_values = 0;  // values (tokens) of one point in ascii layout
  PcdData data = PcdData::ascii;
  std::size_t data_offset = 0;
  std::size_t header_lines = 0;
};

inline double pcd_load(const PcdField& f, const unsigned char* p) {
  if (f.type == 'F') return f.size == 4 ? static_cast<double>(load_le<float>(p)) : load_le<double>(p);
  if (f.type == 'I') {
    switch (f.size) {
      case 1: return load_le<std::int8_t>(p);
      case 2: return load_le<std::int16_t>(p);
      case 4: return load_le<std::int32_t>(p);
      default: return static_cast<double>(load_le<std::int64_t>(p));
    }
  }
  switch (f.size) {
    case 1: return load_le<std::uint8_t>(p);
    case 2: return load_le<std::uint16_t>(p);
    case 4: return load_le<std::uint32_t>(p);
    default: return static_cast<double>(load_le<std::uint64_t>(p));
  }
}

inline PcdHeader parse_pcd_header(const char* data, std::size_t size, const std::string& name) {
  if (size == 0) throw format_error(name + ": empty file, expected a PCD header");
  PcdHeader h;
  LineReader lines(data, size);
  Line line{};
  auto fail = [&](const std::string& what) {
    throw format_error(name + ": header line " + std::to_string(line.number) + ": " + what);
  };
  bool seen_fields = false, seen_size = false, seen_type = false, seen_count = false;
  bool seen_width = false, seen_height = false, seen_points = false, seen_data = false;
  std::vector<Token> sizes, types, counts;
  auto read_uint = [&](Tokenizer& tok, const char* field) {
    const Token t = tok.next();
    std::uint64_t v = 0;
    if (!parse_uint(t.data, t.size, v)) {
      fail(std::string("field '") + field + "': expected a non-negative integer, found " + quote(t.data, t.size));
    }
    if (!tok.at_end()) fail(std::string("field '") + field + "': expected one value");
    return v;
  };
  auto rest = [&](Tokenizer& tok) {
    std::vector<Token> out;
    for (Token t = tok.next(); !t.empty(); t = tok.next()) out.push_back(t);
    return out;
  };
  while (!seen_data && lines.next(line)) {
    Tokenizer tok(line.data, line.size, line.number);
    const Token keyword = tok.next();
    if (keyword.empty() || keyword.data[0] == '#') continue;
    auto once = [&](bool& seen) {
      if (seen) fail("field '" + keyword.str() + "' given twice");
      seen = true;
    };
    if (keyword.equals("VERSION")) {
      continue;
    } else if (keyword.equals("FIELDS")) {
      once(seen_fields);
      for (const Token& t : rest(tok)) {
        PcdField f;
        f.name = t.str();
        h.fields.push_back(f);
      }
      if (h.fields.empty()) fail("field 'FIELDS': expected at least one name");
    } else if (keyword.equals("SIZE")) {
      once(seen_size);
      sizes = rest(tok);
    } else if (keyword.equals("TYPE")) {
      once(seen_type);
      types = rest(tok);
    } else if (keyword.equals("COUNT")) {
      once(seen_count);
      counts = rest(tok);
    } else if (keyword.equals("WIDTH")) {
      once(seen_width);
      h.width = read_uint(tok, "WIDTH");
    } else if (keyword.equals("HEIGHT")) {
      once(seen_height);
      h.height = read_uint(tok, "HEIGHT");
    } else if (keyword.equals("POINTS")) {
      once(seen_points);
      h.points = read_uint(tok, "POINTS");
    } else if (keyword.equals("VIEWPOINT")) {
      const std::vector<Token> v = rest(tok);
      double unused = 0.0;
      if (v.size() != 7) fail("field 'VIEWPOINT': expected 7 numbers, found " + std::to_string(v.size()));
      for (const Token& t : v) {
        if (!parse_real(t.data, t.size, unused)) fail("field 'VIEWPOINT': expected a number, found " + quote(t.str()));
      }
    } else if (keyword.equals("DATA")) {
      seen_data = true;
      const Token kind = tok.next();
      if (kind.equals("ascii")) {
        h.data = PcdData::ascii;
      } else if (kind.equals("binary")) {
        h.data = PcdData::binary;
      } else if (kind.equals("binary_compressed")) {
        h.data = PcdData::binary_compressed;
      } else {
        fail("field 'DATA': expected ascii, binary or binary_compressed, found " + quote(kind.str()));
      }
      if (!tok.at_end()) fail("field 'DATA': expected one value");
    } else {
      fail("expected a PCD header field (VERSION FIELDS SIZE TYPE COUNT WIDTH HEIGHT VIEWPOINT POINTS DATA), found " +
           quote(keyword.str()));
    }
  }
  if (!seen_data) throw format_error(name + ": header has no 'DATA' line");
  if (!seen_fields) throw format_error(name + ": header has no 'FIELDS' line");
  if (!seen_size || !seen_type) throw format_error(name + ": header needs both 'SIZE' and 'TYPE' lines");
  if (!seen_width) throw format_error(name + ": header has no 'WIDTH' line");
  const std::size_t n = h.fields.size();
  auto same_length = [&](const std::vector<Token>& v, const char* field) {
    if (v.size() != n) {
      throw format_error(name + ": field '" + field + "': expected " + std::to_string(n) +
                         " values (one per FIELDS entry), found " + std::to_string(v.size()));
    }
  };
  same_length(sizes, "SIZE");
  same_length(types, "TYPE");
  if (seen_count) same_length(counts, "COUNT");
  constexpr std::uint64_t kLimit = std::uint64_t(1) << 40;  // no sane point is a terabyte
  for (std::size_t i = 0; i < n; ++i) {
    PcdField& f = h.fields[i];
    if (!parse_uint(sizes[i].data, sizes[i].size, f.size) || !(f.size == 1 || f.size == 2 || f.size == 4 || f.size == 8)) {
      throw format_error(name + ": field 'SIZE' of '" + f.name + "': expected 1, 2, 4 or 8, found " + quote(sizes[i].str()));
    }
    if (!(types[i].size == 1 && (types[i].data[0] == 'F' || types[i].data[0] == 'I' || types[i].data[0] == 'U'))) {
      throw format_error(name + ": field 'TYPE' of '" + f.name + "': expected F, I or U, found " + quote(types[i].str()));
    }
    f.type = types[i].data[0];
    if (f.type == 'F' && f.size != 4 && f.size != 8) {
      throw format_error(name + ": field '" + f.name + "': type F needs SIZE 4 or 8, found " + std::to_string(f.size));
    }
    if (seen_count && (!parse_uint(counts[i].data, counts[i].size, f.count) || f.count == 0 || f.count > kLimit)) {
      throw format_error(name + ": field 'COUNT' of '" + f.name + "': expected a positive integer, found " +
                         quote(counts[i].str()));
    }
    f.offset = h.data == PcdData::ascii ? h.point_values : h.point_bytes;
    h.point_values += f.count;
    h.point_bytes += f.count * f.size;
    if (h.point_bytes > kLimit) throw format_error(name + ": fields declare more than 2^40 bytes per point");
  }
  if (!seen_height) h.height = 1;
  std::uint64_t wh = 0;
  if (!checked_mul(h.width, h.height, kMaxPoints, wh)) {
    throw format_error(name + ": WIDTH x HEIGHT (" + std::to_string(h.width) + " x " + std::to_string(h.height) +
                       ") exceeds " + std::to_string(kMaxPoints) + " points");
  }
  if (!seen_points) h.points = wh;
  if (h.points != wh) {
    throw format_error(name + ": field 'POINTS': expected WIDTH x HEIGHT = " + std::to_string(wh) + ", found " +
                       std::to_string(h.points));
  }
  h.data_offset = lines.position();
  h.header_lines = line.number;
  return h;
}

}  // namespace detail

/// Parses a PCD image held in memory; `name` is used in error messages.
/// format_error for a malformed or inconsistent header, x y z missing or not
/// float/double, truncated or corrupt data, no points, or NaN/Inf values
/// (unless `policy` is NonFinite::drop or drop_where_allowed: PCD allows
/// invalid points, e.g. the NaN padding of organized clouds). ASCII data must
/// hold one point per line with exactly the declared number of values.
inline Scan parse_pcd(const char* data, std::size_t size, const std::string& name,
                      NonFinite policy = NonFinite::reject) {
  using namespace detail;
  const PcdHeader h = parse_pcd_header(data, size, name);
  const char* slot_names[4] = {"x", "y", "z", "intensity"};
  const PcdField* slots[4] = {nullptr, nullptr, nullptr, nullptr};
  for (const PcdField& f : h.fields) {
    for (int s = 0; s < 4; ++s) {
      if (f.name != slot_names[s]) continue;
      if (slots[s] != nullptr) throw format_error(name + ": field '" + f.name + "' appears twice in FIELDS");
      if (s < 3 && (f.type != 'F' || f.count != 1)) {
        throw format_error(name + ": field '" + f.name + "': expected TYPE F (float or double) with COUNT 1");
      }
      if (s == 3 && f.count != 1) continue;  // a multi-valued "intensity" is skipped like any other field
      slots[s] = &f;
    }
  }
  for (int s = 0; s < 3; ++s) {
    if (slots[s] == nullptr) throw format_error(name + ": FIELDS: expected a field '" + slot_names[s] + "', found none");
  }
  const bool has_intensity = slots[3] != nullptr;
  // PCD may hold invalid points (NaN), as PCL writes organized clouds.
  const NonFinite point_policy = policy == NonFinite::drop_where_allowed ? NonFinite::drop : policy;
  if (h.points == 0) throw format_error(name + ": expected at least one point, found POINTS 0");
  const std::size_t n = static_cast<std::size_t>(h.points);
  const unsigned char* bytes = reinterpret_cast<const unsigned char*>(data) + h.data_offset;
  const std::size_t remaining = size - h.data_offset;

  if (h.data == PcdData::ascii) {
    // k values need at least 2k-1 bytes; prove it before allocating.
    std::uint64_t values = 0;
    if (!checked_mul(h.points, h.point_values, (std::uint64_t(remaining) + 1) / 2, values)) {
      throw format_error(name + ": truncated data: header declares " + std::to_string(h.points) + " points of " +
                         std::to_string(h.point_values) + " values but only " + std::to_string(remaining) +
                         " bytes of data follow");
    }
    ScanBuilder builder(name, n, has_intensity, point_policy);
    Tokenizer tok(data + h.data_offset, remaining, h.header_lines + 1);
    double v[4] = {0, 0, 0, 0};
    // One point per line with exactly point_values values: a short or long
    // row is an error, never a shift of every later point.
    const auto row_error = [&](std::size_t i, std::size_t line, const std::string& found) {
      throw format_error(name + ": line " + std::to_string(line) + ": point " + std::to_string(i) + ": expected " +
                         std::to_string(h.point_values) + " values (one per FIELDS entry and COUNT), found " + found);
    };
    for (std::size_t i = 0; i < n; ++i) {
      std::uint64_t read = 0;
      std::size_t row_line = 0;
      for (const PcdField& f : h.fields) {
        int slot = -1;
        for (int s = 0; s < 4; ++s) slot = slots[s] == &f ? s : slot;
        for (std::uint64_t c = 0; c < f.count; ++c) {
          const Token t = read == 0 ? tok.next() : tok.next_on_line();
          double value = 0.0;
          if (t.empty() && read == 0) {
            throw format_error(name + ": truncated data: point " + std::to_string(i) + ", field '" + f.name +
                               "': expected a number, found end of file");
          }
          if (read == 0) row_line = t.line;
          if (t.empty()) row_error(i, row_line, std::to_string(read));
          ++read;
          if (!parse_real(t.data, t.size, value)) {
            throw format_error(name + ": line " + std::to_string(t.line) + ": point " + std::to_string(i) +
                               ", field '" + f.name + "': expected a number, found " + quote(t.data, t.size));
          }
          if (slot >= 0) v[slot] = value;
        }
      }
      if (!tok.line_ended()) row_error(i, row_line, "more (next: " + quote(tok.next_on_line().str()) + ")");
      tok.skip_line();
      builder.add(i, v[0], v[1], v[2], v[3]);
    }
    return builder.finish();
  }

  // Binary layouts: array of structs (binary) or struct of arrays (compressed).
  std::uint64_t total = 0;
  if (!checked_mul(h.points, h.point_bytes, std::uint64_t(1) << 62, total)) {
    throw format_error(name + ": header declares more point data than any file can hold");
  }
  const unsigned char* body = bytes;
  std::vector<unsigned char> decompressed;
  if (h.data == PcdData::binary) {
    if (total > remaining) {
      throw format_error(name + ": truncated data: header declares " + std::to_string(h.points) + " points of " +
                         std::to_string(h.point_bytes) + " bytes (" + std::to_string(total) + " bytes) but only " +
                         std::to_string(remaining) + " bytes follow");
    }
  } else {
    if (remaining < 8) {
      throw format_error(name + ": truncated data: expected the 8-byte binary_compressed size header, found " +
                         std::to_string(remaining) + " bytes");
    }
    const std::uint64_t compressed = load_le<std::uint32_t>(bytes);
    const std::uint64_t uncompressed = load_le<std::uint32_t>(bytes + 4);
    if (compressed > remaining - 8) {
      throw format_error(name + ": truncated data: binary_compressed header declares " + std::to_string(compressed) +
                         " compressed bytes but only " + std::to_string(remaining - 8) + " follow");
    }
    if (uncompressed != total) {
      throw format_error(name + ": binary_compressed header: expected an uncompressed size of " +
                         std::to_string(total) + " bytes (POINTS x point size), found " + std::to_string(uncompressed));
    }
    // LZF expands at most 88-fold (3 input bytes give at most 264 output bytes).
    if (uncompressed > compressed * 88) {
      throw format_error(name + ": binary_compressed header: " + std::to_string(compressed) +
                         " compressed bytes cannot expand to " + std::to_string(uncompressed));
    }
    decompressed.resize(static_cast<std::size_t>(uncompressed));
    lzf_decompress(bytes + 8, static_cast<std::size_t>(compressed), decompressed, name);
    body = decompressed.data();
  }
  ScanBuilder builder(name, n, has_intensity, point_policy);
  // Per slot: where point 0's value is and the stride between points.
  std::uint64_t base[4] = {0, 0, 0, 0}, stride[4] = {0, 0, 0, 0};
  for (int s = 0; s < 4; ++s) {
    if (slots[s] == nullptr) continue;
    if (h.data == PcdData::binary) {
      base[s] = slots[s]->offset;
      stride[s] = h.point_bytes;
    } else {
      base[s] = slots[s]->offset * h.points;  // fields before it hold points x their bytes each
      stride[s] = slots[s]->size * slots[s]->count;
    }
  }
  double v[4] = {0, 0, 0, 0};
  for (std::size_t i = 0; i < n; ++i) {
    for (int s = 0; s < 4; ++s) {
      if (slots[s] != nullptr) v[s] = pcd_load(*slots[s], body + base[s] + i * stride[s]);
    }
    builder.add(i, v[0], v[1], v[2], v[3]);
  }
  return builder.finish();
}

/// Reads a PCD file; io_error when it cannot be read, format_error as parse_pcd.
inline Scan read_pcd(const std::string& path, NonFinite policy = NonFinite::reject) {
  const std::string bytes = detail::read_file_bytes(path);
  return parse_pcd(bytes.data(), bytes.size(), path, policy);
}

/// Encodes a cloud as a DATA binary PCD (float32 x y z, plus intensity when given).
inline std::string encode_pcd(const Points3f& xyz, const Eigen::VectorXf* intensity = nullptr,
                              const std::string& name = "pcd") {
  detail::check_writable(name, xyz, intensity);
  const bool with_i = intensity != nullptr;
  const std::string n = std::to_string(xyz.cols());
  std::string out = "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n";
  out += with_i ? "FIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
                : "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n";
  out += "WIDTH " + n + "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " + n + "\nDATA binary\n";
  out.reserve(out.size() + static_cast<std::size_t>(xyz.cols()) * (with_i ? 16 : 12));
  for (Eigen::Index i = 0; i < xyz.cols(); ++i) {
    for (int k = 0; k < 3; ++k) detail::store_le<float>(out, xyz(k, i));
    if (with_i) detail::store_le<float>(out, (*intensity)(i));
  }
  return out;
}

/// Writes a DATA binary PCD file. invalid_argument for an empty or non-finite
/// cloud or a mismatched intensity size; io_error on write failure.
inline void write_pcd(const std::string& path, const Points3f& xyz, const Eigen::VectorXf* intensity = nullptr) {
  detail::write_file_bytes(path, encode_pcd(xyz, intensity, path));
}

}  // namespace io
}  // namespace eadreg
