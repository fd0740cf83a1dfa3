// Frame-sized image buffers that are reused, not freed: a cv::MatAllocator for the images a
// capture thread makes every frame (the grey image, a deferred YUYV frame's packed rows).
// A daemon that runs for weeks while cameras come and go must not let the heap's high-water
// mark creep up: frames are allocated on the capture threads and freed on whatever thread
// drops them last (the pipeline, a queue dropping the oldest, the pairer), and glibc serves
// blocks of that size from its arenas once one has been freed, where small long-lived
// allocations made in between (a reopen's) can keep them from being reused. The pool's blocks
// are anonymous mappings of their own: a freed block goes back to the pool (up to a cap) and
// the next frame of that size takes it, so after the first frames the capture path allocates
// nothing, and what is above the cap is unmapped at once.
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <mutex>
#include <opencv2/core.hpp>
#include <vector>

namespace stereodist {

struct FramePoolStats {
  uint64_t blocks_mapped = 0;    // blocks created (mmap)
  uint64_t blocks_reused = 0;    // allocations served from the pool
  uint64_t blocks_unmapped = 0;  // freed blocks beyond the cap, given back to the kernel
  size_t bytes_held = 0;         // in blocks now in the pool, unused
  size_t bytes_in_use = 0;       // in blocks now held by images
};

// Thread-safe. Images smaller than `min_block_bytes` are left to OpenCV's own allocator.
// Images allocated here may outlive the pool object only if it is the process-lifetime one
// (Shared()).
class FramePool : public cv::MatAllocator {
 public:
  static constexpr size_t kDefaultMinBlockBytes = 64 * 1024;
  static constexpr size_t kDefaultMaxHeldBytes = 64 * 1024 * 1024;
  static constexpr int kDefaultMaxHeldPerSize = 16;  // or what Reserve() asked, if more

  explicit FramePool(size_t min_block_bytes = kDefaultMinBlockBytes,
                     size_t max_held_bytes = kDefaultMaxHeldBytes,
                     int max_held_per_size = kDefaultMaxHeldPerSize);
  ~FramePool() override;  // unmaps the held blocks; no image of this pool may be alive
  FramePool(const FramePool&) = delete;
  FramePool& operator=(const FramePool&) = delete;

  // The pool the capture path uses; never destroyed (images may be alive at exit).
  static FramePool& Shared();

  FramePoolStats Stats() const;

  // Makes `count` more blocks for images of `image_bytes` exist from now on (mapped and
  // faulted in, kept when freed): a capture that reserves the most frames it can have in
  // flight at once has its memory at its plateau from the start, instead of reaching it at
  // some later rare moment (an unplug while the other camera's frames wait for a partner).
  // Reservations of one size add up. False if the memory cannot be mapped.
  bool Reserve(size_t image_bytes, int count);
  // Takes back what Reserve(image_bytes, count) asked (a source that ends): the blocks beyond
  // the remaining reservations and the caps are unmapped now, those in images when freed.
  void Release(size_t image_bytes, int count);

  // cv::MatAllocator.
  cv::UMatData* allocate(int dims, const int* sizes, int type, void* data, size_t* step,
                         cv::AccessFlag flags, cv::UMatUsageFlags usage) const override;
  bool allocate(cv::UMatData* data, cv::AccessFlag flags, cv::UMatUsageFlags usage) const override;
  void deallocate(cv::UMatData* data) const override;

 private:
  void* Take(size_t bytes) const;
  void Give(void* block, size_t bytes) const;

  const size_t min_block_bytes_;
  const size_t max_held_bytes_;
  const int max_held_per_size_;
  mutable std::mutex mutex_;                           // guards what follows
  mutable std::map<size_t, std::vector<void*>> held_;  // mapped size -> free blocks
  mutable std::map<size_t, int> in_use_;               // mapped size -> blocks in images
  std::map<size_t, int> reserved_;                     // mapped size -> blocks reserved
  mutable FramePoolStats stats_;
};

// `*mat` made rows x cols of `type` with its memory from `pool` (kept if it already is that).
void CreateFromPool(FramePool* pool, int rows, int cols, int type, cv::Mat* mat);

}  // namespace stereodist
