// Disparity of one face, measured only inside the face region of a rectified pair (no
// full-frame disparity map), with an uncertainty estimated from the measurement itself.
//
// Method, per face:
//  1. Scale: the pair is area-downscaled by 2^k until the inner face region is at most
//     max_inner_width_px wide, so the cost per face is about constant and near faces are
//     not measured on more pixels than they need.
//  2. Coarse: ZNCC of the whole inner-face patch along the epipolar line over the disparity
//     range the depth range allows; rejects a face with no clear peak or one at the range end.
//  3. Dense: per-pixel ZNCC (gain/offset invariant) in a small window around the coarse
//     disparity, a left-right consistency check on the same cost volume, and a three-point
//     subpixel estimate; a robust (Tukey IRLS) quadratic surface fitted to these disparities
//     rejects outliers (background in the box corners, hair, occlusions, mismatches).
//  4. Refinement: Gauss-Newton over the whole inlier patch of a photometric model
//     L(x, y) = a * R(x - d(x, y), y) + b with d a quadratic surface: continuous parameters,
//     so no locking to integer disparities. The disparity of the face centre point is d(0, 0).
//  5. Uncertainty: a cluster-robust (block sandwich) covariance of d(0, 0), which accounts for
//     noise that is correlated between neighbouring pixels (JPEG blocks, smoothing), plus the
//     effect of the face centre's position uncertainty on a slanted face, plus a floor.
#pragma once

#include <opencv2/core.hpp>
#include <string>

#include "stereodist/stereo/rectifier.h"

namespace stereodist {

struct RoiDisparityOptions {
  double inner_width_frac = 0.56;     // width of the measured inner face, fraction of box width
  double inner_height_frac = 0.64;    // height of the inner face, fraction of box height
  double inner_center_y_frac = 0.56;  // vertical centre of the inner face (0 box top, 1 bottom)
  double center_y_frac = 0.5;         // height of the reported face centre point in the box
  int max_inner_width_px = 56;        // px at the measuring scale; larger faces are downscaled
  int window_radius_px = 3;           // px; ZNCC window is (2r+1)^2 at the measuring scale
  double min_coarse_zncc = 0.3;       // whole-patch ZNCC below this: no match
  double min_zncc = 0.5;              // per-pixel matches below this ZNCC are rejected
  double min_texture_grey = 1.5;      // grey levels; windows with less std dev are rejected
  double lr_tolerance_px = 1.0;       // px at the measuring scale, left-right check
  double relief_frac = 0.12;          // dense search +- this fraction of the disparity
  int min_relief_px = 2;              // px at the measuring scale, dense search at least +- this
  double presmooth_sigma_px = 0.7;    // px at the measuring scale, Gaussian before matching
  int refine_iterations = 8;          // Gauss-Newton iterations (0 = dense estimate only)
  double min_valid_fraction = 0.2;    // fraction of inner pixels that must pass all checks
  double sigma_floor_px = 0.012;      // px (full resolution), smallest disparity sigma reported
  double center_sigma_frac = 0.02;    // face centre position uncertainty, fraction of box width

  bool IsValid(std::string* error) const;
};

enum class DisparityStatus {
  kOk,
  kOutsideImage,  // the face region (or its match) is mostly outside the image
  kOutOfRange,    // the best match is at an end of the disparity range: nearer/farther than allowed
  kNoMatch,       // no clear match along the epipolar line
  kNoTexture,     // too few pixels passed the texture, ZNCC and left-right checks
};

const char* DisparityStatusName(DisparityStatus status);

// The measurement of one face. Pixel quantities are at full resolution, rectified left image.
struct FaceDisparity {
  DisparityStatus status = DisparityStatus::kNoMatch;
  double disparity_px = 0.0;    // disparity of the face centre point
  double sigma_px = 0.0;        // its standard uncertainty (noise, centre position, floor)
  double noise_sigma_px = 0.0;  // the part from image noise (block sandwich covariance)
  cv::Point2d center_px;        // the face centre point (u, v) the disparity belongs to
  double slope_x = 0.0;         // disparity change per px along x at the centre
  double slope_y = 0.0;         // and along y
  double spread_px = 0.0;       // robust spread of the dense per-pixel disparities
  double zncc = 0.0;            // final normalised correlation of the matched patch (-1..1)
  double coarse_zncc = 0.0;     // whole-patch ZNCC peak
  double valid_fraction = 0.0;  // fraction of inner pixels that passed every check
  int samples = 0;              // pixels used by the refinement
  int level = 0;                // measuring scale: images downscaled by 2^level
  int iterations = 0;           // Gauss-Newton iterations run
  double confidence = 0.0;      // 0..1: zncc (clamped at 0) times sqrt(valid_fraction)
};

// Measures the disparity of the face in `box` (rectified left px) with the disparity searched
// in [min_disparity_px, max_disparity_px]. Deterministic; thread-safe for distinct pairs.
FaceDisparity MeasureFaceDisparity(const RectifiedPair& pair, const cv::Rect2d& box,
                                   double min_disparity_px, double max_disparity_px,
                                   const RoiDisparityOptions& options);

}  // namespace stereodist
