// Stereo design calculator: focal length in pixels, depth from disparity and back, depth
// resolution and uncertainty, field of view, nearest measurable distance, and a range table.
// The math of `stereodist calc`; pure functions, safe to call from any thread.
#pragma once

#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "stereodist/base/result.h"
#include "stereodist/io/calibration.h"

namespace stereodist {

// What the user gave. Every length is optional; ComputeDesign decides what can be derived.
// The focal length comes from exactly one of: focal_px; focal_mm with pixel_um; focal_mm
// with sensor_width_mm and width_px; or a calibration (ApplyCalibration).
struct DesignInputs {
  std::optional<double> focal_px;          // rectified focal length, px
  std::optional<double> focal_mm;          // lens focal length, mm
  std::optional<double> pixel_um;          // pixel pitch, micrometres (square pixels)
  std::optional<double> sensor_width_mm;   // active sensor width, mm
  std::optional<double> sensor_height_mm;  // active sensor height, mm
  std::optional<int> width_px;             // image width, px
  std::optional<int> height_px;            // image height, px
  std::optional<double> baseline_m;        // distance between the optical centres, m
  std::optional<double> disparity_px;      // a disparity to turn into a depth, px
  std::optional<double> distance_m;        // a distance to turn into a disparity, m
  std::optional<double> max_disparity_px;  // disparity search range (largest disparity), px
  double sigma_disparity_px = 0.25;        // disparity uncertainty (1 sigma), px
  std::string focal_source;                // how the focal length was given, for the report

  // Checks signs and which combinations are complete; `error` names the flag at fault
  // ("--baseline-mm must be > 0"). Flags are named as `stereodist calc` spells them.
  bool IsValid(std::string* error) const;
};

// Fills focal_px, baseline_m, width_px and height_px from a calibration wherever the
// inputs do not already give them (explicit values override the file). `file` is used
// only in focal_source.
void ApplyCalibration(const StereoCalibration& calib, const std::string& file,
                      DesignInputs* inputs);

// One row of the range table.
struct RangeRow {
  double disparity_px = 0.0;   // px
  double depth_m = 0.0;        // m
  double depth_step_m = 0.0;   // depth change for one pixel of disparity at this depth, m
  double sigma_depth_m = 0.0;  // depth uncertainty for sigma_disparity_px, m
};

// Everything `stereodist calc` reports. Unavailable values are empty (null in JSON).
struct DesignResult {
  double focal_px = 0.0;
  std::string focal_source;
  std::optional<double> baseline_m;
  double sigma_disparity_px = 0.25;
  std::optional<double> depth_m;
  std::optional<double> disparity_px;
  std::optional<double> depth_step_m;   // Z^2 / (f B)
  std::optional<double> sigma_depth_m;  // Z^2 sigma_d / (f B)
  std::optional<double> hfov_deg;
  std::optional<double> vfov_deg;
  std::optional<double> max_disparity_px;  // as given
  std::optional<double> min_depth_m;       // f B / max_disparity_px
  // The range table spans disparities from table_max_disparity_px (the search range, or
  // kDefaultTableMaxDisparityPx when none is given) down to kUsefulMinDisparityPx, where the
  // one-pixel depth step reaches 10% of the depth. Rows sit at round distances.
  double table_max_disparity_px = 0.0;
  std::vector<RangeRow> table;
};

inline constexpr double kDefaultTableMaxDisparityPx = 128.0;  // a common SGBM search range
inline constexpr double kUsefulMinDisparityPx = 10.0;         // one-pixel step = 10% of Z

// Depth of disparity d: Z = f B / d. Disparity of depth Z: d = f B / Z.
double DepthFromDisparity(double focal_px, double baseline_m, double disparity_px);
double DisparityFromDepth(double focal_px, double baseline_m, double depth_m);
// One-pixel depth step Z^2 / (f B) and its sigma-scaled version Z^2 sigma_d / (f B).
double DepthStepM(double focal_px, double baseline_m, double depth_m);
double SigmaDepthM(double focal_px, double baseline_m, double depth_m, double sigma_disparity_px);
// Field of view over `extent_px` pixels: 2 atan(extent / (2 f)), in degrees.
double FovDeg(double extent_px, double focal_px);

// Validates (kInvalidArgument with IsValid's message) and computes.
Result<DesignResult> ComputeDesign(const DesignInputs& inputs);

// The JSON object with exactly the keys focal_px, depth_m, disparity_px, depth_step_m,
// sigma_depth_m, hfov_deg, vfov_deg, min_depth_m, table (null where unavailable). Each table
// row has disparity_px, depth_m, depth_step_m, sigma_depth_m.
nlohmann::ordered_json ToJson(const DesignResult& r);

// The human-readable report, several lines ending in '\n'.
std::string FormatText(const DesignResult& r);

}  // namespace stereodist
