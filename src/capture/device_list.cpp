#include "stereodist/capture/device_list.h"

#include <spdlog/fmt/fmt.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <sstream>

#include "stereodist/base/files.h"
#include "stereodist/capture/v4l2_camera.h"
#include "stereodist/capture/v4l2_device.h"

namespace stereodist {

namespace fs = std::filesystem;

namespace {

// The formats stereodist can capture (see LiveOptions::pixel_format).
bool Usable(V4l2PixelFormat f) {
  return f.fourcc == V4L2_PIX_FMT_MJPEG || f.fourcc == V4L2_PIX_FMT_YUYV ||
         f.fourcc == V4L2_PIX_FMT_GREY;
}

std::string FpsList(const V4l2FrameSize& s) {
  std::string out;
  if (s.stepwise_fps && s.fps.size() == 2) {
    return fmt::format("{:g}..{:g} fps", s.fps[1], s.fps[0]);
  }
  for (double f : s.fps) out += (out.empty() ? "" : "/") + fmt::format("{:g}", f);
  return out.empty() ? "? fps" : out + " fps";
}

}  // namespace

std::string UsbControllerOf(const std::string& bus_info) {
  if (bus_info.rfind("usb-", 0) != 0) return "";
  std::string rest = bus_info.substr(4);
  size_t dash = rest.rfind('-');
  return dash == std::string::npos ? rest : rest.substr(0, dash);
}

std::vector<CaptureDeviceDescription> ListCaptureDevices(const std::string& dev_dir) {
  std::vector<std::string> nodes;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dev_dir, ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("video", 0) == 0 && name.size() > 5 &&
        std::all_of(name.begin() + 5, name.end(), ::isdigit)) {
      nodes.push_back(e.path().string());
    }
  }
  std::sort(nodes.begin(), nodes.end(),
            [](const auto& a, const auto& b) { return NaturalLess(a, b); });
  std::vector<CaptureDeviceDescription> out;
  for (const auto& node : nodes) {
    CaptureDeviceDescription d;
    d.node = node;
    d.stable_paths = StablePathsFor(node);
    auto dev = V4l2Device::Open(node);
    if (!dev) {
      d.error = dev.error().message;
      out.push_back(std::move(d));
      continue;
    }
    const V4l2Capability& caps = (*dev)->caps();
    if (!caps.IsCapture()) continue;  // UVC metadata nodes, output nodes, ...
    d.name = caps.Card();
    d.driver = caps.Driver();
    d.bus = caps.BusInfo();
    auto formats = (*dev)->EnumerateFormats();
    if (formats) {
      d.formats = std::move(*formats);
    } else {
      d.error = formats.error().message;
    }
    out.push_back(std::move(d));
  }
  return out;
}

void PrintDeviceList(const std::vector<CaptureDeviceDescription>& devices, std::ostream& os) {
  if (devices.empty()) {
    os << "No video capture devices found (no /dev/video* capture node).\n";
    return;
  }
  std::map<std::string, std::vector<std::string>> by_controller;
  for (const auto& d : devices) {
    os << d.node;
    if (!d.name.empty()) os << ": " << d.name;
    if (!d.driver.empty() || !d.bus.empty()) {
      os << " (driver " << d.driver << ", bus " << d.bus << ")";
    }
    os << "\n";
    if (!d.error.empty()) {
      os << "  error: " << d.error << "\n\n";
      continue;
    }
    if (d.stable_paths.empty()) {
      os << "  stable path: none (no udev /dev/v4l links); use " << d.node << "\n";
    } else {
      for (const auto& p : d.stable_paths) os << "  stable path: " << p << "\n";
    }
    std::string others;
    bool any_usable = false;
    for (const auto& f : d.formats) {
      if (!Usable(f.pixel_format)) {
        others += (others.empty() ? "" : " ") + f.pixel_format.ToString();
        continue;
      }
      any_usable = true;
      os << fmt::format("  {:<4}  {}{}\n", f.pixel_format.ToString(), f.description,
                        f.stepwise_sizes ? " (any size in the range)" : "");
      for (const auto& s : f.sizes) {
        os << fmt::format("        {}x{} @ {}\n", s.width, s.height, FpsList(s));
      }
    }
    if (!others.empty()) os << "  other formats (not used by stereodist): " << others << "\n";
    if (!any_usable) os << "  (offers none of MJPG, YUYV, GREY: cannot be used)\n";
    std::string ctl = UsbControllerOf(d.bus);
    if (!ctl.empty()) by_controller[ctl].push_back(d.node);
    os << "\n";
  }
  os << "Pick two cameras of the same model as --left and --right (or capture.left_device/"
        "right_device); prefer the stable paths, they survive replugging.\n";
  for (const auto& [ctl, nodes] : by_controller) {
    if (nodes.size() < 2) continue;
    std::string list;
    for (const auto& n : nodes) list += (list.empty() ? "" : ", ") + n;
    os << "Note: " << list << " share USB controller " << ctl
       << "; two uncompressed streams rarely fit one USB 2 bus: use MJPG, or another controller.\n";
  }
}

nlohmann::json DeviceListToJson(const std::vector<CaptureDeviceDescription>& devices) {
  nlohmann::json arr = nlohmann::json::array();
  for (const auto& d : devices) {
    nlohmann::json j;
    j["node"] = d.node;
    j["name"] = d.name;
    j["driver"] = d.driver;
    j["bus"] = d.bus;
    j["usb_controller"] = UsbControllerOf(d.bus);
    j["stable_paths"] = d.stable_paths;
    if (!d.error.empty()) j["error"] = d.error;
    nlohmann::json formats = nlohmann::json::array();
    for (const auto& f : d.formats) {
      nlohmann::json jf;
      jf["fourcc"] = f.pixel_format.ToString();
      jf["description"] = f.description;
      jf["compressed"] = f.compressed;
      jf["usable"] = Usable(f.pixel_format);
      jf["stepwise_sizes"] = f.stepwise_sizes;
      nlohmann::json sizes = nlohmann::json::array();
      for (const auto& s : f.sizes) {
        sizes.push_back({{"width", s.width},
                         {"height", s.height},
                         {"fps", s.fps},
                         {"stepwise_fps", s.stepwise_fps}});
      }
      jf["sizes"] = sizes;
      formats.push_back(jf);
    }
    j["formats"] = formats;
    arr.push_back(j);
  }
  return arr;
}

}  // namespace stereodist
