// `stereodist calc`: the stereo design calculator (focal length, depth and disparity, depth
// resolution and uncertainty, field of view, nearest distance, range table, plot).
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include "stereodist/app/commands.h"
#include "stereodist/base/output.h"
#include "stereodist/design/calculator.h"
#include "stereodist/design/plot.h"
#include "stereodist/io/calibration.h"

namespace stereodist {

namespace {

struct CalcFlags {
  double focal_px = 0, focal_mm = 0, pixel_um = 0, sensor_width_mm = 0, sensor_height_mm = 0;
  int width_px = 0, height_px = 0;
  double baseline_mm = 0, baseline_m = 0, disparity_px = 0, distance_m = 0, max_disparity_px = 0;
  double sigma_d = 0.25;
  std::string calib;
  std::string format = "text";
  std::string plot;
  bool force = false;
};

int RunCalc(const CLI::App& cmd, const CalcFlags& f) {
  auto given = [&cmd](const char* name) { return cmd.count(name) > 0; };
  DesignInputs in;
  if (given("--focal-px")) in.focal_px = f.focal_px;
  if (given("--focal-mm")) in.focal_mm = f.focal_mm;
  if (given("--pixel-um")) in.pixel_um = f.pixel_um;
  if (given("--sensor-width-mm")) in.sensor_width_mm = f.sensor_width_mm;
  if (given("--sensor-height-mm")) in.sensor_height_mm = f.sensor_height_mm;
  if (given("--width-px")) in.width_px = f.width_px;
  if (given("--height-px")) in.height_px = f.height_px;
  if (given("--baseline-mm") && given("--baseline-m")) {
    std::fprintf(stderr, "stereodist calc: give either --baseline-mm or --baseline-m, not both\n");
    return 2;
  }
  if (given("--baseline-mm")) in.baseline_m = f.baseline_mm / 1000.0;
  if (given("--baseline-m")) in.baseline_m = f.baseline_m;
  if (given("--disparity-px")) in.disparity_px = f.disparity_px;
  if (given("--distance-m")) in.distance_m = f.distance_m;
  if (given("--max-disparity")) in.max_disparity_px = f.max_disparity_px;
  in.sigma_disparity_px = f.sigma_d;

  // Check signs before the calibration fills gaps, so the message names the user's flag.
  std::string error;
  if (!f.calib.empty()) {
    DesignInputs probe = in;
    if (!probe.focal_px && !probe.focal_mm) probe.focal_px = 1.0;
    if (!probe.baseline_m) probe.baseline_m = 1.0;
    if (!probe.IsValid(&error)) {
      std::fprintf(stderr, "stereodist calc: %s\n", error.c_str());
      return 2;
    }
    Result<StereoCalibration> calib = LoadCalibration(f.calib);
    if (!calib) {
      std::fprintf(stderr, "stereodist calc: %s\n", calib.error().message.c_str());
      return 2;
    }
    ApplyCalibration(*calib, f.calib, &in);
  }
  Result<DesignResult> r = ComputeDesign(in);
  if (!r) {
    std::fprintf(stderr, "stereodist calc: %s\n", r.error().message.c_str());
    return 2;
  }
  if (!f.plot.empty()) {
    // Refuse before printing anything, so a failed run leaves no half a result.
    std::error_code ec;
    if (!f.force && std::filesystem::exists(f.plot, ec)) {
      std::fprintf(stderr, "stereodist calc: %s: exists; pass --force to overwrite it\n",
                   f.plot.c_str());
      return 2;
    }
    if (Result<PlotLayout> l = ComputePlotLayout(*r); !l) {
      std::fprintf(stderr, "stereodist calc: %s\n", l.error().message.c_str());
      return 2;
    }
  }
  const std::string text = f.format == "json" ? ToJson(*r).dump(2) + "\n" : FormatText(*r);
  if (Status s = WriteStdout(text); !s) {
    std::fprintf(stderr, "stereodist calc: error: %s\n", s.error().message.c_str());
    return ExitCodeFor(s.error());
  }
  if (!f.plot.empty()) {
    if (Status s = WritePlot(f.plot, *r, f.force); !s) {
      std::fprintf(stderr, "stereodist calc: %s\n", s.error().message.c_str());
      return s.error().code == ErrorCode::kInvalidArgument ? 2 : 1;
    }
    std::fprintf(stderr, "stereodist calc: plot written to %s\n", f.plot.c_str());
  }
  return 0;
}

}  // namespace

void RegisterCalcCommand(CLI::App& app, int* exit_code) {
  auto flags = std::make_shared<CalcFlags>();
  CLI::App* cmd = app.add_subcommand(
      "calc",
      "stereo design calculator: focal length in px, depth from disparity (or disparity from "
      "distance), depth step and uncertainty, field of view, nearest distance, range table");
  cmd->add_option("--focal-px", flags->focal_px, "focal length in pixels");
  cmd->add_option("--focal-mm", flags->focal_mm,
                  "lens focal length in mm (with --pixel-um, or --sensor-width-mm and --width-px)");
  cmd->add_option("--pixel-um", flags->pixel_um, "pixel pitch in micrometres");
  cmd->add_option("--sensor-width-mm", flags->sensor_width_mm, "active sensor width in mm");
  cmd->add_option("--sensor-height-mm", flags->sensor_height_mm, "active sensor height in mm");
  cmd->add_option("--width-px", flags->width_px, "image width in pixels");
  cmd->add_option("--height-px", flags->height_px, "image height in pixels");
  cmd->add_option("--calib", flags->calib,
                  "calibration file: focal length, baseline and image size (flags override it)");
  cmd->add_option("--baseline-mm", flags->baseline_mm, "baseline in mm");
  cmd->add_option("--baseline-m", flags->baseline_m, "baseline in m");
  cmd->add_option("--disparity-px", flags->disparity_px, "disparity in px: gives the depth");
  cmd->add_option("--distance-m", flags->distance_m, "distance in m: gives the disparity");
  cmd->add_option("--sigma-d", flags->sigma_d, "disparity uncertainty (1 sigma) in px")
      ->capture_default_str();
  cmd->add_option("--max-disparity", flags->max_disparity_px,
                  "disparity search range in px: gives the nearest measurable distance");
  cmd->add_option("--format", flags->format, "output format")
      ->check(CLI::IsMember({"text", "json"}))
      ->capture_default_str();
  cmd->add_option("--plot", flags->plot,
                  "write the disparity-versus-distance figure to FILE.png or FILE.svg");
  cmd->add_flag("--force", flags->force, "overwrite an existing --plot file");
  cmd->callback([cmd, flags, exit_code] { *exit_code = RunCalc(*cmd, *flags); });
}

}  // namespace stereodist
