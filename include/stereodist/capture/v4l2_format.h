// Pixel formats, negotiated formats and frame rates as value types.
#pragma once

#include <linux/videodev2.h>

#include <cstdint>
#include <ostream>
#include <string>
#include <vector>

#include "stereodist/base/result.h"

namespace stereodist {

// A fourcc. Printed as its four characters ("YUYV", "MJPG", "GREY").
struct V4l2PixelFormat {
  uint32_t fourcc = 0;

  static V4l2PixelFormat FromString(const std::string& s);  // 1..4 characters, space padded
  std::string ToString() const;
  bool operator==(const V4l2PixelFormat& o) const { return fourcc == o.fourcc; }
  // True for MJPG and JPEG (compressed; the frame size varies).
  bool IsJpeg() const;
};
std::ostream& operator<<(std::ostream& os, const V4l2PixelFormat& f);

// Frames per second from a V4L2 frame interval (seconds per frame); 0 for a zero interval.
double FpsFromInterval(const v4l2_fract& interval);
// The frame interval asking for `fps` (e.g. 30 -> 1/30, 29.97 -> 1000/29970).
v4l2_fract IntervalFromFps(double fps);

// A single-planar format the driver accepted.
struct V4l2DeviceFormat {
  V4l2PixelFormat pixel_format;
  uint32_t width = 0;           // px
  uint32_t height = 0;          // px
  uint32_t bytes_per_line = 0;  // bytes of one row (0 for compressed formats)
  uint32_t size_image = 0;      // bytes of the largest frame

  static V4l2DeviceFormat FromV4l2(const v4l2_pix_format& pix);
};
// "YUYV 640x480 (stride 1280, 614400 bytes)"
std::ostream& operator<<(std::ostream& os, const V4l2DeviceFormat& f);
std::string ToString(const V4l2DeviceFormat& f);

// One frame size and the rates a driver offers at it (from ENUM_FRAMESIZES/INTERVALS).
struct V4l2FrameSize {
  uint32_t width = 0;
  uint32_t height = 0;
  std::vector<double> fps;  // discrete rates, fastest first; for stepwise: min and max
  bool stepwise_fps = false;
};

// A pixel format the device offers natively (libv4l2 emulated formats are left out) with its
// sizes; for stepwise/continuous sizes the list holds the minimum and the maximum size.
struct V4l2FormatDescription {
  V4l2PixelFormat pixel_format;
  std::string description;  // the driver's text, e.g. "Motion-JPEG"
  bool compressed = false;
  bool stepwise_sizes = false;
  std::vector<V4l2FrameSize> sizes;
};

}  // namespace stereodist
