// What one pair's pass produces: each face's measurement, the pair's result, and its cost per
// stage.
#pragma once

#include <array>
#include <cstdint>
#include <opencv2/core.hpp>
#include <optional>
#include <vector>

#include "stereodist/pipeline/sync.h"
#include "stereodist/stereo/roi_disparity.h"

namespace stereodist {

// One face in one frame pair.
struct FaceMeasurement {
  int id = 0;                 // stable track id
  cv::Rect2d box;             // rectified left px
  bool detected = true;       // false: reported at the tracker's prediction (detector missed)
  double disparity_px = 0.0;  // at the face centre point
  double disparity_sigma_px = 0.0;
  double depth_m = 0.0;      // Z in the rectified left camera frame (filtered if enabled)
  double sigma_m = 0.0;      // standard uncertainty of depth_m (sigma_calib_m included)
  double raw_depth_m = 0.0;  // this frame's own measurement
  double raw_sigma_m = 0.0;  // its random part only (what the filter averages)
  // The calibration's share of sigma_m: systematic (the same sign for every pair of a rig), so
  // it is added after the filter and never averaged down.
  double sigma_calib_m = 0.0;
  // With a reference frame in the calibration: the distance to it (m) and its sigma.
  std::optional<double> reference_distance_m;
  double reference_sigma_m = 0.0;
  std::array<double, 3> xyz_m{};  // face centre point, rectified left camera frame
  double confidence = 0.0;        // 0..1
  FaceDisparity detail;           // the disparity measurement behind it
  // Sync (sync.mode not off): the disparity as the frames gave it, the correction that brought
  // the right view to the left instant (px, added), its sigma, and the right view's sideways
  // velocity (px/s). compensated: a motion was known; otherwise the sigma covers a prior speed.
  double raw_disparity_px = 0.0;
  double sync_correction_px = 0.0;
  double sync_sigma_px = 0.0;
  double right_velocity_px_s = 0.0;
  bool compensated = false;
};

// Time spent per stage (ns) for one pair: wall clock, and the processing thread's CPU time
// (on a shared machine wall time also counts waiting for a core).
struct StageTimes {
  // rectify: the left view's rectification. It is done on demand, region by region, where
  // following, detection and the disparity read it (whole frames only when the rectified
  // frame is kept), so rectify_cpu_ns is also part of follow, detect and disparity's CPU time;
  // rectify_ns is the wall time before detection (decoding a deferred left frame).
  int64_t rectify_ns = 0;
  int64_t detect_ns = 0;
  int64_t disparity_ns = 0;
  int64_t other_ns = 0;  // tracking, depth, filter
  int64_t total_ns = 0;
  int64_t rectify_cpu_ns = 0;
  int64_t detect_cpu_ns = 0;
  int64_t disparity_cpu_ns = 0;
  int64_t sync_cpu_ns = 0;  // right-view motion and compensation (sync.mode not off)
  // Deferred frames decoded here: the left one, the right one's rows read (a late pass for
  // rows a stage found missing counts in that stage's CPU time too).
  int64_t decode_cpu_ns = 0;
  int64_t total_cpu_ns = 0;
  // Parts of detect_cpu_ns: faces followed by matching, the cascade near tracked faces, the
  // slice of the full search, the motion search.
  int64_t follow_cpu_ns = 0;
  int64_t detect_track_cpu_ns = 0;
  int64_t detect_search_cpu_ns = 0;
  int64_t detect_motion_cpu_ns = 0;
  // Fraction of the left frame's pixels rectified at full resolution (1: the whole frame), and
  // the CPU time of its 1/4 scale rectification for the motion search (part of motion's).
  double left_rectified_frac = 0.0;
  int64_t rectify_quarter_cpu_ns = 0;
};

struct FrameResult {
  uint64_t frame = 0;        // pair id from the source
  int64_t t_ns = 0;          // time since the first pair of the run
  int64_t timestamp_ns = 0;  // the pair's own timestamp
  double skew_ms = 0.0;      // right minus left timestamp
  // The skew the measurement used (ms): smoothed stamps minus the time offset; and the offset.
  double sync_skew_ms = 0.0;
  TimeOffsetEstimate time_offset;
  bool delayed = false;                 // interpolate: waited for the next right frame
  SyncMode sync_mode = SyncMode::kOff;  // the mode it was measured in (off: no sync output)
  std::vector<FaceMeasurement> faces;   // largest box first
  int faces_detected = 0;               // boxes the detector found (measured or not)
  StageTimes times;
  cv::Mat rectified_left;  // kept only when asked (annotation)
};

}  // namespace stereodist
