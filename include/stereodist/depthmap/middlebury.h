// Middlebury 2014 stereo benchmark files: the calib.txt of a scene as a StereoCalibration,
// so `depthmap --middlebury-calib calib.txt` runs on the public benchmark in one line.
#pragma once

#include <filesystem>
#include <string>

#include "stereodist/base/result.h"
#include "stereodist/depthmap/depthmap.h"
#include "stereodist/io/calibration.h"

namespace stereodist {

// A Middlebury calib.txt: cam0, cam1 (3x3), doffs (px), baseline (mm), width, height,
// ndisp, and optional vmin, vmax (px).
struct MiddleburyCalib {
  StereoCalibration calib;              // see MiddleburyToCalibration
  double doffs_px = 0.0;                // cx1 - cx0 (Middlebury: Z = baseline f / (d + doffs))
  int ndisp = 0;                        // bound on the disparity, px
  double vmin_px = 0.0, vmax_px = 0.0;  // disparity range of the scene (0, 0 if absent)
};

// Parses calib.txt. The images are rectified already, so the calibration is what a user
// would give for such a pair: M1 = cam0, M2 = cam1, D zero, R identity,
// T = (-baseline, 0, 0) in metres, image size width x height; R1 R2 P1 P2 Q follow from
// stereoRectify (and a RectifiedView::kFullLeft rectifier replaces P1 P2 with cam0 and cam1,
// keeping doffs). Errors (kNotFound, kCorrupt) name the file and the key.
Result<MiddleburyCalib> LoadMiddleburyCalib(const std::filesystem::path& path);
// The same from the text of a calib.txt; `where` names it in errors.
Result<MiddleburyCalib> ParseMiddleburyCalib(const std::string& text, const std::string& where);

// Depth map options for a Middlebury scene: the whole left view (RectifiedView::kFullLeft)
// and the disparity search 0 .. ndisp (rounded up to a multiple of 16), the rest default.
DepthMapOptions MiddleburyDepthMapOptions(const MiddleburyCalib& mc);

}  // namespace stereodist
