#include "stereodist/capture/frame_pool.h"

#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>

namespace stereodist {

namespace {

// Tells this pool's blocks from user data and from other allocators' in deallocate().
char kPoolTag;

size_t PageRound(size_t bytes) {
  static const size_t page = static_cast<size_t>(::sysconf(_SC_PAGESIZE));
  return (bytes + page - 1) / page * page;
}

}  // namespace

FramePool::FramePool(size_t min_block_bytes, size_t max_held_bytes, int max_held_per_size)
    : min_block_bytes_(min_block_bytes),
      max_held_bytes_(max_held_bytes),
      max_held_per_size_(max_held_per_size) {}

FramePool::~FramePool() {
  for (auto& [bytes, blocks] : held_) {
    for (void* b : blocks) ::munmap(b, bytes);
  }
}

FramePool& FramePool::Shared() {
  static FramePool* pool = new FramePool();  // never destroyed: images may outlive main()
  return *pool;
}

FramePoolStats FramePool::Stats() const {
  std::lock_guard lock(mutex_);
  return stats_;
}

bool FramePool::Reserve(size_t image_bytes, int count) {
  const size_t bytes = PageRound(image_bytes);
  std::lock_guard lock(mutex_);
  int& reserved = reserved_[bytes];
  reserved += count;
  std::vector<void*>& blocks = held_[bytes];
  while (static_cast<int>(blocks.size()) + in_use_[bytes] < reserved) {
    // MAP_POPULATE: the pages are resident now, not when a frame first touches them.
    void* b = ::mmap(nullptr, bytes, PROT_READ | PROT_WRITE,
                     MAP_PRIVATE | MAP_ANONYMOUS | MAP_POPULATE, -1, 0);
    if (b == MAP_FAILED) return false;
    blocks.push_back(b);
    stats_.bytes_held += bytes;
    ++stats_.blocks_mapped;
  }
  return true;
}

void FramePool::Release(size_t image_bytes, int count) {
  const size_t bytes = PageRound(image_bytes);
  std::vector<void*> unmap;
  {
    std::lock_guard lock(mutex_);
    int& reserved = reserved_[bytes];
    reserved = std::max(0, reserved - count);
    std::vector<void*>& blocks = held_[bytes];
    while (static_cast<int>(blocks.size()) > reserved &&
           (static_cast<int>(blocks.size()) > max_held_per_size_ ||
            stats_.bytes_held > max_held_bytes_)) {
      unmap.push_back(blocks.back());
      blocks.pop_back();
      stats_.bytes_held -= bytes;
      ++stats_.blocks_unmapped;
    }
  }
  for (void* b : unmap) ::munmap(b, bytes);
}

void* FramePool::Take(size_t bytes) const {
  {
    std::lock_guard lock(mutex_);
    auto it = held_.find(bytes);
    if (it != held_.end() && !it->second.empty()) {
      void* b = it->second.back();
      it->second.pop_back();
      stats_.bytes_held -= bytes;
      stats_.bytes_in_use += bytes;
      ++in_use_[bytes];
      ++stats_.blocks_reused;
      return b;
    }
  }
  void* b = ::mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (b == MAP_FAILED) return nullptr;
  std::lock_guard lock(mutex_);
  stats_.bytes_in_use += bytes;
  ++in_use_[bytes];
  ++stats_.blocks_mapped;
  return b;
}

void FramePool::Give(void* block, size_t bytes) const {
  {
    std::lock_guard lock(mutex_);
    stats_.bytes_in_use -= bytes;
    --in_use_[bytes];
    std::vector<void*>& blocks = held_[bytes];
    // Reserved blocks are always kept; beyond them, up to the caps.
    auto r = reserved_.find(bytes);
    const int reserved = r == reserved_.end() ? 0 : r->second;
    const int held = static_cast<int>(blocks.size());
    if (held < reserved ||
        (held < max_held_per_size_ && stats_.bytes_held + bytes <= max_held_bytes_)) {
      blocks.push_back(block);
      stats_.bytes_held += bytes;
      return;
    }
    ++stats_.blocks_unmapped;
  }
  ::munmap(block, bytes);
}

cv::UMatData* FramePool::allocate(int dims, const int* sizes, int type, void* data0, size_t* step,
                                  cv::AccessFlag flags, cv::UMatUsageFlags usage) const {
  // User data: OpenCV's allocator (which keeps the user data's flags and steps) serves it,
  // and its own deallocate() is called later.
  const cv::MatAllocator* std_allocator = cv::Mat::getStdAllocator();
  if (data0) return std_allocator->allocate(dims, sizes, type, data0, step, flags, usage);
  // Continuous rows, the element layout OpenCV's own allocator gives.
  size_t total = CV_ELEM_SIZE(type);
  for (int i = dims - 1; i >= 0; --i) {
    if (step) step[i] = total;
    total *= static_cast<size_t>(sizes[i]);
  }
  // An image too small to matter: OpenCV's allocator too.
  if (total < min_block_bytes_) {
    return std_allocator->allocate(dims, sizes, type, data0, step, flags, usage);
  }
  const size_t mapped = PageRound(total);
  void* block = Take(mapped);
  if (!block)
    CV_Error(cv::Error::StsNoMem, "frame pool: cannot map " + std::to_string(mapped) + " bytes");
  auto* u = new cv::UMatData(this);
  u->data = u->origdata = static_cast<uchar*>(block);
  u->size = total;
  u->userdata = &kPoolTag;
  return u;
}

bool FramePool::allocate(cv::UMatData* u, cv::AccessFlag, cv::UMatUsageFlags) const {
  return u != nullptr;
}

void FramePool::deallocate(cv::UMatData* u) const {
  if (!u) return;
  CV_Assert(u->urefcount == 0 && u->refcount == 0);
  if (u->userdata == &kPoolTag) Give(u->origdata, PageRound(u->size));
  u->origdata = nullptr;
  delete u;
}

void CreateFromPool(FramePool* pool, int rows, int cols, int type, cv::Mat* mat) {
  if (mat->rows == rows && mat->cols == cols && mat->type() == type && mat->u &&
      mat->u->currAllocator == pool) {
    return;
  }
  mat->release();
  mat->allocator = pool;
  mat->create(rows, cols, type);
}

}  // namespace stereodist
