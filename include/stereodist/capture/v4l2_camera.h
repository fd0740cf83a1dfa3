// A webcam made ready to stream: format and rate negotiated, controls applied, buffers
// mapped. Shared by the live source (at start and at every reopen) and the vivid tests.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "stereodist/base/result.h"
#include "stereodist/capture/live_source.h"
#include "stereodist/capture/v4l2_capture.h"
#include "stereodist/capture/v4l2_format.h"
#include "stereodist/io/session.h"

namespace stereodist {

// What to ask one camera for.
struct CameraRequest {
  std::string device;            // path as configured
  V4l2PixelFormat pixel_format;  // a concrete fourcc (auto is resolved before)
  int width = 640;               // px
  int height = 480;              // px
  double fps = 30.0;             // frames per second
  int buffer_count = 3;          // mmap buffers
  CameraControls controls;
};

// What the driver gave.
struct OpenedCamera {
  std::unique_ptr<V4l2Capture> capture;     // buffers mapped, not streaming
  V4l2DeviceFormat format;                  // as read back after S_FMT
  double fps = 0.0;                         // as read back after S_PARM (0 if not reported)
  CameraInfo info;                          // for the manifest
  std::vector<std::string> unset_controls;  // "exposure_auto (not supported)", ...
};

// Opens and configures one camera. Errors are one line starting with the device path: not a
// capture device (kInvalidArgument), busy (kBusy), format not offered (kUnsupported), ...
Result<OpenedCamera> OpenCamera(const CameraRequest& request);

// The two halves of OpenCamera: is `dev` a streaming video capture node (one-line error if
// not), and configure an opened device.
Status CheckCaptureDevice(const V4l2Device& dev);
Result<OpenedCamera> ConfigureCamera(std::unique_ptr<V4l2Device> dev, const CameraRequest& request);

// Applies `controls`; returns the ones that could not be set, each with the reason.
std::vector<std::string> ApplyCameraControls(V4l2Device* device, const CameraControls& controls);

// Resolves pixel_format "auto" (or checks a concrete one) against what both devices offer:
// MJPG when both can (two uncompressed 640x480@30 streams do not fit one USB 2 bus), else
// YUYV, else GREY. `left`/`right` are each device's native formats.
Result<V4l2PixelFormat> ChoosePixelFormat(const std::string& requested,
                                          const std::vector<V4l2PixelFormat>& left,
                                          const std::vector<V4l2PixelFormat>& right,
                                          const std::string& left_name,
                                          const std::string& right_name);

// The /dev/v4l/by-id and by-path links that point at the same node as `path`.
std::vector<std::string> StablePathsFor(const std::string& path);
// The first by-id link for `path` (else by-path, else `path` itself).
std::string PreferredStablePath(const std::string& path);

}  // namespace stereodist
