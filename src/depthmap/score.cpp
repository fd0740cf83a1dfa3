#include "stereodist/depthmap/score.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <vector>

namespace stereodist {

DisparityScore ScoreDisparity(const cv::Mat& d, const cv::Mat& gt, const cv::Mat& mask) {
  DisparityScore s;
  if (d.size() != gt.size() || d.type() != CV_32FC1 || gt.type() != CV_32FC1 ||
      (!mask.empty() && (mask.size() != gt.size() || mask.type() != CV_8UC1))) {
    return s;
  }
  int64_t n = 0, with_output = 0, bad[4] = {0, 0, 0, 0};
  const double thresholds[4] = {0.5, 1.0, 2.0, 4.0};
  double sum = 0.0;
  std::vector<float> errors;
  errors.reserve(d.total());
  for (int y = 0; y < d.rows; ++y) {
    const float* dp = d.ptr<float>(y);
    const float* gp = gt.ptr<float>(y);
    const uint8_t* mp = mask.empty() ? nullptr : mask.ptr<uint8_t>(y);
    for (int x = 0; x < d.cols; ++x) {
      if (!std::isfinite(gp[x]) || (mp != nullptr && mp[x] != 255)) continue;
      ++n;
      if (!std::isfinite(dp[x])) {
        for (int64_t& b : bad) ++b;
        continue;
      }
      ++with_output;
      const float e = std::abs(dp[x] - gp[x]);
      sum += e;
      errors.push_back(e);
      for (int k = 0; k < 4; ++k) bad[k] += e > thresholds[k];
    }
  }
  s.pixels = n;
  if (n == 0) return s;
  s.bad_0_5 = static_cast<double>(bad[0]) / n;
  s.bad_1 = static_cast<double>(bad[1]) / n;
  s.bad_2 = static_cast<double>(bad[2]) / n;
  s.bad_4 = static_cast<double>(bad[3]) / n;
  s.density = static_cast<double>(with_output) / n;
  if (with_output > 0) {
    s.mean_abs_error_px = sum / with_output;
    auto mid = errors.begin() + errors.size() / 2;
    std::nth_element(errors.begin(), mid, errors.end());
    s.median_abs_error_px = *mid;
  }
  return s;
}

std::string ScoreTableHeader() {
  return fmt::format("| {:<28} | {:>7} | {:>7} | {:>7} | {:>7} | {:>7} | {:>9} | {:>10} |", "",
                     "bad-0.5", "bad-1.0", "bad-2.0", "bad-4.0", "density", "avg err",
                     "median err");
}

std::string ScoreTableRow(const std::string& name, const DisparityScore& s) {
  return fmt::format(
      "| {:<28} | {:>6.1f}% | {:>6.1f}% | {:>6.1f}% | {:>6.1f}% | {:>6.1f}% | {:>6.3f} px | "
      "{:>7.3f} px |",
      name, 100 * s.bad_0_5, 100 * s.bad_1, 100 * s.bad_2, 100 * s.bad_4, 100 * s.density,
      s.mean_abs_error_px, s.median_abs_error_px);
}

cv::Mat SampleSgbmDisparity(const cv::Mat& left, const cv::Mat& right, int num_disparities) {
  const int num = num_disparities > 0 ? num_disparities : ((left.cols / 8) + 15) & -16;
  const int block = 3, cn = left.channels();
  cv::Ptr<cv::StereoSGBM> sgbm =
      cv::StereoSGBM::create(/*minDisparity=*/0, num, block, 8 * cn * block * block,
                             32 * cn * block * block, /*disp12MaxDiff=*/1, /*preFilterCap=*/63,
                             /*uniquenessRatio=*/10, /*speckleWindowSize=*/100,
                             /*speckleRange=*/32, cv::StereoSGBM::MODE_SGBM);
  cv::Mat disp16;
  sgbm->compute(left, right, disp16);
  cv::Mat out(disp16.size(), CV_32F);
  for (int y = 0; y < disp16.rows; ++y) {
    const int16_t* s = disp16.ptr<int16_t>(y);
    float* o = out.ptr<float>(y);
    for (int x = 0; x < disp16.cols; ++x) {
      o[x] = s[x] < 0 ? std::numeric_limits<float>::infinity() : s[x] / 16.0f;
    }
  }
  return out;
}

}  // namespace stereodist
