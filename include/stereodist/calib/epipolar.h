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

// Matches features between the rectified views of a pair (no target needed) and returns the
// signed dy of the matches that are consistent with some epipolar geometry (RANSAC on the
// fundamental matrix, so a shifted rig still yields its matches) and with a positive
// disparity. `max_dy_px` bounds the search band. Returns an empty vector if the pair has too
// little texture.
std::vector<double> FeatureDy(const StereoCalibration& calib, const cv::Mat& left_gray,
                              const cv::Mat& right_gray, double max_dy_px = 40.0);

// Rectification maps for both cameras (CV_16SC2 + CV_16UC1 pairs) and a rectified pair.
struct Rectifier {
  cv::Mat map1[2], map2[2];
  void Init(const StereoCalibration& calib);
  void Rectify(const cv::Mat& left, const cv::Mat& right, cv::Mat* left_rect,
               cv::Mat* right_rect) const;
};

}  // namespace stereodist
