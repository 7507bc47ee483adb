#pragma once
// Shared pieces of the file readers: whole-file reads, strict number parsing
// (locale independent, overflow checked), a whitespace tokenizer that keeps
// line numbers for error messages, little-endian loads, and overflow-safe
// size arithmetic. Everything here is internal (namespace io::detail).
#include <cerrno>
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
/// file; `drop` removes those points in any format and counts them in
/// Scan::dropped_non_finite; `drop_where_allowed` drops them only where the
/// format allows invalid points (PCD: PCL writes NaN for the missing returns
/// of organized clouds, is_dense false) and rejects them in .bin and PLY.
enum class NonFinite { reject, drop, drop_where_allowed };

namespace detail {

/// The OS's reason for the last failed call (errno), for error messages.
inline std::string os_reason() {
  const int e = errno;
  return e != 0 ? std::string(std::strerror(e)) : std::string("unknown error");
}

/// What a non-regular file is, for error messages.
inline std::string file_kind(std::filesystem::file_type type) {
  switch (type) {
    case std::filesystem::file_type::directory: return "a directory";
    case std::filesystem::file_type::character: return "a character device";
    case std::filesystem::file_type::block: return "a block device";
    case std::filesystem::file_type::fifo: return "a FIFO (named pipe)";
    case std::filesystem::file_type::socket: return "a socket";
    default: return "not a regular file";
  }
}

/// Reads a whole regular file (symlinks followed) into memory. io_error
/// naming the path when it is missing, not a regular file (a directory, a
/// device such as /dev/zero, a FIFO: these are never opened, so nothing
/// blocks or reads without end), or cannot be read. At most the size the
/// file system reports is read.
inline std::string read_file_bytes(const std::string& path) {
  std::error_code ec;
  const std::filesystem::file_status status = std::filesystem::status(path, ec);
  if (status.type() == std::filesystem::file_type::not_found) {
    throw io_error(path + ": cannot open file for reading: No such file or directory");
  }
  if (ec) throw io_error(path + ": cannot open file for reading: " + ec.message());
  if (!std::filesystem::is_regular_file(status)) {
    throw io_error(path + ": is " + file_kind(status.type()) + ", expected a regular file");
  }
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  if (ec) throw io_error(path + ": cannot determine file size: " + ec.message());
  std::string bytes;
  if (size > bytes.max_size()) throw io_error(path + ": file too large to read into memory");
  errno = 0;
  std::ifstream in(path, std::ios::binary);
  if (!in) throw io_error(path + ": cannot open file for reading: " + os_reason());
  bytes.resize(static_cast<std::size_t>(size));
  if (size > 0 && !in.read(&bytes[0], static_cast<std::streamsize>(size))) {
    // Shrunk since file_size (or a read error): what was read is not the file.
    throw io_error(path + ": read failed after " + std::to_string(in.gcount()) + " of " + std::to_string(size) +
                   " bytes" + (in.bad() ? ": " + os_reason() : std::string(" (the file shrank while read)")));
  }
  return bytes;
}

/// Writes bytes to a file, replacing it; io_error with the OS's reason on any
/// failure (open, write, flush or close).
inline void write_file_bytes(const std::string& path, const std::string& bytes) {
  errno = 0;
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw io_error(path + ": cannot open file for writing: " + os_reason());
  errno = 0;
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  out.flush();
  if (!out) throw io_error(path + ": write failed: " + os_reason());
  out.close();
  if (!out) throw io_error(path + ": write failed on close: " + os_reason());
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

/// The bytes of a regular file (for formats read elsewhere, e.g. weights);
/// io_error naming the path otherwise (detail::read_file_bytes).
inline std::string read_regular_file(const std::string& path) { return detail::read_file_bytes(path); }

}  // namespace io
}  // namespace eadreg
