// Presenting a calibration to a person: the text and JSON report, a one-word verdict, and
// the report picture (corner coverage of both views, the first pair rectified).
#pragma once

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "stereodist/calib/stereo_calibrator.h"
#include "stereodist/io/calibration.h"

namespace stereodist {

// "good" (stereo RMS < 0.5 px and mean |dy| < 0.2 px), "acceptable" (< 1 px, < 0.5 px) or
// "poor", with the reason in `why` if given.
std::string CalibrationVerdict(const CalibrationReport& report, std::string* why = nullptr);

// The human-readable report (several lines, ends with '\n').
std::string FormatCalibrationReport(const CalibrationReport& report);

// The same content as JSON.
nlohmann::json CalibrationReportToJson(const CalibrationReport& report);

// The report picture, 2W x 2H for W x H images: top, every used view's board outline and
// corners drawn over the left and the right image area (where the calibration has data);
// bottom, `left`/`right` (the first pair, gray) rectified side by side with horizontal lines
// every 24 px, so misaligned rows show at a glance.
cv::Mat RenderCalibrationPicture(const StereoCalibration& calib,
                                 const std::vector<CalibrationView>& views, const BoardSpec& board,
                                 const cv::Mat& left, const cv::Mat& right);

}  // namespace stereodist
