// A V4L2 video node opened through libv4l2: capabilities, formats, frame rate, controls.
#pragma once

#include <linux/videodev2.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "stereodist/base/result.h"
#include "stereodist/base/unique_fd.h"
#include "stereodist/capture/v4l2_capability.h"
#include "stereodist/capture/v4l2_format.h"

namespace stereodist {

// One control as VIDIOC_QUERY_EXT_CTRL describes it.
struct V4l2ControlInfo {
  uint32_t id = 0;
  std::string name;   // the driver's name, e.g. "Exposure, Auto"
  uint32_t type = 0;  // V4L2_CTRL_TYPE_*
  int64_t minimum = 0;
  int64_t maximum = 0;
  int64_t default_value = 0;
  uint32_t flags = 0;  // V4L2_CTRL_FLAG_*

  bool IsWritable() const {
    return !(flags & (V4L2_CTRL_FLAG_READ_ONLY | V4L2_CTRL_FLAG_DISABLED | V4L2_CTRL_FLAG_GRABBED));
  }
};

// An open video node. Non-blocking (O_NONBLOCK); every ioctl goes through libv4l2. Errors
// are one-line and start with the node path. Thread-bound: one thread owns a device.
class V4l2Device {
 public:
  // Opens `path` (a /dev/videoN node or a symlink such as /dev/v4l/by-id/...) and queries
  // its capabilities. Fails with kNotFound (no such path), kInvalidArgument (not a V4L2
  // device), kBusy, kNoDevice or kIo.
  static Result<std::unique_ptr<V4l2Device>> Open(const std::string& path);
  ~V4l2Device() = default;
  V4l2Device(const V4l2Device&) = delete;
  V4l2Device& operator=(const V4l2Device&) = delete;

  const std::string& path() const { return path_; }
  int fd() const { return fd_.get(); }
  const V4l2Capability& caps() const { return caps_; }

  // 0 or -errno; for requests not wrapped below (buffers, streaming).
  int Ioctl(unsigned long request, void* arg) const;
  // "<path>: <request> failed: <errno>" with a code derived from the errno.
  Error IoctlError(const char* request, int neg_errno) const;

  // The native capture formats with sizes and rates.
  Result<std::vector<V4l2FormatDescription>> EnumerateFormats() const;
  // The native capture pixel formats only (quick).
  std::vector<V4l2PixelFormat> PixelFormats() const;

  Result<V4l2DeviceFormat> GetFormat() const;
  // VIDIOC_S_FMT; returns what the driver made of the request (drivers adjust sizes).
  Result<V4l2DeviceFormat> SetFormat(V4l2PixelFormat pixel_format, uint32_t width, uint32_t height);

  // VIDIOC_S_PARM / G_PARM; the rate the driver gave (frames per second). 0 from GetFrameRate
  // means the driver does not report one.
  Result<double> SetFrameRate(double fps);
  Result<double> GetFrameRate() const;

  // Controls. FindControl looks a control up by its driver name (case and punctuation
  // insensitive: "percentage_of_dropped_buffers" matches "Percentage of Dropped Buffers").
  std::optional<V4l2ControlInfo> QueryControl(uint32_t id) const;
  std::optional<V4l2ControlInfo> FindControl(const std::string& name) const;
  Status SetControl(uint32_t id, int64_t value);
  Result<int64_t> GetControl(uint32_t id) const;

 private:
  V4l2Device(std::string path, UniqueFd fd) : path_(std::move(path)), fd_(std::move(fd)) {}
  std::string path_;
  UniqueFd fd_;  // taken over by libv4l2: closed with v4l2_close
  V4l2Capability caps_;
};

// The error code an errno from a V4L2 call maps to (ENODEV/EIO -> kNoDevice, EBUSY -> kBusy,
// ENOSPC -> kBandwidth, EINVAL -> kUnsupported, ...).
ErrorCode ErrorCodeFromErrno(int err);

// "<path>: <request> failed: <errno>", with a hint for EBUSY and unplugs.
Error V4l2IoctlError(const std::string& path, const char* request, int neg_errno);

}  // namespace stereodist
