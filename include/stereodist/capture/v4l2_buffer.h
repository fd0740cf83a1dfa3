// One mmap'd V4L2 buffer; unmapped (v4l2_munmap) when destroyed.
#pragma once

#include <cstddef>
#include <cstdint>

namespace stereodist {

// Owns the mapping of one driver buffer. Move-only; thread-bound: it belongs to the capture
// thread that owns the device, and its pointer never leaves that thread.
class V4l2MappedBuffer {
 public:
  V4l2MappedBuffer() = default;
  // Maps `length` bytes at `offset` (from VIDIOC_QUERYBUF) of `fd`. Check valid().
  V4l2MappedBuffer(int fd, size_t length, int64_t offset);
  ~V4l2MappedBuffer();
  V4l2MappedBuffer(V4l2MappedBuffer&& other) noexcept;
  V4l2MappedBuffer& operator=(V4l2MappedBuffer&& other) noexcept;
  V4l2MappedBuffer(const V4l2MappedBuffer&) = delete;
  V4l2MappedBuffer& operator=(const V4l2MappedBuffer&) = delete;

  bool valid() const { return data_ != nullptr; }
  const uint8_t* data() const { return data_; }
  size_t length() const { return length_; }
  // errno of a failed mapping (0 if valid).
  int error() const { return error_; }

 private:
  void Unmap();
  uint8_t* data_ = nullptr;
  size_t length_ = 0;
  int error_ = 0;
};

}  // namespace stereodist
