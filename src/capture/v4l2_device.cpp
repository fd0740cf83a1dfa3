#include "stereodist/capture/v4l2_device.h"

#include <fcntl.h>
#include <libv4l2.h>
#include <spdlog/spdlog.h>
#include <sys/ioctl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <mutex>

#include "stereodist/capture/v4l2_ioctl.h"

namespace stereodist {

ErrorCode ErrorCodeFromErrno(int err) {
  switch (err) {
    case ENOENT:
      return ErrorCode::kNotFound;
    case ENODEV:
    case ENXIO:
    case EIO:
    case EPIPE:
    case ESHUTDOWN:
      return ErrorCode::kNoDevice;
    case EBUSY:
      return ErrorCode::kBusy;
    case ENOSPC:
      return ErrorCode::kBandwidth;
    case EINVAL:
    case ENOTTY:
    case EOPNOTSUPP:
      return ErrorCode::kUnsupported;
    case EACCES:
    case EPERM:
      return ErrorCode::kInvalidArgument;
    case ETIMEDOUT:
      return ErrorCode::kTimeout;
    default:
      return ErrorCode::kIo;
  }
}

namespace {
// libv4l2 prints its own error lines on stderr (also for EBUSY a caller handles); this program
// reports every failure itself, naming the device and the request, so libv4l2's lines go to
// /dev/null unless debug logging is on.
// libv4l2 loads and unloads its plugins (dlopen/dlclose) in v4l2_fd_open/v4l2_close and
// keeps a global device table; capture threads reopening cameras at the same moment are
// serialised here (opens are rare, so this costs nothing).
std::mutex& Libv4l2OpenCloseMutex() {
  static std::mutex m;
  return m;
}

// UniqueFd's closer for a descriptor libv4l2 has taken over.
int CloseV4l2Fd(int fd) {
  std::lock_guard lock(Libv4l2OpenCloseMutex());
  return v4l2_close(fd);
}

void QuietLibv4l2() {
  static std::once_flag once;
  std::call_once(once, [] {
    if (v4l2_log_file == nullptr && spdlog::get_level() > spdlog::level::debug) {
      v4l2_log_file = std::fopen("/dev/null", "w");
    }
  });
}
}  // namespace

Result<std::unique_ptr<V4l2Device>> V4l2Device::Open(const std::string& path) {
  QuietLibv4l2();
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    int err = errno;
    return MakeError(err == ENOENT ? ErrorCode::kNotFound : ErrorCode::kIo,
                     path + ": " + (err == ENOENT ? "no such device" : ErrnoString(err)));
  }
  if (!S_ISCHR(st.st_mode)) {
    return MakeError(ErrorCode::kInvalidArgument, path + ": not a V4L2 device (not a device node)");
  }
  UniqueFd fd(::open(path.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC));
  if (!fd.valid()) {
    int err = errno;
    std::string what =
        err == EACCES ? "permission denied (is the user in group 'video'?)" : ErrnoString(err);
    return MakeError(ErrorCodeFromErrno(err), path + ": cannot open: " + what);
  }
  // QUERYCAP with the plain ioctl first: libv4l2 takes over only V4L2 devices.
  v4l2_capability cap{};
  int r;
  do {
    r = ::ioctl(fd.get(), VIDIOC_QUERYCAP, &cap);
  } while (r < 0 && errno == EINTR);
  if (r < 0) {
    int err = errno;
    if (err == ENODEV || err == EIO) {
      return MakeError(ErrorCode::kNoDevice,
                       path + ": device went away (" + ErrnoString(err) + ")");
    }
    return MakeError(ErrorCode::kInvalidArgument,
                     path + ": not a V4L2 device (VIDIOC_QUERYCAP: " + ErrnoString(err) + ")");
  }
  int v4l2_fd;
  {
    std::lock_guard lock(Libv4l2OpenCloseMutex());
    v4l2_fd = v4l2_fd_open(fd.get(), 0);
  }
  if (v4l2_fd < 0) {
    return MakeError(ErrorCode::kIo, path + ": libv4l2 cannot take the device over");
  }
  // libv4l2 now owns the descriptor (v4l2_fd is the same number): close it with v4l2_close.
  fd.Release();
  std::unique_ptr<V4l2Device> dev(new V4l2Device(path, UniqueFd(v4l2_fd, CloseV4l2Fd)));
  dev->caps_.raw = cap;
  return dev;
}

int V4l2Device::Ioctl(unsigned long request, void* arg) const {
  return V4l2Ioctl(fd_.get(), request, arg);
}

Error V4l2Device::IoctlError(const char* request, int neg_errno) const {
  return V4l2IoctlError(path_, request, neg_errno);
}

Error V4l2IoctlError(const std::string& path, const char* request, int neg_errno) {
  int err = -neg_errno;
  ErrorCode code = ErrorCodeFromErrno(err);
  std::string msg = path + ": " + request + " failed: " + ErrnoString(err);
  if (code == ErrorCode::kBusy) msg += "; is another program using the camera?";
  if (code == ErrorCode::kNoDevice) msg += "; camera unplugged?";
  return MakeError(code, msg);
}

namespace {

std::vector<V4l2FrameSize> EnumerateSizes(const V4l2Device& dev, uint32_t fourcc, bool* stepwise) {
  std::vector<V4l2FrameSize> sizes;
  *stepwise = false;
  auto add_rates = [&](V4l2FrameSize* size) {
    for (uint32_t i = 0; i < 64; ++i) {
      v4l2_frmivalenum iv{};
      iv.index = i;
      iv.pixel_format = fourcc;
      iv.width = size->width;
      iv.height = size->height;
      if (dev.Ioctl(VIDIOC_ENUM_FRAMEINTERVALS, &iv) != 0) break;
      if (iv.type == V4L2_FRMIVAL_TYPE_DISCRETE) {
        size->fps.push_back(FpsFromInterval(iv.discrete));
      } else {
        // Stepwise: min interval = max rate.
        size->stepwise_fps = true;
        size->fps.push_back(FpsFromInterval(iv.stepwise.min));
        size->fps.push_back(FpsFromInterval(iv.stepwise.max));
        break;
      }
    }
    std::sort(size->fps.begin(), size->fps.end(), std::greater<>());
    size->fps.erase(std::unique(size->fps.begin(), size->fps.end()), size->fps.end());
  };
  for (uint32_t i = 0; i < 256; ++i) {
    v4l2_frmsizeenum fs{};
    fs.index = i;
    fs.pixel_format = fourcc;
    if (dev.Ioctl(VIDIOC_ENUM_FRAMESIZES, &fs) != 0) break;
    if (fs.type == V4L2_FRMSIZE_TYPE_DISCRETE) {
      V4l2FrameSize s;
      s.width = fs.discrete.width;
      s.height = fs.discrete.height;
      add_rates(&s);
      sizes.push_back(std::move(s));
    } else {
      *stepwise = true;
      V4l2FrameSize lo, hi;
      lo.width = fs.stepwise.min_width;
      lo.height = fs.stepwise.min_height;
      hi.width = fs.stepwise.max_width;
      hi.height = fs.stepwise.max_height;
      add_rates(&lo);
      add_rates(&hi);
      sizes.push_back(std::move(lo));
      sizes.push_back(std::move(hi));
      break;
    }
  }
  return sizes;
}

std::string Canonical(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (std::isalnum(static_cast<unsigned char>(c))) {
      out += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    }
  }
  return out;
}

}  // namespace

std::vector<V4l2PixelFormat> V4l2Device::PixelFormats() const {
  std::vector<V4l2PixelFormat> out;
  for (uint32_t i = 0; i < 256; ++i) {
    v4l2_fmtdesc d{};
    d.index = i;
    d.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (Ioctl(VIDIOC_ENUM_FMT, &d) != 0) break;
    // libv4l2 adds formats it would convert to in software; only native ones are offered.
    if (d.flags & V4L2_FMT_FLAG_EMULATED) continue;
    out.push_back(V4l2PixelFormat{d.pixelformat});
  }
  return out;
}

Result<std::vector<V4l2FormatDescription>> V4l2Device::EnumerateFormats() const {
  std::vector<V4l2FormatDescription> out;
  for (uint32_t i = 0; i < 256; ++i) {
    v4l2_fmtdesc d{};
    d.index = i;
    d.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    int r = Ioctl(VIDIOC_ENUM_FMT, &d);
    if (r == -EINVAL) break;
    if (r != 0) return IoctlError("VIDIOC_ENUM_FMT", r);
    if (d.flags & V4L2_FMT_FLAG_EMULATED) continue;
    V4l2FormatDescription f;
    f.pixel_format.fourcc = d.pixelformat;
    const char* desc = reinterpret_cast<const char*>(d.description);
    f.description.assign(desc, strnlen(desc, sizeof(d.description)));
    f.compressed = d.flags & V4L2_FMT_FLAG_COMPRESSED;
    f.sizes = EnumerateSizes(*this, d.pixelformat, &f.stepwise_sizes);
    out.push_back(std::move(f));
  }
  return out;
}

Result<V4l2DeviceFormat> V4l2Device::GetFormat() const {
  v4l2_format fmt{};
  fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (int r = Ioctl(VIDIOC_G_FMT, &fmt); r != 0) return IoctlError("VIDIOC_G_FMT", r);
  return V4l2DeviceFormat::FromV4l2(fmt.fmt.pix);
}

Result<V4l2DeviceFormat> V4l2Device::SetFormat(V4l2PixelFormat pixel_format, uint32_t width,
                                               uint32_t height) {
  v4l2_format fmt{};
  fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  fmt.fmt.pix.pixelformat = pixel_format.fourcc;
  fmt.fmt.pix.width = width;
  fmt.fmt.pix.height = height;
  fmt.fmt.pix.field = V4L2_FIELD_NONE;
  if (int r = Ioctl(VIDIOC_S_FMT, &fmt); r != 0) return IoctlError("VIDIOC_S_FMT", r);
  // Read back: S_FMT's answer is what the driver will deliver, but G_FMT is the truth some
  // drivers (and libv4l2's emulation) keep.
  return GetFormat();
}

Result<double> V4l2Device::SetFrameRate(double fps) {
  v4l2_streamparm parm{};
  parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  parm.parm.capture.timeperframe = IntervalFromFps(fps);
  int r = Ioctl(VIDIOC_S_PARM, &parm);
  if (r != 0) return IoctlError("VIDIOC_S_PARM", r);
  return GetFrameRate();
}

Result<double> V4l2Device::GetFrameRate() const {
  v4l2_streamparm parm{};
  parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  int r = Ioctl(VIDIOC_G_PARM, &parm);
  if (r == -ENOTTY || r == -EINVAL) return 0.0;  // driver does not report a rate
  if (r != 0) return IoctlError("VIDIOC_G_PARM", r);
  return FpsFromInterval(parm.parm.capture.timeperframe);
}

std::optional<V4l2ControlInfo> V4l2Device::QueryControl(uint32_t id) const {
  v4l2_query_ext_ctrl q{};
  q.id = id;
  if (Ioctl(VIDIOC_QUERY_EXT_CTRL, &q) != 0) return std::nullopt;
  if (q.flags & V4L2_CTRL_FLAG_DISABLED) return std::nullopt;
  V4l2ControlInfo info;
  info.id = q.id;
  info.name.assign(q.name, strnlen(q.name, sizeof(q.name)));
  info.type = q.type;
  info.minimum = q.minimum;
  info.maximum = q.maximum;
  info.default_value = q.default_value;
  info.flags = q.flags;
  return info;
}

std::optional<V4l2ControlInfo> V4l2Device::FindControl(const std::string& name) const {
  const std::string want = Canonical(name);
  v4l2_query_ext_ctrl q{};
  q.id = V4L2_CTRL_FLAG_NEXT_CTRL | V4L2_CTRL_FLAG_NEXT_COMPOUND;
  while (Ioctl(VIDIOC_QUERY_EXT_CTRL, &q) == 0) {
    std::string n(q.name, strnlen(q.name, sizeof(q.name)));
    if (q.type != V4L2_CTRL_TYPE_CTRL_CLASS && Canonical(n) == want) return QueryControl(q.id);
    q.id |= V4L2_CTRL_FLAG_NEXT_CTRL | V4L2_CTRL_FLAG_NEXT_COMPOUND;
  }
  return std::nullopt;
}

Status V4l2Device::SetControl(uint32_t id, int64_t value) {
  v4l2_ext_control c{};
  c.id = id;
  auto info = QueryControl(id);
  if (info && info->type == V4L2_CTRL_TYPE_INTEGER64) {
    c.value64 = value;
  } else {
    c.value = static_cast<int32_t>(value);
  }
  v4l2_ext_controls cs{};
  cs.which = V4L2_CTRL_WHICH_CUR_VAL;
  cs.count = 1;
  cs.controls = &c;
  if (int r = Ioctl(VIDIOC_S_EXT_CTRLS, &cs); r != 0) return IoctlError("VIDIOC_S_EXT_CTRLS", r);
  return OkStatus();
}

Result<int64_t> V4l2Device::GetControl(uint32_t id) const {
  v4l2_ext_control c{};
  c.id = id;
  v4l2_ext_controls cs{};
  cs.which = V4L2_CTRL_WHICH_CUR_VAL;
  cs.count = 1;
  cs.controls = &c;
  if (int r = Ioctl(VIDIOC_G_EXT_CTRLS, &cs); r != 0) return IoctlError("VIDIOC_G_EXT_CTRLS", r);
  auto info = QueryControl(id);
  if (info && info->type == V4L2_CTRL_TYPE_INTEGER64) return static_cast<int64_t>(c.value64);
  return static_cast<int64_t>(c.value);
}

}  // namespace stereodist
