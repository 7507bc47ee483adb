#pragma once
// A process-wide allocator setting for programs that register scan after
// scan. A registration allocates and frees the same large work buffers
// (network activations, candidate tables; 0.1-2 MB each) every time. glibc
// hands such blocks back to the kernel when they are freed (mmap above its
// threshold, or by trimming the top of the heap), so the next registration
// takes a page fault per 4 KB page and the kernel zeroes it again: measured
// on KITTI 00_eval, one thread, ~25% of a pair's time (docs/pipeline.md).
// The library never changes the allocator by itself; the CLI,
// examples/odometry.cpp and bench_pipeline call this once at start.
#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace eadreg {

/// Keeps freed memory in the process for reuse: blocks up to 32 MB (glibc's
/// largest mmap threshold) come from the heap, and the heap is not trimmed
/// until 1 GB is free at its top, so the resident size stays at its peak (a
/// KITTI registration: ~20 MB). Returns false where it has no effect (not
/// glibc, a sanitizer's allocator, or glibc refused a setting).
inline bool retain_freed_memory() {
#if defined(__GLIBC__)
  const bool mmap_set = mallopt(M_MMAP_THRESHOLD, 32 * 1024 * 1024) == 1;
  const bool trim_set = mallopt(M_TRIM_THRESHOLD, 1024 * 1024 * 1024) == 1;
  return mmap_set && trim_set;
#else
  return false;
#endif
}

}  // namespace eadreg
