// Scoring a disparity map against ground truth the way the Middlebury benchmark does, and
// OpenCV's stereo_match sample (SGBM with its defaults) as the reference to beat.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <string>

namespace stereodist {

// Scores over the pixels the mask allows that have a finite ground truth. A pixel without
// output (non-finite disparity) counts as bad at every threshold.
struct DisparityScore {
  int64_t pixels = 0;                // pixels scored
  double bad_0_5 = 0.0;              // share with |d - gt| > 0.5 px or no output, 0..1
  double bad_1 = 0.0;                // > 1 px or no output
  double bad_2 = 0.0;                // > 2 px or no output
  double bad_4 = 0.0;                // > 4 px or no output
  double density = 0.0;              // share with an output, 0..1
  double mean_abs_error_px = 0.0;    // mean |d - gt| over the pixels with output
  double median_abs_error_px = 0.0;  // median |d - gt| over the pixels with output
};

// `disparity_px` and `gt_px` are CV_32FC1 of one size (non-finite: no value). `mask`
// (CV_8UC1, optional: empty scores every pixel) allows the pixels equal to 255 (Middlebury's
// mask0nocc.png: 255 non-occluded). Empty score if the sizes differ.
DisparityScore ScoreDisparity(const cv::Mat& disparity_px, const cv::Mat& gt_px,
                              const cv::Mat& mask = cv::Mat());

// One line per score, for tables: "bad-2.0 12.3 %" etc. in a fixed column order matching
// ScoreTableHeader().
std::string ScoreTableHeader();
std::string ScoreTableRow(const std::string& name, const DisparityScore& score);

// The disparity (CV_32FC1 px, +inf where invalid) OpenCV's samples/cpp/stereo_match.cpp
// computes with its defaults for an already rectified pair: StereoSGBM on the colour
// images, block 3, P1 = 8 cn 9, P2 = 32 cn 9, min disparity 0, num disparities
// ((width / 8) + 15) & -16 unless `num_disparities` > 0, uniqueness 10, speckle window 100,
// speckle range 32, disp12MaxDiff 1, preFilterCap 63, MODE_SGBM.
cv::Mat SampleSgbmDisparity(const cv::Mat& left, const cv::Mat& right, int num_disparities = 0);

}  // namespace stereodist
