// Still-image files and buffers: PNG through libpng, JPEG through libjpeg-turbo, nothing
// else. The program reads and writes no other format, and OpenCV's imgcodecs would bring GDAL
// and about 120 further shared libraries into every run: 0.15 s of CPU to start and 41 MB of
// resident memory, for formats nobody here uses. Pixels are what OpenCV's
// imread/imencode give for the same files (same libraries, same settings), except that EXIF
// orientation is not applied (camera frames and stereo pairs carry none that may be applied:
// a rotated view would no longer match its calibration).
#pragma once

#include <cstdint>
#include <filesystem>
#include <opencv2/core.hpp>
#include <span>
#include <vector>

#include "stereodist/base/result.h"

namespace stereodist {

enum class ImageRead {
  kGray,   // CV_8UC1: JPEG's Y plane; PNG colour as OpenCV converts it (0.299 R + 0.587 G + ...)
  kColor,  // CV_8UC3, BGR
  kUnchanged,  // as stored: 1, 3 (BGR) or 4 (BGRA) channels, 8 or 16 bit (PNG), 8 bit (JPEG)
};

// Whether `bytes` start as a JPEG does (the SOI marker).
bool LooksLikeJpeg(std::span<const uint8_t> bytes);

// Decodes a PNG or JPEG image (told apart by their signatures). kCorrupt for anything else,
// or for data the library rejects or warns about (a truncated file is an error, never a
// partly grey image).
Result<cv::Mat> DecodeImage(std::span<const uint8_t> bytes, ImageRead mode);

// DecodeImage of a file's bytes; errors name the file.
Result<cv::Mat> ReadImage(const std::filesystem::path& path, ImageRead mode);

// PNG of a CV_8U or CV_16U image with 1, 3 (BGR) or 4 (BGRA) channels; kInvalidArgument for
// another type. `compression`: zlib level 0-9; 1 (fast, with the Sub filter) is OpenCV's
// imencode default.
Status EncodePng(const cv::Mat& image, std::vector<uint8_t>* png, int compression = 1);

// Baseline JPEG (4:2:0 for colour) of a CV_8UC1 or CV_8UC3 (BGR) image at `quality` (1-100).
Status EncodeJpeg(const cv::Mat& image, int quality, std::vector<uint8_t>* jpeg);

}  // namespace stereodist
