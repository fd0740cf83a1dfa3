#include "stereodist/design/calculator.h"

#include <fmt/printf.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <sstream>

namespace stereodist {

namespace {

// Inputs below this are not lengths or pixel counts of a camera (and would make results
// overflow); each flag also has an upper bound.
constexpr double kMinDesignValue = 1e-6;

// Checks that an optional value, if given, is finite and > 0, and at most `max` (a bound far
// beyond any real camera, so the results stay finite and the range table short).
bool CheckPositive(const std::optional<double>& v, const char* flag, std::string* error,
                   double max = 1e6) {
  if (v && !(std::isfinite(*v) && *v > 0.0)) {
    *error = std::string(flag) + " must be a positive number";
    return false;
  }
  if (v && !(*v >= kMinDesignValue && *v <= max)) {
    *error = std::string(flag) + " " + fmt::sprintf("%g", *v) + " is out of range: must be in " +
             fmt::sprintf("%g", kMinDesignValue) + ".." + fmt::sprintf("%g", max);
    return false;
  }
  return true;
}

bool CheckPositive(const std::optional<int>& v, const char* flag, std::string* error) {
  if (v && *v <= 0) {
    *error = std::string(flag) + " must be a positive number";
    return false;
  }
  if (v && *v > 1000000) {
    *error = std::string(flag) + " " + std::to_string(*v) + " is out of range: must be in 1..1e+06";
    return false;
  }
  return true;
}

// Pixel pitch in micrometres if it is given or follows from the sensor and image size.
std::optional<double> PixelPitchUm(const DesignInputs& in) {
  if (in.pixel_um) return in.pixel_um;
  if (in.sensor_width_mm && in.width_px) return *in.sensor_width_mm * 1000.0 / *in.width_px;
  if (in.sensor_height_mm && in.height_px) return *in.sensor_height_mm * 1000.0 / *in.height_px;
  return std::nullopt;
}

// Round distances (1, 1.5, 2, 3, 5, 7.5 times a power of ten) in [near_m, far_m].
std::vector<double> RoundDistances(double near_m, double far_m) {
  static const double kMantissas[] = {1.0, 1.5, 2.0, 3.0, 5.0, 7.5};
  std::vector<double> out;
  if (!(near_m > 0) || !(far_m >= near_m)) return out;
  int k0 = static_cast<int>(std::floor(std::log10(near_m))) - 1;
  int k1 = static_cast<int>(std::ceil(std::log10(far_m))) + 1;
  for (int k = k0; k <= k1; ++k) {
    for (double m : kMantissas) {
      double z = m * std::pow(10.0, k);
      if (z >= near_m * (1 - 1e-9) && z <= far_m * (1 + 1e-9)) out.push_back(z);
    }
  }
  return out;
}

}  // namespace

bool DesignInputs::IsValid(std::string* error) const {
  std::string local;
  if (error == nullptr) error = &local;
  if (!CheckPositive(focal_px, "--focal-px", error) ||
      !CheckPositive(focal_mm, "--focal-mm", error) ||
      !CheckPositive(pixel_um, "--pixel-um", error) ||
      !CheckPositive(sensor_width_mm, "--sensor-width-mm", error) ||
      !CheckPositive(sensor_height_mm, "--sensor-height-mm", error) ||
      !CheckPositive(width_px, "--width-px", error) ||
      !CheckPositive(height_px, "--height-px", error) ||
      !CheckPositive(baseline_m, "--baseline-mm/--baseline-m (in m)", error, 1e3) ||
      !CheckPositive(disparity_px, "--disparity-px", error) ||
      !CheckPositive(distance_m, "--distance-m", error, 1e9) ||
      !CheckPositive(max_disparity_px, "--max-disparity", error, 1e5)) {
    return false;
  }
  if (!(std::isfinite(sigma_disparity_px) && sigma_disparity_px > 0.0)) {
    *error = "--sigma-d must be a positive number";
    return false;
  }
  if (!CheckPositive(sigma_disparity_px, "--sigma-d", error, 1e3)) return false;
  if (focal_px && focal_mm) {
    *error = "give either --focal-px or --focal-mm, not both";
    return false;
  }
  if (!focal_px && !focal_mm) {
    *error =
        "missing focal length: give --focal-px, --focal-mm with --pixel-um (or with "
        "--sensor-width-mm and --width-px), or --calib";
    return false;
  }
  if (focal_mm && !pixel_um && !(sensor_width_mm && width_px)) {
    *error = "--focal-mm needs --pixel-um, or --sensor-width-mm with --width-px";
    return false;
  }
  if (pixel_um && sensor_width_mm && width_px) {
    double derived_um = *sensor_width_mm * 1000.0 / *width_px;
    if (std::abs(derived_um - *pixel_um) > 0.01 * *pixel_um) {
      *error = "--pixel-um " + fmt::sprintf("%g", *pixel_um) +
               " disagrees with --sensor-width-mm/--width-px (" + fmt::sprintf("%.4g", derived_um) +
               " um pixels)";
      return false;
    }
  }
  if (disparity_px && distance_m) {
    *error = "give either --disparity-px or --distance-m, not both";
    return false;
  }
  if (!baseline_m) {
    const char* needs = disparity_px       ? "--disparity-px"
                        : distance_m       ? "--distance-m"
                        : max_disparity_px ? "--max-disparity"
                                           : nullptr;
    if (needs != nullptr) {
      *error =
          std::string(needs) + " needs a baseline: give --baseline-mm, --baseline-m or --calib";
      return false;
    }
  }
  return true;
}

void ApplyCalibration(const StereoCalibration& calib, const std::string& file, DesignInputs* in) {
  if (!in->focal_px && !in->focal_mm) {
    in->focal_px = calib.FocalPx();
    in->focal_source = "from " + file;
  }
  if (!in->baseline_m) in->baseline_m = std::abs(calib.BaselineM());
  if (!in->width_px && !in->sensor_width_mm) in->width_px = calib.image_size.width;
  if (!in->height_px && !in->sensor_height_mm) in->height_px = calib.image_size.height;
}

double DepthFromDisparity(double focal_px, double baseline_m, double disparity_px) {
  return focal_px * baseline_m / disparity_px;
}

double DisparityFromDepth(double focal_px, double baseline_m, double depth_m) {
  return focal_px * baseline_m / depth_m;
}

double DepthStepM(double focal_px, double baseline_m, double depth_m) {
  return depth_m * depth_m / (focal_px * baseline_m);
}

double SigmaDepthM(double focal_px, double baseline_m, double depth_m, double sigma_disparity_px) {
  return DepthStepM(focal_px, baseline_m, depth_m) * sigma_disparity_px;
}

double FovDeg(double extent_px, double focal_px) {
  return 2.0 * std::atan(extent_px / (2.0 * focal_px)) * 180.0 / std::numbers::pi;
}

Result<DesignResult> ComputeDesign(const DesignInputs& in) {
  std::string error;
  if (!in.IsValid(&error)) return MakeError(ErrorCode::kInvalidArgument, error);

  DesignResult r;
  r.sigma_disparity_px = in.sigma_disparity_px;
  r.focal_source = in.focal_source;
  if (in.focal_px) {
    r.focal_px = *in.focal_px;
    if (r.focal_source.empty()) r.focal_source = "given";
  } else if (in.pixel_um) {
    r.focal_px = *in.focal_mm * 1000.0 / *in.pixel_um;
    r.focal_source =
        fmt::sprintf("%g mm lens", *in.focal_mm) + fmt::sprintf(", %g um pixels", *in.pixel_um);
  } else {
    r.focal_px = *in.focal_mm * *in.width_px / *in.sensor_width_mm;
    r.focal_source = fmt::sprintf("%g mm lens", *in.focal_mm) +
                     fmt::sprintf(" on a %g mm wide sensor", *in.sensor_width_mm) +
                     fmt::sprintf(" at %g px", static_cast<double>(*in.width_px));
  }
  const double f = r.focal_px;

  // Field of view: from pixels when the extent in pixels is known or follows from the
  // pixel pitch; from millimetres when only the lens and the sensor size are known.
  std::optional<double> pitch_um = PixelPitchUm(in);
  std::optional<double> width_px, height_px;
  if (in.width_px) {
    width_px = *in.width_px;
  } else if (in.sensor_width_mm && pitch_um) {
    width_px = *in.sensor_width_mm * 1000.0 / *pitch_um;
  }
  if (in.height_px) {
    height_px = *in.height_px;
  } else if (in.sensor_height_mm && pitch_um) {
    height_px = *in.sensor_height_mm * 1000.0 / *pitch_um;
  }
  if (width_px) {
    r.hfov_deg = FovDeg(*width_px, f);
  } else if (in.focal_mm && in.sensor_width_mm) {
    r.hfov_deg = FovDeg(*in.sensor_width_mm, *in.focal_mm);
  }
  if (height_px) {
    r.vfov_deg = FovDeg(*height_px, f);
  } else if (in.focal_mm && in.sensor_height_mm) {
    r.vfov_deg = FovDeg(*in.sensor_height_mm, *in.focal_mm);
  }

  r.max_disparity_px = in.max_disparity_px;
  if (!in.baseline_m) return r;
  const double b = *in.baseline_m;
  r.baseline_m = b;
  if (in.disparity_px) {
    r.disparity_px = *in.disparity_px;
    r.depth_m = DepthFromDisparity(f, b, *in.disparity_px);
  } else if (in.distance_m) {
    r.depth_m = *in.distance_m;
    r.disparity_px = DisparityFromDepth(f, b, *in.distance_m);
  }
  if (r.depth_m) {
    r.depth_step_m = DepthStepM(f, b, *r.depth_m);
    r.sigma_depth_m = SigmaDepthM(f, b, *r.depth_m, in.sigma_disparity_px);
  }
  if (in.max_disparity_px) r.min_depth_m = DepthFromDisparity(f, b, *in.max_disparity_px);

  r.table_max_disparity_px = in.max_disparity_px.value_or(kDefaultTableMaxDisparityPx);
  if (r.table_max_disparity_px > kUsefulMinDisparityPx) {
    for (double z : RoundDistances(DepthFromDisparity(f, b, r.table_max_disparity_px),
                                   DepthFromDisparity(f, b, kUsefulMinDisparityPx))) {
      r.table.push_back(RangeRow{DisparityFromDepth(f, b, z), z, DepthStepM(f, b, z),
                                 SigmaDepthM(f, b, z, in.sigma_disparity_px)});
    }
  }
  return r;
}

nlohmann::ordered_json ToJson(const DesignResult& r) {
  auto opt = [](const std::optional<double>& v) -> nlohmann::ordered_json {
    return v ? nlohmann::ordered_json(*v) : nlohmann::ordered_json(nullptr);
  };
  nlohmann::ordered_json table = nlohmann::ordered_json::array();
  for (const RangeRow& row : r.table) {
    table.push_back({{"disparity_px", row.disparity_px},
                     {"depth_m", row.depth_m},
                     {"depth_step_m", row.depth_step_m},
                     {"sigma_depth_m", row.sigma_depth_m}});
  }
  return nlohmann::ordered_json{{"focal_px", r.focal_px},
                                {"depth_m", opt(r.depth_m)},
                                {"disparity_px", opt(r.disparity_px)},
                                {"depth_step_m", opt(r.depth_step_m)},
                                {"sigma_depth_m", opt(r.sigma_depth_m)},
                                {"hfov_deg", opt(r.hfov_deg)},
                                {"vfov_deg", opt(r.vfov_deg)},
                                {"min_depth_m", opt(r.min_depth_m)},
                                {"table", table}};
}

std::string FormatText(const DesignResult& r) {
  std::ostringstream out;
  auto line = [&out](const char* label, const std::string& value, const std::string& note = "") {
    char buf[160];
    std::snprintf(buf, sizeof buf, "%-20s %-12s", label, value.c_str());
    std::string s = buf;
    if (!note.empty()) s += " " + note;
    while (!s.empty() && s.back() == ' ') s.pop_back();
    out << s << "\n";
  };
  const std::string na = "n/a";
  line("focal length", fmt::sprintf("%.1f px", r.focal_px), "(" + r.focal_source + ")");
  line("baseline", r.baseline_m ? fmt::sprintf("%.1f mm", *r.baseline_m * 1000.0) : na,
       r.baseline_m ? "" : "(give --baseline-mm, --baseline-m or --calib)");
  if (r.disparity_px) {
    line("disparity", fmt::sprintf("%.2f px", *r.disparity_px));
    line("depth", fmt::sprintf("%.3f m", *r.depth_m));
    line("depth step (1 px)", fmt::sprintf("%.3f m", *r.depth_step_m));
    line("depth sigma", fmt::sprintf("%.3f m", *r.sigma_depth_m),
         fmt::sprintf("(for a disparity sigma of %g px)", r.sigma_disparity_px));
  } else if (r.baseline_m) {
    line("disparity / depth", na, "(give --disparity-px or --distance-m)");
  }
  line("horizontal fov", r.hfov_deg ? fmt::sprintf("%.2f deg", *r.hfov_deg) : na,
       r.hfov_deg ? "" : "(give --width-px, or --sensor-width-mm with the pixel pitch)");
  line("vertical fov", r.vfov_deg ? fmt::sprintf("%.2f deg", *r.vfov_deg) : na,
       r.vfov_deg ? "" : "(give --height-px, or --sensor-height-mm with the pixel pitch)");
  if (r.baseline_m) {
    line("nearest depth", r.min_depth_m ? fmt::sprintf("%.3f m", *r.min_depth_m) : na,
         r.min_depth_m ? fmt::sprintf("(disparity search range %g px)", *r.max_disparity_px)
                       : "(give --max-disparity)");
    if (r.disparity_px && r.max_disparity_px && *r.disparity_px > *r.max_disparity_px) {
      out << "note: the disparity is beyond the search range; this distance is too near to "
             "measure\n";
    }
    if (r.disparity_px && *r.disparity_px < kUsefulMinDisparityPx) {
      out << "note: below " << kUsefulMinDisparityPx
          << " px of disparity one pixel is more than 10% of the depth\n";
    }
    out << "\n";
    out << "range table: disparity " << fmt::sprintf("%g", r.table_max_disparity_px) << " px"
        << (r.max_disparity_px ? "" : " (assumed; set --max-disparity)") << " down to "
        << kUsefulMinDisparityPx << " px (one-pixel step 10% of depth)\n";
    if (r.table.empty()) {
      out << "  (empty: the search range is below " << kUsefulMinDisparityPx << " px)\n";
    } else {
      char buf[160];
      std::snprintf(buf, sizeof buf, "  %12s %10s %14s %15s\n", "disparity_px", "depth_m",
                    "depth_step_m", "sigma_depth_m");
      out << buf;
      for (const RangeRow& row : r.table) {
        std::snprintf(buf, sizeof buf, "  %12.2f %10.3f %14.4f %15.4f\n", row.disparity_px,
                      row.depth_m, row.depth_step_m, row.sigma_depth_m);
        out << buf;
      }
    }
  }
  return out.str();
}

}  // namespace stereodist
