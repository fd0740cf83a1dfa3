// A distortion-free, parallel rig for tests that need a valid calibration but no rendering.
#pragma once

#include <opencv2/calib3d.hpp>

#include "stereodist/io/calibration.h"

namespace stereodist::testing {

// Both cameras with focal `focal_px` and the principal point at the image centre, the right
// one `baseline_m` to the right (T x < 0), R1..Q from stereoRectify.
inline StereoCalibration IdealRig(cv::Size size, double focal_px, double baseline_m = 0.06) {
  StereoCalibration c;
  c.image_size = size;
  c.M1 = (cv::Mat_<double>(3, 3) << focal_px, 0, size.width / 2.0, 0, focal_px, size.height / 2.0,
          0, 0, 1);
  c.M2 = c.M1.clone();
  c.D1 = cv::Mat::zeros(1, 5, CV_64F);
  c.D2 = cv::Mat::zeros(1, 5, CV_64F);
  c.R = cv::Mat::eye(3, 3, CV_64F);
  c.T = (cv::Mat_<double>(3, 1) << -baseline_m, 0, 0);
  cv::stereoRectify(c.M1, c.D1, c.M2, c.D2, c.image_size, c.R, c.T, c.R1, c.R2, c.P1, c.P2, c.Q,
                    cv::CALIB_ZERO_DISPARITY, 0.0);
  return c;
}

}  // namespace stereodist::testing
