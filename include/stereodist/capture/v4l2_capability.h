// VIDIOC_QUERYCAP as a value type with the predicates a capture program asks.
#pragma once

#include <linux/videodev2.h>

#include <cstdint>
#include <string>

namespace stereodist {

// What a V4L2 node is. Uses device_caps (this node) when the driver fills it, else the
// capabilities of the whole device. Thread-bound like any value.
struct V4l2Capability {
  v4l2_capability raw{};

  std::string Driver() const;
  std::string Card() const;
  std::string BusInfo() const;
  uint32_t Caps() const;

  // Single-planar video capture (what webcams are; UVC metadata nodes are not).
  bool IsCapture() const { return Caps() & V4L2_CAP_VIDEO_CAPTURE; }
  bool IsMultiplanarCapture() const { return Caps() & V4L2_CAP_VIDEO_CAPTURE_MPLANE; }
  bool IsOutput() const { return Caps() & V4L2_CAP_VIDEO_OUTPUT; }
  bool IsMetadata() const { return Caps() & V4L2_CAP_META_CAPTURE; }
  // Supports streaming I/O (mmap buffers), which this program needs.
  bool CanStream() const { return Caps() & V4L2_CAP_STREAMING; }
};

}  // namespace stereodist
