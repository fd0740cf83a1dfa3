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

  bool IsValid(std::string* error) const;
};

// Opens both devices (format negotiation, controls) and returns a live source; not started.
// Errors are one-line and name the device: not a capture device, busy, format missing.
Result<std::unique_ptr<FrameSource>> OpenLiveSource(const LiveOptions& options);

// True if both configured device paths exist (a camera is plugged in).
bool LiveCamerasPresent(const LiveOptions& options);

// Per-camera counters of a live source.
struct LiveCameraStats {
  uint64_t frames = 0;           // frames dequeued and decoded
  uint64_t sequence_gaps = 0;    // frames the driver dropped (gaps in its sequence numbers)
  uint64_t unpartnered = 0;      // frames dropped by the pairer (no partner within tolerance)
  uint64_t discarded = 0;        // frames dropped because the camera was lost or restarted
  uint64_t decode_failures = 0;  // truncated or corrupt frames (libjpeg warnings included)
  uint64_t wrong_size = 0;       // frames of another size than negotiated (skipped)
  uint64_t faults = 0;           // unplug, error or stall episodes
  uint64_t reopens = 0;          // successful restarts after a fault
  bool streaming = false;        // currently delivering
};

struct LiveStats {
  std::array<LiveCameraStats, 2> cameras;  // [0] left, [1] right
  uint64_t pairs_made = 0;                 // pairs the pairer formed
  uint64_t pairs_delivered = 0;            // pairs Next() handed out
  uint64_t pairs_skipped = 0;     // pairs replaced by a newer one (consumer slower than capture)
  uint64_t pairing_restarts = 0;  // both cameras delivered but no pair came for frame_timeout_ms
  double tolerance_ms = 0.0;      // the pair tolerance in use
  // From the later frame's kernel timestamp to Next() handing the pair out, ms (CLOCK_MONOTONIC
  // on both ends). Drivers stamping the end of frame in advance (vivid) make it negative. The
  // latency to a printed line is this plus the consumer's processing; a consumer measures it as
  // MonotonicNowNs() - max(left.timestamp_ns, right.timestamp_ns) when it prints.
  double delivery_latency_mean_ms = 0.0;
  double delivery_latency_max_ms = 0.0;
};

// The detailed counters if `source` is a live source; nullopt otherwise. Any thread.
std::optional<LiveStats> GetLiveStats(const FrameSource& source);

namespace testing {
// For tests only: called on a capture thread with each decoded frame before it is paired
// (side 0 left, 1 right). Set it before Start() and clear it after Stop(); it may throw, to
// exercise the capture threads' exception guard.
std::function<void(int side, const Frame& frame)>& CaptureHook();
}  // namespace testing

}  // namespace stereodist
