#pragma once
// A progress bar on stderr: pairs done, rate and ETA. Redrawn in place on a
// terminal; one line per 10% otherwise, so logs stay short.
#include <chrono>
#include <cstdio>

#include <unistd.h>

namespace eadreg::cli {

class Progress {
 public:
  explicit Progress(std::size_t total) : total_(total), tty_(isatty(fileno(stderr)) != 0), start_(clock::now()) {}

  void advance() {
    ++done_;
    const double elapsed = std::chrono::duration<double>(clock::now() - start_).count();
    const double rate = elapsed > 0 ? static_cast<double>(done_) / elapsed : 0.0;
    const double eta = rate > 0 ? static_cast<double>(total_ - done_) / rate : 0.0;
    const std::size_t decile = total_ ? done_ * 10 / total_ : 10;
    if (!tty_ && decile == last_decile_ && done_ != total_) return;
    last_decile_ = decile;
    constexpr int width = 30;
    const int filled = total_ ? static_cast<int>(width * done_ / total_) : width;
    std::fprintf(stderr, "%s[", tty_ ? "\r" : "");
    for (int i = 0; i < width; ++i) std::fputc(i < filled ? '#' : '.', stderr);
    std::fprintf(stderr, "] %zu/%zu pairs, %.2f pairs/s, ETA %.0f s%s", done_, total_, rate, eta, tty_ ? "" : "\n");
    std::fflush(stderr);
  }
  void finish() {
    if (tty_) std::fputc('\n', stderr);
  }

 private:
  using clock = std::chrono::steady_clock;
  std::size_t total_, done_ = 0, last_decile_ = 0;
  bool tty_;
  clock::time_point start_;
};

}  // namespace eadreg::cli
