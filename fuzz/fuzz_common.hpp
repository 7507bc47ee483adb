#pragma once
// Shared by the libFuzzer targets: an invariant check that aborts (so that
// libFuzzer records the input), and the rule that eadreg::error is the only
// acceptable outcome of bad input. Anything else escaping (std::bad_alloc,
// std::length_error, ...) is a bug and crashes the target on purpose.
#include <cstdio>
#include <cstdlib>

#include "eadreg/core/error.hpp"
#include "eadreg/io/scan.hpp"

#define EADREG_FUZZ_CHECK(cond)                                               \
  do {                                                                        \
    if (!(cond)) {                                                            \
      std::fprintf(stderr, "invariant failed: %s (%s:%d)\n", #cond, __FILE__, \
                   __LINE__);                                                 \
      std::abort();                                                           \
    }                                                                         \
  } while (0)

/// What every successfully parsed scan must satisfy.
inline void check_scan(const eadreg::io::Scan& scan) {
  EADREG_FUZZ_CHECK(scan.xyz.cols() > 0);
  EADREG_FUZZ_CHECK(scan.xyz.allFinite());
  EADREG_FUZZ_CHECK(scan.intensity.size() == 0 || scan.intensity.size() == scan.xyz.cols());
  EADREG_FUZZ_CHECK(scan.intensity.allFinite());
}
