#include "stereodist/capture/v4l2_capture.h"

#include <algorithm>
#include <cerrno>
#include <cstring>

#include "stereodist/base/logging.h"

namespace stereodist {

const char* TimestampSourceName(TimestampSource source) {
  return source == TimestampSource::kStartOfExposure ? "start-of-exposure" : "end-of-frame";
}

Error StreamOnError(const std::string& path, int neg_errno) {
  if (neg_errno == -ENOSPC) {
    // uvcvideo answers ENOSPC when the isochronous bandwidth the format needs is not free on
    // the bus (another camera on the same controller already reserved it).
    return MakeError(ErrorCode::kBandwidth,
                     path +
                         ": VIDIOC_STREAMON failed: not enough USB bandwidth (ENOSPC) for this "
                         "format, size and rate; use pixel_format MJPG, a lower size or frame "
                         "rate, or plug the cameras into different USB controllers");
  }
  return V4l2IoctlError(path, "VIDIOC_STREAMON", neg_errno);
}

Result<std::unique_ptr<V4l2Capture>> V4l2Capture::Create(std::unique_ptr<V4l2Device> device,
                                                         int buffer_count) {
  std::unique_ptr<V4l2Capture> cap(new V4l2Capture(std::move(device)));
  V4l2Device& dev = *cap->device_;
  v4l2_requestbuffers req{};
  req.count = static_cast<uint32_t>(buffer_count);
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  if (int r = dev.Ioctl(VIDIOC_REQBUFS, &req); r != 0) return dev.IoctlError("VIDIOC_REQBUFS", r);
  if (req.count == 0) {
    return MakeError(ErrorCode::kUnsupported, dev.path() + ": VIDIOC_REQBUFS gave no buffers");
  }
  cap->buffers_.reserve(req.count);
  for (uint32_t i = 0; i < req.count; ++i) {
    v4l2_buffer buf{};
    buf.index = i;
    buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    buf.memory = V4L2_MEMORY_MMAP;
    if (int r = dev.Ioctl(VIDIOC_QUERYBUF, &buf); r != 0) {
      return dev.IoctlError("VIDIOC_QUERYBUF", r);
    }
    if (i == 0) {
      // vb2 reports the queue's timestamp type and source in every buffer's flags.
      cap->monotonic_ =
          (buf.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC;
      cap->timestamp_source_ =
          (buf.flags & V4L2_BUF_FLAG_TSTAMP_SRC_MASK) == V4L2_BUF_FLAG_TSTAMP_SRC_SOE
              ? TimestampSource::kStartOfExposure
              : TimestampSource::kEndOfFrame;
    }
    V4l2MappedBuffer mapped(dev.fd(), buf.length, buf.m.offset);
    if (!mapped.valid()) {
      return MakeError(ErrorCodeFromErrno(mapped.error()),
                       dev.path() + ": mmap of buffer " + std::to_string(i) +
                           " failed: " + std::strerror(mapped.error()));
    }
    cap->buffers_.push_back(std::move(mapped));
  }
  return cap;
}

V4l2Capture::~V4l2Capture() {
  if (Status s = Stop(); !s && s.error().code != ErrorCode::kNoDevice) {
    spdlog::warn("{}", s.error().message);
  }
  FreeBuffers();
}

void V4l2Capture::FreeBuffers() {
  buffers_.clear();  // unmaps
  if (!device_) return;
  v4l2_requestbuffers req{};
  req.count = 0;
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  // Fails harmlessly on an unplugged device; the kernel frees the buffers at close then.
  device_->Ioctl(VIDIOC_REQBUFS, &req);
}

Status V4l2Capture::Start() {
  V4l2Device& dev = *device_;
  for (uint32_t i = 0; i < buffers_.size(); ++i) {
    v4l2_buffer buf{};
    buf.index = i;
    buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    buf.memory = V4L2_MEMORY_MMAP;
    if (int r = dev.Ioctl(VIDIOC_QBUF, &buf); r != 0) return dev.IoctlError("VIDIOC_QBUF", r);
  }
  int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (int r = dev.Ioctl(VIDIOC_STREAMON, &type); r != 0) return StreamOnError(dev.path(), r);
  streaming_ = true;
  return OkStatus();
}

Status V4l2Capture::Stop() {
  if (!streaming_ || !device_) return OkStatus();
  int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  const int r = device_->Ioctl(VIDIOC_STREAMOFF, &type);
  streaming_ = false;
  if (r != 0) return device_->IoctlError("VIDIOC_STREAMOFF", r);
  return OkStatus();
}

Result<bool> V4l2Capture::DequeueAndRequeue(
    const std::function<void(const V4l2BufferView&)>& consume) {
  V4l2Device& dev = *device_;
  v4l2_buffer buf{};
  buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  buf.memory = V4L2_MEMORY_MMAP;
  int r = dev.Ioctl(VIDIOC_DQBUF, &buf);
  if (r == -EAGAIN) return false;
  if (r != 0) return dev.IoctlError("VIDIOC_DQBUF", r);
  if (buf.index >= buffers_.size()) {
    return MakeError(ErrorCode::kInternal, dev.path() + ": VIDIOC_DQBUF returned unknown buffer " +
                                               std::to_string(buf.index));
  }
  V4l2BufferView view;
  view.data = buffers_[buf.index].data();
  view.bytes_used = std::min<size_t>(buf.bytesused, buffers_[buf.index].length());
  view.index = buf.index;
  view.sequence = buf.sequence;
  view.timestamp_ns = static_cast<int64_t>(buf.timestamp.tv_sec) * 1000000000LL +
                      static_cast<int64_t>(buf.timestamp.tv_usec) * 1000LL;
  view.flags = buf.flags;
  consume(view);
  if (int q = dev.Ioctl(VIDIOC_QBUF, &buf); q != 0) return dev.IoctlError("VIDIOC_QBUF", q);
  return true;
}

}  // namespace stereodist
