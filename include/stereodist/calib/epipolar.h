// How well a calibration rectifies a pair: the vertical offset |y_left - y_right| of matching
// points after rectification (0 for a perfect calibration).
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "stereodist/base/result.h"
#include "stereodist/io/calibration.h"

namespace stereodist {

// Statistics of |dy| over a set of matched points, px.
struct EpipolarStats {
  int points = 0;
  double mean_px = 0.0;
  double median_px = 0.0;
  double p95_px = 0.0;
  double max_px = 0.0;
  double mean_signed_px = 0.0;  // mean of y_left - y_right: a shifted rig shows a bias
};

EpipolarStats ComputeEpipolarStats(const std::vector<double>& signed_dy_px);

// Signed y_left - y_right of matched raw (distorted) image points after rectification with
// `calib`. `left` and `right` have the same length.
std::vector<double> RectifiedDy(const StereoCalibration& calib,
                                const std::vector<cv::Point2f>& left,
                                const std::vector<cv::Point2f>& right);

// One match between the rectified views: left position and y_left - y_right.
struct DyMatch {
  float x = 0, y = 0;  // rectified left image, px
  double dy = 0;       // px
};

// Matches image corners between the rectified views of a pair (no target needed): tracked
// left to right and back with pyramidal Lucas-Kanade, kept if consistent, |dy| <= max_dy_px
// and the disparity positive. Repeated texture (a chessboard) still yields some wrong ones.
std::vector<DyMatch> MatchRectifiedFeatures(const StereoCalibration& calib,
                                            const cv::Mat& left_gray, const cv::Mat& right_gray,
                                            double max_dy_px = 40.0);

// The dy of the matches (of one or, better, many pairs: the rig is the same for all) that
// agree with one affine field dy = a + b x + c y within `inlier_px` (RANSAC). A small rotation
// of one camera gives such a field, so a shifted rig keeps its matches and their offsets while
// wrong matches, which differ from pair to pair, drop out. Empty if fewer than 15 agree.
std::vector<double> ConsistentDy(const std::vector<DyMatch>& matches, double inlier_px = 1.0);

}  // namespace stereodist
