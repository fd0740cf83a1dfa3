// PFM (Portable Float Map) images: the depth map's disparity, the generator's depth truth,
// Middlebury's ground truth.
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>
#include <string>

#include "stereodist/base/result.h"

namespace stereodist {

// PFM (Portable Float Map): "Pf" (1 channel) or "PF" (3 channels), width and height, a scale
// whose sign gives the byte order (negative: little-endian), then rows bottom to top.
// Encode writes CV_32FC1 as "Pf" or CV_32FC3 as "PF", little-endian, scale -1.
Result<std::string> EncodePfm(const cv::Mat& image);
// Decodes either byte order; the image comes back top row first (CV_32FC1 or CV_32FC3).
// Errors name `where`.
Result<cv::Mat> DecodePfm(const std::string& bytes, const std::string& where);
Result<cv::Mat> ReadPfm(const std::filesystem::path& path);
// EncodePfm written atomically to `path` (an existing file only with `overwrite`).
Status WritePfm(const std::filesystem::path& path, const cv::Mat& image, bool overwrite);

}  // namespace stereodist
