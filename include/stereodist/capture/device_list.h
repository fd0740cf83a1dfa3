// The V4L2 capture devices present, described so a person can pick a stereo pair.
#pragma once

#include <nlohmann/json.hpp>
#include <ostream>
#include <string>
#include <vector>

#include "stereodist/base/result.h"
#include "stereodist/capture/v4l2_format.h"

namespace stereodist {

struct CaptureDeviceDescription {
  std::string node;                       // /dev/videoN
  std::string name;                       // card name
  std::string driver;                     // e.g. "uvcvideo"
  std::string bus;                        // bus_info, e.g. "usb-0000:00:14.0-1"
  std::vector<std::string> stable_paths;  // /dev/v4l/by-id/..., /dev/v4l/by-path/...
  std::vector<V4l2FormatDescription> formats;
  std::string error;  // why the node could not be described (busy...)
};

// Every /dev/videoN that is a video capture node (metadata and output nodes left out),
// in natural order. Nodes that cannot be opened are listed with `error` set.
std::vector<CaptureDeviceDescription> ListCaptureDevices(const std::string& dev_dir = "/dev");

// The USB host controller part of a bus_info ("usb-0000:00:14.0-1" -> "0000:00:14.0"); empty
// for non-USB devices.
std::string UsbControllerOf(const std::string& bus_info);

// Human-readable listing (the `stereodist devices` text form) and its JSON form.
void PrintDeviceList(const std::vector<CaptureDeviceDescription>& devices, std::ostream& os);
nlohmann::json DeviceListToJson(const std::vector<CaptureDeviceDescription>& devices);

}  // namespace stereodist
