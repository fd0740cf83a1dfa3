// Frames and frame pairs as they leave a frame source: owned images, never driver buffers.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace stereodist {

// One camera frame.
struct Frame {
  cv::Mat gray;                 // CV_8UC1, decoded; what the pipeline measures on
  cv::Mat color;                // CV_8UC3 BGR, only when the source was asked for colour
  std::vector<uint8_t> stored;  // the bytes to record: MJPEG as delivered, or PNG
  std::string stored_ext;       // "jpg" or "png" (empty if `stored` is empty)
  std::string pixel_format;     // fourcc the camera delivered ("MJPG", "YUYV", "GREY")
  uint64_t sequence = 0;        // rebased at stream start
  int64_t timestamp_ns = 0;     // CLOCK_MONOTONIC, kernel buffer timestamp
};

// Two frames taken at (nearly) the same moment.
struct StereoFrame {
  uint64_t pair_id = 0;  // 0-based, increasing
  Frame left;
  Frame right;
  double skew_ms = 0.0;      // right.timestamp - left.timestamp
  int64_t timestamp_ns = 0;  // the pair's time: the left frame's timestamp
};

}  // namespace stereodist
