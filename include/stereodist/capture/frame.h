// Frames and frame pairs as they leave a frame source: owned images, never driver buffers.
#pragma once

#include <cstddef>
#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace stereodist {

// A frame whose grey image was not decoded by the source (FrameSource::DeferRightDecoding):
// the bytes as the camera delivered them, decoded by the consumer where and when it reads them
// (frame_decoder.h: DecodeDeferredRows, DecodeDeferredInPlace).
struct EncodedImage {
  enum class Kind { kNone, kJpeg, kYuyv };
  Kind kind = Kind::kNone;
  std::vector<uint8_t> bytes;  // kJpeg: the JPEG as delivered
  cv::Mat packed;              // kYuyv: the packed rows as delivered, height x stride bytes
                               // (CV_8UC1; the last row may hold only width * 2 of them)
  int width = 0;               // px, of the grey image (checked from the JPEG header)
  int height = 0;              // px
  size_t stride = 0;           // bytes per YUYV row (kYuyv only)
  bool empty() const { return kind == Kind::kNone; }
};

// One camera frame.
struct Frame {
  cv::Mat gray;                 // CV_8UC1, decoded; what the pipeline measures on (empty
                                // while `deferred` holds the undecoded frame)
  EncodedImage deferred;        // set (and gray empty) when decoding was left to the consumer
  cv::Mat color;                // CV_8UC3 BGR, only when the source was asked for colour
  std::vector<uint8_t> stored;  // the bytes to record: MJPEG as delivered, or PNG
  std::string stored_ext;       // "jpg" or "png" (empty if `stored` is empty)
  std::string pixel_format;     // fourcc the camera delivered ("MJPG", "YUYV", "GREY")
  uint64_t sequence = 0;        // rebased at stream start
  int64_t timestamp_ns = 0;     // CLOCK_MONOTONIC, kernel buffer timestamp

  // The grey image's size, decoded or deferred (empty if neither).
  cv::Size size() const {
    return deferred.empty() ? gray.size() : cv::Size(deferred.width, deferred.height);
  }
  // True if there is a grey image, decoded or deferred.
  bool has_image() const { return !gray.empty() || !deferred.empty(); }
};

// Two frames taken at (nearly) the same moment.
struct StereoFrame {
  uint64_t pair_id = 0;  // 0-based, increasing
  Frame left;
  Frame right;
  double skew_ms = 0.0;      // right.timestamp - left.timestamp
  int64_t timestamp_ns = 0;  // the pair's time: the left frame's timestamp
  // When the later of the two frames was captured, on this process's CLOCK_MONOTONIC: the
  // kernel timestamp for live cameras; for a replay paced in real time, its recorded time
  // moved onto this run's clock (when it is released, as if it were being captured now); 0
  // where there is no such instant (a replay at `--pace fast`). Latency is measured from it.
  int64_t captured_ns = 0;
};

}  // namespace stereodist
