// Hands the newest frame for the live view from the pipeline thread to the server's threads:
// one slot that Put() overwrites (drop-oldest), so the producer never waits for a client.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <opencv2/core.hpp>

namespace stereodist::web {

// Which picture of a frame the live view shows.
enum class ViewSide {
  kLeft,   // rectified left image with the overlay (faces, or chessboard corners)
  kRight,  // rectified right image with the overlay
  kBoth,   // both side by side with horizontal lines every 24 px (rectification check)
};

// One frame for the live view, rendered lazily on a server thread (never on the pipeline
// thread). Immutable once handed over: Render() is const and safe from any thread.
class WebFrame {
 public:
  virtual ~WebFrame() = default;
  virtual uint64_t id() const = 0;  // pair id
  // BGR picture at full resolution; empty if the side is not available.
  virtual cv::Mat Render(ViewSide side) const = 0;
};

// Safe to call from any thread. The producer calls watched() first and builds a frame only
// while a client is watching, so an unwatched page costs the pipeline one atomic load.
class FrameSlot {
 public:
  // Replaces the frame in the slot (the old one, if nobody took it, counts as dropped).
  void Put(std::shared_ptr<const WebFrame> frame);

  // Waits up to `timeout_ms` for a frame with a sequence number above `after`; returns it and
  // sets *seq, or returns null on timeout or Stop().
  std::shared_ptr<const WebFrame> WaitNewer(uint64_t after, int timeout_ms, uint64_t* seq);

  // Wakes every waiter; later waits return at once.
  void Stop();

  // RAII registration of one watching client.
  class Watch {
   public:
    explicit Watch(FrameSlot* slot) : slot_(slot) { slot_->watchers_.fetch_add(1); }
    ~Watch() { slot_->watchers_.fetch_sub(1); }
    Watch(const Watch&) = delete;
    Watch& operator=(const Watch&) = delete;

   private:
    FrameSlot* slot_;
  };

  bool watched() const { return watchers_.load(std::memory_order_relaxed) > 0; }
  int watchers() const { return watchers_.load(); }
  uint64_t put_count() const;
  uint64_t dropped() const;  // frames replaced before any client took them

 private:
  mutable std::mutex mutex_;
  std::condition_variable changed_;
  std::shared_ptr<const WebFrame> frame_;
  uint64_t seq_ = 0;
  bool taken_ = true;
  bool stopped_ = false;
  uint64_t dropped_ = 0;
  std::atomic<int> watchers_{0};
};

}  // namespace stereodist::web
