// stereodist devices: lists the V4L2 capture devices (name, bus, stable paths, formats, sizes,
// frame rates) so a person can pick the two cameras of a stereo pair.
#include <cstdio>
#include <memory>
#include <sstream>
#include <string>

#include "stereodist/app/commands.h"
#include "stereodist/base/output.h"
#include "stereodist/capture/device_list.h"

namespace stereodist {

namespace {
struct DevicesFlags {
  std::string format = "text";
  std::string dev_dir = "/dev";
};
}  // namespace

void RegisterDevicesCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<DevicesFlags>();
  auto* sub = app.add_subcommand(
      "devices", "List the video capture devices with their formats, sizes and frame rates");
  sub->add_option("--format", args->format, "Output: text or json")
      ->check(CLI::IsMember({"text", "json"}));
  sub->callback([args, exit_code] {
    const auto devices = ListCaptureDevices(args->dev_dir);
    std::ostringstream text;
    if (args->format == "json") {
      text << DeviceListToJson(devices).dump(2) << "\n";
    } else {
      PrintDeviceList(devices, text);
    }
    // A closed pipe or a full disk is reported, not lost.
    if (Status s = WriteStdout(text.str()); !s) {
      std::fprintf(stderr, "stereodist devices: error: %s\n", s.error().message.c_str());
      *exit_code = ExitCodeFor(s.error());
      return;
    }
    *exit_code = 0;
  });
}

}  // namespace stereodist
