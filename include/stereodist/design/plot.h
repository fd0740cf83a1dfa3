// The `stereodist calc --plot` figure: disparity versus distance with the +-sigma_d band and
// the current point (top panel), and the depth uncertainty sigma_Z and one-pixel depth step
// versus distance (bottom panel). PNG is drawn with OpenCV, SVG is written as text.
#pragma once

#include <filesystem>
#include <string>

#include "stereodist/base/result.h"
#include "stereodist/design/calculator.h"

namespace stereodist {

struct PlotOptions {
  int width_px = 900;   // figure width, px (>= 400)
  int height_px = 720;  // figure height, px (>= 400)

  bool IsValid(std::string* error) const;
};

// What the figure shows, in data units; exposed so tests can check the axes.
struct PlotLayout {
  double fb_px_m = 0.0;    // focal_px * baseline_m
  double x_max_m = 0.0;    // distance axis 0 .. x_max_m
  double y_max_px = 0.0;   // disparity axis 0 .. y_max_px
  double near_m = 0.0;     // the curve starts here (top of the disparity axis)
  double far_m = 0.0;      // and ends here
  double err_max_m = 0.0;  // uncertainty axis 0 .. err_max_m
};

// Fails with kInvalidArgument if the result has no baseline (nothing to plot).
Result<PlotLayout> ComputePlotLayout(const DesignResult& r);

// The figure as SVG text or as PNG bytes.
Result<std::string> RenderPlotSvg(const DesignResult& r, const PlotOptions& options = {});
Result<std::string> RenderPlotPng(const DesignResult& r, const PlotOptions& options = {});

// Writes the figure to `path`, as PNG or SVG by its extension (.png, .svg; anything else is
// kInvalidArgument naming the file). Atomic; an existing file is replaced only with `force`.
Status WritePlot(const std::filesystem::path& path, const DesignResult& r, bool force,
                 const PlotOptions& options = {});

}  // namespace stereodist
