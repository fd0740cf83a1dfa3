#include "stereodist/web/frame_slot.h"

#include <chrono>

namespace stereodist::web {

void FrameSlot::Put(std::shared_ptr<const WebFrame> frame) {
  {
    std::lock_guard lock(mutex_);
    if (!taken_ && frame_) ++dropped_;
    frame_ = std::move(frame);
    ++seq_;
    taken_ = false;
  }
  changed_.notify_all();
}

std::shared_ptr<const WebFrame> FrameSlot::WaitNewer(uint64_t after, int timeout_ms,
                                                     uint64_t* seq) {
  std::unique_lock lock(mutex_);
  if (!changed_.wait_for(lock, std::chrono::milliseconds(timeout_ms),
                         [&] { return stopped_ || (seq_ > after && frame_); })) {
    return nullptr;
  }
  if (stopped_) return nullptr;
  taken_ = true;
  *seq = seq_;
  return frame_;
}

void FrameSlot::Stop() {
  {
    std::lock_guard lock(mutex_);
    stopped_ = true;
  }
  changed_.notify_all();
}

uint64_t FrameSlot::put_count() const {
  std::lock_guard lock(mutex_);
  return seq_;
}

uint64_t FrameSlot::dropped() const {
  std::lock_guard lock(mutex_);
  return dropped_;
}

}  // namespace stereodist::web
