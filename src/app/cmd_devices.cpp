// stereodist devices: lists the V4L2 capture devices (name, bus, stable paths, formats, sizes,
// frame rates) so a person can pick the two cameras of a stereo pair.
#include <cstdio>
#include <iostream>
#include <memory>
#include <string>

#include "stereodist/app/commands.h"
#include "stereodist/capture/device_list.h"

namespace stereodist {

namespace {
struct DevicesArgs {
  std::string format = "text";
  std::string dev_dir = "/dev";
};
}  // namespace

void RegisterDevicesCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<DevicesArgs>();
  auto* sub = app.add_subcommand(
      "devices", "List the video capture devices with their formats, sizes and frame rates");
  sub->add_option("--format", args->format, "Output: text or json")
      ->check(CLI::IsMember({"text", "json"}));
  sub->callback([args, exit_code] {
    const auto devices = ListCaptureDevices(args->dev_dir);
    if (args->format == "json") {
      std::cout << DeviceListToJson(devices).dump(2) << "\n";
    } else {
      PrintDeviceList(devices, std::cout);
    }
    std::cout.flush();
    *exit_code = std::cout ? 0 : 1;
  });
}

}  // namespace stereodist
