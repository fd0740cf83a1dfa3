// mmap streaming on an open V4L2 capture device.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "stereodist/base/result.h"
#include "stereodist/capture/v4l2_buffer.h"
#include "stereodist/capture/v4l2_device.h"

namespace stereodist {

// Where in the frame the driver takes the buffer timestamp (V4L2_BUF_FLAG_TSTAMP_SRC_*).
enum class TimestampSource { kEndOfFrame, kStartOfExposure };
const char* TimestampSourceName(TimestampSource source);  // "end-of-frame", ...

// The error for a failed VIDIOC_STREAMON: ENOSPC names USB bandwidth and what to do about it.
Error StreamOnError(const std::string& path, int neg_errno);

// A dequeued buffer, valid only during the callback that receives it (the buffer goes back to
// the driver right after). The data pointer must not be kept or passed to another thread.
struct V4l2BufferView {
  const uint8_t* data = nullptr;
  size_t bytes_used = 0;
  uint32_t index = 0;
  uint32_t sequence = 0;     // the driver's frame counter (not rebased)
  int64_t timestamp_ns = 0;  // kernel timestamp, CLOCK_MONOTONIC when monotonic() is true
  uint32_t flags = 0;        // V4L2_BUF_FLAG_*
  bool error() const { return flags & V4L2_BUF_FLAG_ERROR; }
};

// Streaming capture with mmap buffers on top of a device it owns. Thread-bound: the capture
// thread that owns it is the only one to call it.
class V4l2Capture {
 public:
  // Requests and maps `buffer_count` buffers (the driver may give more; see buffer_count()).
  static Result<std::unique_ptr<V4l2Capture>> Create(std::unique_ptr<V4l2Device> device,
                                                     int buffer_count);
  ~V4l2Capture();  // stops streaming and frees the buffers

  // Queues every buffer and starts streaming (VIDIOC_STREAMON). ENOSPC -> kBandwidth.
  Status Start();
  // VIDIOC_STREAMOFF; idempotent. Its error names the device (an unplugged camera gives
  // kNoDevice, which callers may ignore: the kernel stops the stream at close then). The
  // capture counts as stopped afterwards either way.
  Status Stop();

  // Dequeues one filled buffer if there is one, hands it to `consume`, and queues it back at
  // once. Returns true if a buffer was consumed, false if none was ready (EAGAIN). Errors:
  // kNoDevice for an unplugged camera (ENODEV, EIO, EPIPE), others as they come.
  Result<bool> DequeueAndRequeue(const std::function<void(const V4l2BufferView&)>& consume);

  V4l2Device& device() { return *device_; }
  const V4l2Device& device() const { return *device_; }
  int buffer_count() const { return static_cast<int>(buffers_.size()); }
  bool streaming() const { return streaming_; }
  // From the buffer flags the driver reports for this queue.
  bool monotonic() const { return monotonic_; }
  TimestampSource timestamp_source() const { return timestamp_source_; }

 private:
  explicit V4l2Capture(std::unique_ptr<V4l2Device> device) : device_(std::move(device)) {}
  void FreeBuffers();
  std::unique_ptr<V4l2Device> device_;
  std::vector<V4l2MappedBuffer> buffers_;
  bool streaming_ = false;
  bool monotonic_ = true;
  TimestampSource timestamp_source_ = TimestampSource::kEndOfFrame;
};

}  // namespace stereodist
