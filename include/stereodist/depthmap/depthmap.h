// Full-frame depth maps: rectify a calibrated pair, match with StereoSGBM (left-right check,
// speckle filtering, optional WLS filtering from opencv-contrib ximgproc), turn disparity
// into depth. The engine behind `stereodist depthmap`. Functions are safe to call from any
// thread (each call makes its own matchers).
#pragma once

#include <opencv2/core.hpp>
#include <optional>
#include <string>

#include "stereodist/base/result.h"
#include "stereodist/io/calibration.h"
#include "stereodist/stereo/rectifier.h"

namespace stereodist {

// Whether WLS can be used: this build has opencv-contrib's ximgproc headers and its library
// loads (the first call loads it, with GDAL behind it: call it only when WLS may be used).
bool DepthMapHasWls();

enum class WlsMode {
  kOff,   // raw SGBM disparities after the left-right check and speckle filter
  kOn,    // fill small holes with the WLS-filtered disparity (valid pixels are kept as they
          // are); an error if unavailable
  kAuto,  // kOn when this build has ximgproc, else kOff
};

// Parses "off", "on", "auto".
Result<WlsMode> ParseWlsMode(const std::string& s);
const char* WlsModeName(WlsMode m);

enum class SubpixelMethod {
  kOff,          // SGBM's own values
  kCostCurve,    // equiangular fit on the window SAD at the whole disparities around SGBM's
  kGaussNewton,  // Gauss-Newton on a window with gain and offset (RefineSubpixel)
};

struct DepthMapOptions {
  // Disparity search range. When num_disparities is unset, the range follows from
  // min_depth_m and max_depth_m and the calibration's focal length and baseline.
  // Which rectified views: the calibration's R1..Q as given, or new P1 P2 that keep the
  // whole left view (see RectifiedView).
  RectifiedView view = RectifiedView::kAsCalibrated;
  std::optional<int> min_disparity_px;  // smallest disparity searched, px
  std::optional<int> num_disparities;   // number of disparities searched, a multiple of 16
  double min_depth_m = 0.4;             // nearest depth searched (sets the largest disparity), m
  double max_depth_m = 0.0;             // farthest depth searched, m; 0 = infinity
  int block_size_px = 3;                // SGBM matching block, odd, 1..31
  std::string mode = "sgbm";            // "sgbm", "3way" or "hh" (OpenCV StereoSGBM modes)
  int uniqueness_ratio_pct = 10;        // best cost must beat the second best by this, %
  bool lr_check = true;                 // left-right consistency check (right map from SGBM)
  double lr_max_diff_px = 1.0;          // largest left-right disagreement kept, px
  int speckle_window_px = 100;          // speckle filter: blobs smaller than this are removed
  int speckle_range_px = 2;             // disparity variation within one blob, px
  bool match_color = false;             // SGBM on the colour images (else grey: as good, faster)
  int p1_per_px = 8;                    // SGBM P1 = this * channels * block^2
  int p2_per_px = 32;                   // SGBM P2 = this * channels * block^2
  // Sub-pixel refinement of SGBM's parabola values. On ideal rendered pairs SGBM pixel-locks
  // (2 % median depth error) and Gauss-Newton removes it; on the real Middlebury scenes both
  // refinements raise the median error (0.179 px without, 0.185 Gauss-Newton at block 3),
  // so MiddleburyDepthMapOptions turns it off.
  SubpixelMethod subpixel = SubpixelMethod::kGaussNewton;
  int subpixel_window_px = 5;  // refinement window side, odd, 3..21
  // Confidence-aware hole filling: invalid pixels inside the left view get a value where the
  // valid pixels around them agree along the row and the column (see FillHoles); valid
  // pixels are never changed.
  bool fill_holes = true;
  double fill_max_step_px = 1.0;  // ends of a hole closer than this are joined by a ramp, px
  WlsMode wls = WlsMode::kOff;    // WLS filtering (see WlsMode)
  double wls_lambda = 8000.0;     // WLS regularisation
  double wls_sigma_color = 1.5;   // WLS edge sensitivity
  int wls_fill_max_px = 400;      // invalid blobs up to this many pixels are filled by WLS

  bool IsValid(std::string* error) const;
};

// The disparity search interval actually used: [min_disparity_px, min + num).
struct DisparityRange {
  int min_disparity_px = 0;
  int num_disparities = 16;
  std::string note;  // non-empty when the range had to be clamped (says why)
};

// Chooses the search range for `calib` (explicit values in `options` win). Disparity of a
// point at depth Z is f B / Z + (cx1 - cx2) in the rectified pair. kInvalidArgument if the
// explicit range does not fit the image or the depth range is empty.
Result<DisparityRange> ChooseDisparityRange(const StereoCalibration& calib,
                                            const DepthMapOptions& options);

// A computed depth map, all images in rectified left pixels.
struct DepthMap {
  cv::Mat disparity_px;  // CV_32F, +inf where invalid
  cv::Mat depth_m;       // CV_32F, Z in metres, +inf where invalid
  cv::Mat left_rect;     // CV_8UC3, the rectified left image (colours the point cloud)
  cv::Mat left_valid;    // CV_8UC1, 255 where the rectified left pixel has a camera pixel
  // The calibration with the R1 R2 P1 P2 Q the images were rectified with: maps every
  // output pixel back to the cameras.
  StereoCalibration rectification;
  DisparityRange range;
  bool wls_applied = false;
  cv::Mat filled;  // CV_8UC1, 255 where the disparity was filled in rather than measured
  double filled_fraction = 0.0;  // filled pixels / all pixels
  double focal_px = 0.0;         // rectified focal length (P1), px
  double baseline_m = 0.0;       // m
  double cx_px = 0.0;            // rectified left principal point, px
  double cy_px = 0.0;
  double doffs_px = 0.0;        // cx1 - cx2: disparity of a point at infinity, px
  double valid_fraction = 0.0;  // valid pixels / all pixels
  double rectify_ms = 0.0, match_ms = 0.0, filter_ms = 0.0, total_ms = 0.0;

  // The 3D point of pixel (x, y) with disparity d in the rectified left camera frame
  // (X right, Y down, Z forward), metres.
  cv::Point3f PointAt(int x, int y) const;
};

// What ComputeDisparity did and how long it took.
struct DisparityStats {
  bool wls_applied = false;
  double match_ms = 0.0;          // both SGBM passes
  double filter_ms = 0.0;         // left-right check, sub-pixel refinement and WLS
  double refined_fraction = 0.0;  // share of valid disparities the refinement moved
};

// Fills the invalid pixels of `disparity_px` inside `valid_area` (255: the pixel sees the
// scene; empty: everywhere) from the valid ones around them: along its row and its column a
// hole whose two ends agree within max_step_px gets the ramp between them, otherwise the
// smaller disparity; a pixel is filled only where the row and the column values agree
// within max_step_px (their mean). Valid pixels are not changed. Returns the filled mask.
cv::Mat FillHoles(const cv::Mat& valid_area, double max_step_px, cv::Mat* disparity_px);

// Refines each finite disparity in place on the matching cost curve: the window SAD at the
// whole disparities k - 1, k, k + 1 around it (k rounded), an equiangular fit (the bias-free
// model for absolute differences) where k is the minimum. Returns the share moved.
double RefineOnCostCurve(const cv::Mat& left, const cv::Mat& right, int window_px,
                         cv::Mat* disparity_px);

// SGBM on an already rectified pair (8-bit, 1 or 3 channels, same size) with the given
// range; the result is CV_32F disparity in px with +inf where invalid. `valid_area`
// (optional) limits hole filling; `filled` (optional) gets the filled pixels' mask.
// `stats` may be null.
Result<cv::Mat> ComputeDisparity(const cv::Mat& left_rect, const cv::Mat& right_rect,
                                 const DisparityRange& range, const DepthMapOptions& options,
                                 DisparityStats* stats = nullptr,
                                 const cv::Mat& valid_area = cv::Mat(), cv::Mat* filled = nullptr);

// Refines each finite disparity of `disparity_px` (left view, px) in place by minimising
// sum (L(x) - a R(x - d) - b)^2 over a window_px square (Gauss-Newton on d, a, b). A pixel
// whose window lacks texture, leaves the image or whose refinement moves by more than 1 px
// keeps its value. `left` and `right` are 8-bit grey. Returns the share of pixels moved.
double RefineSubpixel(const cv::Mat& left, const cv::Mat& right, int window_px,
                      cv::Mat* disparity_px);

// Z = f B / (d - doffs); +inf where the disparity is invalid or not beyond doffs.
cv::Mat DisparityToDepth(const cv::Mat& disparity_px, double focal_px, double baseline_m,
                         double doffs_px);

// Rectify, match, depth. Errors: kInvalidArgument for bad options, sizes that do not match
// the calibration, or a calibration with the right camera on the left; kInternal for an
// OpenCV failure.
Result<DepthMap> ComputeDepthMap(const StereoCalibration& calib, const cv::Mat& left,
                                 const cv::Mat& right, const DepthMapOptions& options);

}  // namespace stereodist
