#pragma once
// Output files and standard output of the CLI: opened before the work,
// written once, every write and the close checked, and a regular file
// replaced only when complete (docs/cli.md "Outputs").
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <system_error>
#include <utility>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <eadreg/core/error.hpp>
#include <eadreg/io/parse_util.hpp>

namespace eadreg::cli {

namespace output_detail {

/// True when standard output was closed at start (`>&-`); see hold_closed_standard_streams.
inline bool& stdout_was_closed() {
  static bool closed = false;
  return closed;
}

/// ".NAME.XXXXXX" beside PATH: a rename within one directory is atomic.
inline std::string temporary_template(const std::string& path) {
  const auto slash = path.find_last_of('/');
  const std::string dir = slash == std::string::npos ? "." : path.substr(0, slash + 1);
  const std::string name = slash == std::string::npos ? path : path.substr(slash + 1);
  return (slash == std::string::npos ? dir + "/" : dir) + "." + name + ".XXXXXX";
}

}  // namespace output_detail

/// Fds 0-2 closed at start are held on /dev/null, so that no output file
/// takes their number (and receives what is printed to stdout); a closed
/// standard output is still reported by finish_stdout.
inline void hold_closed_standard_streams() {
  for (int fd = 0; fd <= 2; ++fd) {
    if (fcntl(fd, F_GETFD) != -1 || errno != EBADF) continue;
    if (fd == 1) output_detail::stdout_was_closed() = true;
    open("/dev/null", fd == 0 ? O_RDONLY : O_WRONLY);  // the lowest free number: fd
  }
}

/// Throws io_error with the OS's reason when standard output could not be
/// written (a full disk, /dev/full, a closed pipe, `>&-`): output is never lost silently.
inline void finish_stdout() {
  errno = 0;
  const bool flushed = std::fflush(stdout) == 0;
  if (output_detail::stdout_was_closed()) errno = EBADF;
  if (!flushed || std::ferror(stdout) || output_detail::stdout_was_closed()) {
    throw io_error("cannot write to standard output: " + io::detail::os_reason());
  }
}

/// An output file opened before the work, so that a bad path fails at once;
/// every write and the close are checked and report the OS's reason. A new
/// file or an existing regular one is written to a temporary file beside it
/// and renamed over it when complete, so that a run killed or failed half-way
/// leaves the previous file whole; anything else (a device such as /dev/full
/// or /dev/null, a FIFO, a symbolic link such as /dev/stdout) is written in place.
class OutputFile {
 public:
  explicit OutputFile(std::string path) : path_(std::move(path)) {
    if (path_.empty()) throw io_error("an output file name is empty");
    struct stat existing {};
    const bool exists = lstat(path_.c_str(), &existing) == 0;
    errno = 0;
    if (exists && !S_ISREG(existing.st_mode)) {
      file_ = std::fopen(path_.c_str(), "w");
    } else {
      temporary_ = output_detail::temporary_template(path_);
      const int fd = mkstemp(temporary_.data());
      if (fd >= 0) {
        // mkstemp's 0600 would replace the file's mode: keep it, or a new file's default.
        const mode_t umask_bits = umask(0);
        umask(umask_bits);
        fchmod(fd, exists ? (existing.st_mode & 07777) : (0666 & ~umask_bits));
        file_ = fdopen(fd, "w");
        if (file_ == nullptr) {
          const int reason = errno;
          close(fd);
          unlink(temporary_.c_str());
          errno = reason;
        }
      }
      if (file_ == nullptr) temporary_.clear();
    }
    if (file_ == nullptr) throw io_error(path_ + ": cannot open for writing: " + io::detail::os_reason());
  }
  OutputFile(const OutputFile&) = delete;
  OutputFile& operator=(const OutputFile&) = delete;
  /// Without a completed write_and_close the temporary file goes; the target is untouched.
  ~OutputFile() {
    if (file_ != nullptr) std::fclose(file_);
    if (!temporary_.empty()) unlink(temporary_.c_str());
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
    if (temporary_.empty()) return;
    errno = 0;
    if (std::rename(temporary_.c_str(), path_.c_str()) != 0) {
      throw io_error(path_ + ": cannot replace it with the new file: " + io::detail::os_reason());
    }
    temporary_.clear();
  }

 private:
  std::string path_;
  std::string temporary_;  ///< the file written, renamed to path_ when complete; empty when in place
  std::FILE* file_ = nullptr;
};

/// Writes a whole output file (OutputFile: in a temporary file, renamed when complete).
inline void write_output_file(const std::string& path, const std::string& bytes) {
  OutputFile(path).write_and_close(bytes);
}

/// Creates DIR and its parents; io_error naming DIR and the reason, e.g. the
/// component that exists but is not a directory.
inline void create_output_directories(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (!ec) return;
  for (std::filesystem::path p = dir; !p.empty(); p = p.parent_path()) {
    std::error_code status_ec;
    const std::filesystem::file_status status = std::filesystem::status(p, status_ec);
    if (std::filesystem::exists(status)) {
      if (!std::filesystem::is_directory(status)) {
        throw io_error(dir + ": cannot create the directory: " + p.string() + ": is not a directory");
      }
      break;
    }
    if (p == p.parent_path()) break;
  }
  throw io_error(dir + ": cannot create the directory: " + ec.message());
}

}  // namespace eadreg::cli
