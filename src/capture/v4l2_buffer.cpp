#include "stereodist/capture/v4l2_buffer.h"

#include <libv4l2.h>
#include <sys/mman.h>

#include <cerrno>
#include <utility>

namespace stereodist {

V4l2MappedBuffer::V4l2MappedBuffer(int fd, size_t length, int64_t offset) {
  // Read-only: the frame is only copied out, and a read-only mapping cannot corrupt a buffer
  // the driver fills.
  void* p = v4l2_mmap(nullptr, length, PROT_READ, MAP_SHARED, fd, offset);
  if (p == MAP_FAILED) {
    error_ = errno;
    return;
  }
  data_ = static_cast<uint8_t*>(p);
  length_ = length;
}

V4l2MappedBuffer::~V4l2MappedBuffer() { Unmap(); }

V4l2MappedBuffer::V4l2MappedBuffer(V4l2MappedBuffer&& other) noexcept
    : data_(std::exchange(other.data_, nullptr)),
      length_(std::exchange(other.length_, 0)),
      error_(other.error_) {}

V4l2MappedBuffer& V4l2MappedBuffer::operator=(V4l2MappedBuffer&& other) noexcept {
  if (this != &other) {
    Unmap();
    data_ = std::exchange(other.data_, nullptr);
    length_ = std::exchange(other.length_, 0);
    error_ = other.error_;
  }
  return *this;
}

void V4l2MappedBuffer::Unmap() {
  if (data_) v4l2_munmap(data_, length_);
  data_ = nullptr;
  length_ = 0;
}

}  // namespace stereodist
