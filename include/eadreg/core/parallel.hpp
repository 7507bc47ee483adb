#pragma once
// A loop over independent items on OpenMP threads. Each caller writes item
// i's result to its own slot and combines the slots in index order
// afterwards, so the answer does not depend on the thread count.
#include <cstddef>
#include <exception>

namespace eadreg {

/// Runs body(i) for i in [0, count) on up to `threads` threads (one without
/// OpenMP). An exception must not leave an OpenMP region (std::terminate):
/// the one of the lowest item is kept and rethrown after the loop, as a
/// serial loop would have thrown it.
template <class Body>
void parallel_for(int threads, std::ptrdiff_t count, Body&& body) {
  if (threads <= 1 || count <= 1) {
    for (std::ptrdiff_t i = 0; i < count; ++i) body(i);
    return;
  }
  std::exception_ptr failed;
  std::ptrdiff_t failed_item = count;
#if defined(_OPENMP)
#pragma omp parallel for num_threads(threads) schedule(dynamic, 1)
#endif
  for (std::ptrdiff_t i = 0; i < count; ++i) {
    try {
      body(i);
    } catch (...) {
#if defined(_OPENMP)
#pragma omp critical(eadreg_parallel_for_failure)
#endif
      if (i < failed_item) {
        failed_item = i;
        failed = std::current_exception();
      }
    }
  }
  if (failed) std::rethrow_exception(failed);
}

}  // namespace eadreg
