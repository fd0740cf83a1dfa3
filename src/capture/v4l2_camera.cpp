#include "stereodist/capture/v4l2_camera.h"

#include <algorithm>
#include <cctype>
#include <filesystem>

#include "stereodist/base/files.h"

namespace stereodist {

namespace fs = std::filesystem;

namespace {

std::string Join(const std::vector<V4l2PixelFormat>& formats) {
  std::string s;
  for (const auto& f : formats) {
    if (!s.empty()) s += ", ";
    s += f.ToString();
  }
  return s.empty() ? "none" : s;
}

bool Contains(const std::vector<V4l2PixelFormat>& formats, V4l2PixelFormat f) {
  return std::find(formats.begin(), formats.end(), f) != formats.end();
}

bool MenuHas(const V4l2Device& dev, uint32_t id, uint32_t index) {
  v4l2_querymenu m{};
  m.id = id;
  m.index = index;
  return dev.Ioctl(VIDIOC_QUERYMENU, &m) == 0;
}

}  // namespace

std::vector<std::string> ApplyCameraControls(V4l2Device* dev, const CameraControls& c) {
  std::vector<std::string> failed;
  // Sets one control; on failure records "<what> (<why>)".
  auto set = [&](uint32_t id, int64_t value, const std::string& what) {
    auto info = dev->QueryControl(id);
    if (!info) {
      failed.push_back(what + " (no such control)");
      return false;
    }
    if (info->flags & (V4L2_CTRL_FLAG_READ_ONLY | V4L2_CTRL_FLAG_GRABBED)) {
      failed.push_back(what + " (read-only)");
      return false;
    }
    if (info->type == V4L2_CTRL_TYPE_MENU && !MenuHas(*dev, id, static_cast<uint32_t>(value))) {
      failed.push_back(what + " (value " + std::to_string(value) + " not offered)");
      return false;
    }
    if (info->type != V4L2_CTRL_TYPE_MENU && (value < info->minimum || value > info->maximum)) {
      failed.push_back(what + " (" + std::to_string(value) + " outside " +
                       std::to_string(info->minimum) + ".." + std::to_string(info->maximum) + ")");
      return false;
    }
    if (Status s = dev->SetControl(id, value); !s) {
      failed.push_back(what + " (" + s.error().message.substr(dev->path().size() + 2) + ")");
      return false;
    }
    return true;
  };

  if (c.exposure == "auto") {
    // UVC cameras offer aperture priority as their automatic mode; others plain auto.
    auto info = dev->QueryControl(V4L2_CID_EXPOSURE_AUTO);
    if (info && MenuHas(*dev, V4L2_CID_EXPOSURE_AUTO, V4L2_EXPOSURE_APERTURE_PRIORITY)) {
      set(V4L2_CID_EXPOSURE_AUTO, V4L2_EXPOSURE_APERTURE_PRIORITY, "exposure auto");
    } else {
      set(V4L2_CID_EXPOSURE_AUTO, V4L2_EXPOSURE_AUTO, "exposure auto");
    }
  } else if (c.exposure == "manual") {
    set(V4L2_CID_EXPOSURE_AUTO, V4L2_EXPOSURE_MANUAL, "exposure manual");
    if (c.exposure_time_100us >= 0) {
      set(V4L2_CID_EXPOSURE_ABSOLUTE, c.exposure_time_100us, "exposure time");
    }
  }
  if (c.gain >= 0) {
    if (dev->QueryControl(V4L2_CID_AUTOGAIN)) set(V4L2_CID_AUTOGAIN, 0, "gain automatic off");
    set(V4L2_CID_GAIN, c.gain, "gain");
  }
  if (c.white_balance == "auto") {
    set(V4L2_CID_AUTO_WHITE_BALANCE, 1, "white balance auto");
  } else if (c.white_balance == "manual") {
    set(V4L2_CID_AUTO_WHITE_BALANCE, 0, "white balance manual");
    if (c.white_balance_temperature_k >= 0) {
      set(V4L2_CID_WHITE_BALANCE_TEMPERATURE, c.white_balance_temperature_k,
          "white balance temperature");
    }
  }
  if (c.power_line_frequency_hz >= 0) {
    int64_t v = c.power_line_frequency_hz == 50   ? V4L2_CID_POWER_LINE_FREQUENCY_50HZ
                : c.power_line_frequency_hz == 60 ? V4L2_CID_POWER_LINE_FREQUENCY_60HZ
                                                  : V4L2_CID_POWER_LINE_FREQUENCY_DISABLED;
    set(V4L2_CID_POWER_LINE_FREQUENCY, v, "power line frequency");
  }
  return failed;
}

Result<V4l2PixelFormat> ChoosePixelFormat(const std::string& requested,
                                          const std::vector<V4l2PixelFormat>& left,
                                          const std::vector<V4l2PixelFormat>& right,
                                          const std::string& left_name,
                                          const std::string& right_name) {
  std::string req = requested;
  std::transform(req.begin(), req.end(), req.begin(),
                 [](unsigned char ch) { return static_cast<char>(std::toupper(ch)); });
  if (req == "MJPEG") req = "MJPG";
  const V4l2PixelFormat mjpg{V4L2_PIX_FMT_MJPEG}, yuyv{V4L2_PIX_FMT_YUYV}, grey{V4L2_PIX_FMT_GREY};
  if (req == "AUTO") {
    // Compressed first: two uncompressed 640x480@30 streams (2 x 147 Mbit/s) exceed what a
    // USB 2 bus reserves for isochronous video, MJPEG fits.
    for (V4l2PixelFormat f : {mjpg, yuyv, grey}) {
      if (Contains(left, f) && Contains(right, f)) return f;
    }
    return MakeError(ErrorCode::kUnsupported,
                     "pixel_format auto: the cameras have no format in common among MJPG, YUYV, "
                     "GREY (" +
                         left_name + " offers " + Join(left) + "; " + right_name + " offers " +
                         Join(right) + ")");
  }
  V4l2PixelFormat f = V4l2PixelFormat::FromString(req);
  if (!(f == mjpg || f == yuyv || f == grey)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "pixel_format '" + requested + "': expected auto, MJPG, YUYV or GREY");
  }
  if (!Contains(left, f)) {
    return MakeError(ErrorCode::kUnsupported, left_name + ": does not offer pixel format " +
                                                  f.ToString() + " (offers " + Join(left) + ")");
  }
  if (!Contains(right, f)) {
    return MakeError(ErrorCode::kUnsupported, right_name + ": does not offer pixel format " +
                                                  f.ToString() + " (offers " + Join(right) + ")");
  }
  return f;
}

std::vector<std::string> StablePathsFor(const std::string& path) {
  std::vector<std::string> out;
  std::error_code ec;
  const fs::path target = fs::canonical(path, ec);
  if (ec) return out;
  for (const char* dir : {"/dev/v4l/by-id", "/dev/v4l/by-path"}) {
    std::vector<std::string> found;
    for (const auto& e : fs::directory_iterator(dir, ec)) {
      std::error_code ec2;
      if (fs::canonical(e.path(), ec2) == target && !ec2) found.push_back(e.path().string());
    }
    std::sort(found.begin(), found.end(),
              [](const auto& a, const auto& b) { return NaturalLess(a, b); });
    out.insert(out.end(), found.begin(), found.end());
  }
  return out;
}

std::string PreferredStablePath(const std::string& path) {
  if (path.rfind("/dev/v4l/", 0) == 0) return path;  // already stable
  auto paths = StablePathsFor(path);
  return paths.empty() ? path : paths.front();
}

Status CheckCaptureDevice(const V4l2Device& dev) {
  const V4l2Capability& caps = dev.caps();
  const std::string& path = dev.path();
  if (!caps.IsCapture()) {
    std::string what;
    if (caps.IsMetadata()) {
      what =
          "a metadata node, not a video capture node (a UVC camera has two nodes; use the "
          "other /dev/videoN of it)";
    } else if (caps.IsMultiplanarCapture()) {
      what = "a multi-planar capture device, which is not supported";
    } else if (caps.IsOutput()) {
      what = "a video output device, not a capture device";
    } else {
      what = "not a video capture device";
    }
    return MakeError(ErrorCode::kInvalidArgument, path + " (" + caps.Card() + "): " + what);
  }
  if (!caps.CanStream()) {
    return MakeError(ErrorCode::kUnsupported,
                     path + " (" + caps.Card() + "): does not support streaming I/O");
  }
  return OkStatus();
}

Result<OpenedCamera> OpenCamera(const CameraRequest& req) {
  auto opened = V4l2Device::Open(req.device);
  if (!opened) return opened.error();
  if (Status s = CheckCaptureDevice(**opened); !s) return s.error();
  return ConfigureCamera(std::move(*opened), req);
}

Result<OpenedCamera> ConfigureCamera(std::unique_ptr<V4l2Device> dev, const CameraRequest& req) {
  const V4l2Capability& caps = dev->caps();
  const std::string& path = req.device;
  const auto formats = dev->PixelFormats();
  if (!Contains(formats, req.pixel_format)) {
    return MakeError(ErrorCode::kUnsupported, path + ": does not offer pixel format " +
                                                  req.pixel_format.ToString() + " (offers " +
                                                  Join(formats) + ")");
  }
  auto fmt = dev->SetFormat(req.pixel_format, static_cast<uint32_t>(req.width),
                            static_cast<uint32_t>(req.height));
  if (!fmt) return fmt.error();
  if (!(fmt->pixel_format == req.pixel_format)) {
    return MakeError(ErrorCode::kUnsupported, path + ": asked for " + req.pixel_format.ToString() +
                                                  ", the driver gave " +
                                                  fmt->pixel_format.ToString());
  }
  // vivid (and some UVC cameras) reset the rate when the format changes, so S_PARM comes after
  // S_FMT, and both are read back.
  double fps = 0.0;
  if (auto rate = dev->SetFrameRate(req.fps); rate) {
    fps = *rate;
  } else if (rate.error().code != ErrorCode::kUnsupported) {
    return rate.error();
  } else if (auto g = dev->GetFrameRate(); g) {
    fps = *g;
  }
  OpenedCamera out;
  out.unset_controls = ApplyCameraControls(dev.get(), req.controls);
  out.format = *fmt;
  out.fps = fps;
  out.info.name = caps.Card();
  out.info.device = PreferredStablePath(path);
  out.info.bus = caps.BusInfo();
  out.info.pixel_format = fmt->pixel_format.ToString();
  out.info.width = static_cast<int>(fmt->width);
  out.info.height = static_cast<int>(fmt->height);
  out.info.fps = fps;
  auto cap = V4l2Capture::Create(std::move(dev), req.buffer_count);
  if (!cap) return cap.error();
  out.capture = std::move(*cap);
  return out;
}

}  // namespace stereodist
