// The per-pair work: rectify, detect and track faces, measure each face's disparity, turn it
// into depth, position and uncertainty.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "stereodist/base/result.h"
#include "stereodist/capture/frame.h"
#include "stereodist/detect/face_detector.h"
#include "stereodist/io/calibration.h"
#include "stereodist/pipeline/tracker.h"
#include "stereodist/stereo/rectifier.h"
#include "stereodist/stereo/roi_disparity.h"

namespace stereodist {

// Where faces are searched for in depth, and how wide a face is.
struct DepthRangeOptions {
  double min_m = 0.3;              // m, nearest face measured
  double max_m = 3.0;              // m, farthest face measured
  double min_face_width_m = 0.13;  // m, narrowest face box (sets the smallest face searched)
  double max_face_width_m = 0.30;  // m, widest face box (sets the largest face searched)

  bool IsValid(std::string* error) const;
};

struct PipelineOptions {
  DepthRangeOptions depth;
  FaceDetectorOptions detect;  // min_face_px/max_face_px are derived from `depth` when 0
  RoiDisparityOptions disparity;
  TrackerOptions tracker;
  FilterOptions filter;
  double coast_confidence = 0.7;  // confidence factor per frame a face is reported undetected

  bool IsValid(std::string* error) const;
};

// One face in one frame pair.
struct FaceMeasurement {
  int id = 0;                 // stable track id
  cv::Rect2d box;             // rectified left px
  bool detected = true;       // false: reported at the tracker's prediction (detector missed)
  double disparity_px = 0.0;  // at the face centre point
  double disparity_sigma_px = 0.0;
  double depth_m = 0.0;      // Z in the rectified left camera frame (filtered if enabled)
  double sigma_m = 0.0;      // standard uncertainty of depth_m
  double raw_depth_m = 0.0;  // this frame's own measurement
  double raw_sigma_m = 0.0;
  std::array<double, 3> xyz_m{};  // face centre point, rectified left camera frame
  double confidence = 0.0;        // 0..1
  FaceDisparity detail;           // the disparity measurement behind it
};

// Time spent per stage (ns) for one pair: wall clock, and the processing thread's CPU time
// (on a shared machine wall time also counts waiting for a core).
struct StageTimes {
  int64_t rectify_ns = 0;
  int64_t detect_ns = 0;
  int64_t disparity_ns = 0;
  int64_t other_ns = 0;  // tracking, depth, filter
  int64_t total_ns = 0;
  int64_t rectify_cpu_ns = 0;
  int64_t detect_cpu_ns = 0;
  int64_t disparity_cpu_ns = 0;
  int64_t total_cpu_ns = 0;
};

struct FrameResult {
  uint64_t frame = 0;                  // pair id from the source
  int64_t t_ns = 0;                    // time since the first pair of the run
  int64_t timestamp_ns = 0;            // the pair's own timestamp
  double skew_ms = 0.0;                // right minus left timestamp
  std::vector<FaceMeasurement> faces;  // largest box first
  StageTimes times;
  cv::Mat rectified_left;  // kept only when asked (annotation)
};

// Thread-bound: one pipeline per processing thread.
class FacePipeline {
 public:
  // Validates options, builds the rectification maps and loads the cascade. Errors are
  // one line (non-rectifiable calibration, missing cascade, bad option) for exit code 2.
  static Result<std::unique_ptr<FacePipeline>> Create(const StereoCalibration& calib,
                                                      const PipelineOptions& options);

  // Processes one pair. Fails (kInvalidArgument) if the frames do not match the calibration.
  Result<FrameResult> Process(const StereoFrame& pair);

  void set_keep_rectified(bool keep) { keep_rectified_ = keep; }
  const Rectifier& rectifier() const { return *rectifier_; }
  const PipelineOptions& options() const { return options_; }
  // Disparity search range (px) from the depth range.
  double min_disparity_px() const { return min_disparity_px_; }
  double max_disparity_px() const { return max_disparity_px_; }

 private:
  FacePipeline() = default;
  PipelineOptions options_;
  std::unique_ptr<Rectifier> rectifier_;
  std::unique_ptr<FaceDetector> detector_;
  std::unique_ptr<FaceTracker> tracker_;
  double min_disparity_px_ = 0.0, max_disparity_px_ = 0.0;
  bool have_first_ = false;
  int64_t first_timestamp_ns_ = 0;
  bool keep_rectified_ = false;
  cv::Mat rect_left_;
};

}  // namespace stereodist
