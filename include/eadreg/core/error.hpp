#pragma once
// Exceptions thrown by eadreg. Misuse and bad files throw; a registration that
// runs but cannot be trusted returns a status instead (see pipeline/result.hpp).
#include <stdexcept>
#include <string>

namespace eadreg {

/// Base of every exception eadreg throws.
class error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A caller passed arguments that violate a documented precondition
/// (empty cloud, NaN coordinates, mismatched sizes, bad parameter).
class invalid_argument : public error {
 public:
  using error::error;
};

/// A file could not be opened, read or written.
class io_error : public error {
 public:
  using error::error;
};

/// A file was read but its contents are malformed: the message names the
/// file, the field, what was expected and what was found.
class format_error : public error {
 public:
  using error::error;
};

}  // namespace eadreg
