#pragma once
// An output file of the CLI: opened before the work, written once, every
// write and the close checked (docs/robustness.md).
#include <cerrno>
#include <cstdio>
#include <string>
#include <utility>

#include <eadreg/core/error.hpp>
#include <eadreg/io/parse_util.hpp>

namespace eadreg::cli {

/// An output file opened before the work, so that a bad path fails at once;
/// every write and the close are checked and report the OS's reason.
class OutputFile {
 public:
  explicit OutputFile(std::string path) : path_(std::move(path)) {
    errno = 0;
    file_ = std::fopen(path_.c_str(), "w");
    if (file_ == nullptr) throw io_error(path_ + ": cannot open for writing: " + io::detail::os_reason());
  }
  OutputFile(const OutputFile&) = delete;
  OutputFile& operator=(const OutputFile&) = delete;
  ~OutputFile() {
    if (file_ != nullptr) std::fclose(file_);
  }
  void write_and_close(const std::string& text) {
    errno = 0;
    const bool written = std::fwrite(text.data(), 1, text.size(), file_) == text.size();
    const bool flushed = written && std::fflush(file_) == 0;
    const std::string reason = io::detail::os_reason();
    errno = 0;
    const bool closed = std::fclose(file_) == 0;
    file_ = nullptr;
    if (!written || !flushed) throw io_error(path_ + ": write failed: " + reason);
    if (!closed) throw io_error(path_ + ": write failed on close: " + io::detail::os_reason());
  }

 private:
  std::string path_;
  std::FILE* file_ = nullptr;
};

}  // namespace eadreg::cli
