// A counting allocator: linking stereodist_counting_allocator replaces malloc, calloc,
// realloc, posix_memalign, aligned_alloc and memalign for the whole program (operator new and
// OpenCV's cv::fastMalloc end in them), each call counted once; glibc's own entry points do the
// work. Under ASan or TSan, whose runtimes own malloc, nothing is replaced or counted.
#pragma once

#include <cstdint>

namespace stereodist::testing {

// False in a sanitizer build, where the counts stay 0.
bool CountingAllocatorActive();
// Allocations so far on any thread, and on the calling thread.
uint64_t ProcessAllocations();
uint64_t ThreadAllocations();

// Allocations on the calling thread while `f` runs.
template <typename F>
uint64_t CountAllocations(F&& f) {
  const uint64_t before = ThreadAllocations();
  f();
  return ThreadAllocations() - before;
}

}  // namespace stereodist::testing
