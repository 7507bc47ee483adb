#pragma once
// Shared pieces of the file readers: whole-file reads, strict number parsing
// (locale independent, overflow checked), a whitespace tokenizer that keeps
// line numbers for error messages, little-endian loads, and overflow-safe
// size arithmetic. Everything here is internal (namespace io::detail).
#include <charconv>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <system_error>
#include <type_traits>

#include "eadreg/core/error.hpp"

namespace eadreg {
namespace io {

/// What a reader does with a point whose coordinates are NaN or infinite.
/// Registration must never see such points, so the default is to reject the
/// file; `drop` removes those points (e.g. the NaN padding of organized PCDs)
/// and counts them in Scan::dropped_non_finite.
enum class NonFinite { reject, drop };

namespace detail {

/// Reads a whole file into memory; io_error when it cannot be opened or read
/// (a directory, say). Regular files are read in one go; others (pipes) in chunks.
inline std::string read_file_bytes(const std::string& path) {
  std::error_code ec;
  const std::filesystem::file_status status = std::filesystem::status(path, ec);
  if (std::filesystem::is_directory(status)) throw io_error(path + ": is a directory, expected a file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw io_error(path + ": cannot open file for reading");
  std::string bytes;
  if (std::filesystem::is_regular_file(status)) {
    const std::uintmax_t size = std::filesystem::file_size(path, ec);
    if (ec) throw io_error(path + ": cannot determine file size: " + ec.message());
    if (size > bytes.max_size()) throw io_error(path + ": file too large to read into memory");
    bytes.resize(static_cast<std::size_t>(size));
    if (size > 0 && !in.read(&bytes[0], static_cast<std::streamsize>(size))) throw io_error(path + ": read failed");
    return bytes;
  }
  char chunk[65536];
  while (in.read(chunk, sizeof(chunk)) || in.gcount() > 0) bytes.append(chunk, static_cast<std::size_t>(in.gcount()));
  if (in.bad()) throw io_error(path + ": read failed");
  return bytes;
}

/// Writes bytes to a file, replacing it; io_error on any failure.
inline void write_file_bytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw io_error(path + ": cannot open file for writing");
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  out.flush();
  if (!out) throw io_error(path + ": write failed");
}

/// Shows a token in an error message, shortened and with control bytes escaped
/// (fuzzed or binary input must not produce megabyte-long messages).
inline std::string quote(const char* data, std::size_t size) {
  constexpr std::size_t kMax = 40;
  std::string out = "'";
  for (std::size_t i = 0; i < size && i < kMax; ++i) {
    const unsigned char c = static_cast<unsigned char>(data[i]);
    if (c >= 32 && c < 127) {
      out += static_cast<char>(c);
    } else {
      static const char* hex = "0123456789abcdef";
      out += "\\x";
      out += hex[c >> 4];
      out += hex[c & 15];
    }
  }
  if (size > kMax) out += "...";
  return out + "'";
}
inline std::string quote(const std::string& s) { return quote(s.data(), s.size()); }

/// A non-owning view of one whitespace-free token and the line it is on.
struct Token {
  const char* data = nullptr;
  std::size_t size = 0;
  std::size_t line = 0;
  bool empty() const { return size == 0; }
  std::string str() const { return std::string(data, size); }
  bool equals(const char* s) const {
    const std::size_t n = std::strlen(s);
    return n == size && std::memcmp(data, s, n) == 0;
  }
};

inline bool is_space(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\v' || c == '\f';
}

/// Parses a floating-point token strictly: the whole token must be a number
/// (an optional leading '+' is allowed). Returns false on garbage or overflow.
template <typename Real>
bool parse_real(const char* data, std::size_t size, Real& value) {
  if (size > 0 && data[0] == '+') {
    ++data;
    --size;
    if (size > 0 && (data[0] == '-' || data[0] == '+')) return false;
  }
  if (size == 0) return false;
  const auto result = std::from_chars(data, data + size, value);
  return result.ec == std::errc() && result.ptr == data + size;
}

/// Parses a non-negative decimal integer strictly; false on garbage or overflow.
inline bool parse_uint(const char* data, std::size_t size, std::uint64_t& value) {
  if (size > 0 && data[0] == '+') {
    ++data;
    --size;
  }
  if (size == 0 || data[0] < '0' || data[0] > '9') return false;
  const auto result = std::from_chars(data, data + size, value);
  return result.ec == std::errc() && result.ptr == data + size;
}

/// Splits a buffer into whitespace-separated tokens, tracking line numbers.
class Tokenizer {
 public:
  Tokenizer(const char* data, std::size_t size, std::size_t first_line = 1)
      : data_(data), size_(size), line_(first_line) {}

  /// Next token anywhere ahead (crossing newlines); empty at end of input.
  Token next() {
    skip_space(true);
    return take();
  }

  /// Next token on the current line; empty when the line has ended.
  Token next_on_line() {
    skip_space(false);
    if (pos_ < size_ && (data_[pos_] == '\n' || data_[pos_] == '\r')) return Token{nullptr, 0, line_};
    return take();
  }

  /// Moves past the end of the current line (and its newline).
  void skip_line() {
    while (pos_ < size_ && data_[pos_] != '\n') ++pos_;
    if (pos_ < size_) {
      ++pos_;
      ++line_;
    }
  }

  /// True when nothing but whitespace remains.
  bool at_end() {
    skip_space(true);
    return pos_ >= size_;
  }

  /// True when nothing but spaces remain on the current line.
  bool line_ended() {
    skip_space(false);
    return pos_ >= size_ || data_[pos_] == '\n' || data_[pos_] == '\r';
  }

  std::size_t line() const { return line_; }
  std::size_t position() const { return pos_; }
  std::size_t remaining() const { return size_ - pos_; }

 private:
  void skip_space(bool cross_lines) {
    while (pos_ < size_ && is_space(data_[pos_])) {
      if (data_[pos_] == '\n') {
        if (!cross_lines) return;
        ++line_;
      } else if (data_[pos_] == '\r' && !cross_lines) {
        return;
      }
      ++pos_;
    }
  }
  Token take() {
    const std::size_t start = pos_;
    while (pos_ < size_ && !is_space(data_[pos_])) ++pos_;
    return Token{data_ + start, pos_ - start, line_};
  }

  const char* data_;
  std::size_t size_;
  std::size_t pos_ = 0;
  std::size_t line_;
};

/// One line of a text file, without its newline (and without a trailing '\r').
struct Line {
  const char* data;
  std::size_t size;
  std::size_t number;
};

/// Iterates over the lines of a buffer.
class LineReader {
 public:
  LineReader(const char* data, std::size_t size) : data_(data), size_(size) {}
  bool next(Line& line) {
    if (pos_ >= size_) return false;
    const std::size_t start = pos_;
    while (pos_ < size_ && data_[pos_] != '\n') ++pos_;
    std::size_t end = pos_;
    if (pos_ < size_) ++pos_;  // the newline
    if (end > start && data_[end - 1] == '\r') --end;
    line = Line{data_ + start, end - start, ++number_};
    return true;
  }
  /// Byte offset just after the last line returned.
  std::size_t position() const { return pos_; }

 private:
  const char* data_;
  std::size_t size_;
  std::size_t pos_ = 0;
  std::size_t number_ = 0;
};

/// a * b when it fits in `limit`; false otherwise (no overflow possible).
inline bool checked_mul(std::uint64_t a, std::uint64_t b, std::uint64_t limit, std::uint64_t& out) {
  if (a != 0 && b > limit / a) return false;
  out = a * b;
  return out <= limit;
}

/// Loads a little-endian scalar from unaligned bytes, independent of the host.
template <typename T>
T load_le(const unsigned char* p) {
  static_assert(std::is_arithmetic<T>::value, "scalar types only");
  using Bits = std::conditional_t<sizeof(T) == 1, std::uint8_t,
               std::conditional_t<sizeof(T) == 2, std::uint16_t,
               std::conditional_t<sizeof(T) == 4, std::uint32_t, std::uint64_t>>>;
  Bits bits = 0;
  for (std::size_t i = 0; i < sizeof(T); ++i) bits |= static_cast<Bits>(static_cast<Bits>(p[i]) << (8 * i));
  T value;
  std::memcpy(&value, &bits, sizeof(T));
  return value;
}

/// Appends a scalar to a byte string in little-endian order.
template <typename T>
void store_le(std::string& out, T value) {
  static_assert(std::is_arithmetic<T>::value, "scalar types only");
  using Bits = std::conditional_t<sizeof(T) == 1, std::uint8_t,
               std::conditional_t<sizeof(T) == 2, std::uint16_t,
               std::conditional_t<sizeof(T) == 4, std::uint32_t, std::uint64_t>>>;
  Bits bits;
  std::memcpy(&bits, &value, sizeof(T));
  for (std::size_t i = 0; i < sizeof(T); ++i) out += static_cast<char>((bits >> (8 * i)) & 0xff);
}

/// Largest point count a reader accepts; keeps Eigen's signed indices safe.
constexpr std::uint64_t kMaxPoints = static_cast<std::uint64_t>(std::numeric_limits<int>::max());

}  // namespace detail
}  // namespace io
}  // namespace eadreg
