// Live capture from two V4L2 webcams: one capture thread per camera, frames paired by kernel
// timestamp. Implemented in src/capture/ (v4l2_*.cpp, pairer.cpp, live_source.cpp).
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>

#include "stereodist/capture/frame_source.h"

namespace stereodist {

// Camera controls applied the same to both cameras where they exist. Empty/negative = leave.
struct CameraControls {
  std::string exposure = "auto";         // "auto", "manual" or "leave"
  int exposure_time_100us = -1;          // manual exposure time, units of 100 us; -1 = leave
  int gain = -1;                         // driver units; -1 = leave
  std::string white_balance = "auto";    // "auto", "manual" or "leave"
  int white_balance_temperature_k = -1;  // kelvin, with manual white balance; -1 = leave
  int power_line_frequency_hz = -1;      // 0 (off), 50 or 60; -1 = leave
};

struct LiveOptions {
  std::string left_device;  // /dev/v4l/by-id/..., /dev/v4l/by-path/... or /dev/videoN
  std::string right_device;
  std::string pixel_format = "auto";  // auto|MJPG|YUYV|GREY
  int width = 640;                    // px asked for (the driver may change it; logged)
  int height = 480;                   // px
  double fps = 30.0;                  // frames per second asked for
  int buffer_count = 3;               // mmap buffers per camera (2..4 keeps frames fresh)
  double pair_tolerance_ms = -1.0;    // max |skew| of a pair; <0 = half a frame period
  int frame_timeout_ms = 2000;        // a camera silent this long is treated as stalled
  int reopen_backoff_min_ms = 200;    // first retry delay after a device is lost
  int reopen_backoff_max_ms = 5000;   // retry delay cap
  bool want_color = false;            // also decode colour
  bool keep_stored = false;           // keep the delivered bytes (for recording)
  int64_t max_pairs = 0;              // Next() gives kEndOfStream after this many; 0 = no limit
  CameraControls controls;
  // Called on a capture thread with each decoded frame before it is paired (side 0 left, 1
  // right); empty: nothing. It may throw (tests exercise the capture threads' exception guard).
  std::function<void(int side, const Frame& frame)> on_frame;

  bool IsValid(std::string* error) const;
};

// Opens both devices (format negotiation, controls) and returns a live source; not started.
// Errors are one-line and name the device: not a capture device, busy, format missing.
Result<std::unique_ptr<FrameSource>> OpenLiveSource(const LiveOptions& options);

// True if both configured device paths exist (a camera is plugged in).
bool LiveCamerasPresent(const LiveOptions& options);

}  // namespace stereodist
