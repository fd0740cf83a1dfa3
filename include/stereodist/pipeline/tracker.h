// Face tracks across frames: stable ids, box prediction for the detector, and an optional
// temporal filter of each face's depth.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

namespace stereodist {

struct TrackerOptions {
  int max_coast_frames = 2;  // frames a face is still reported at its predicted box when
                             // the detector misses it (0 = only detected faces)
  int max_lost_frames =
      10;  // frames a track is kept without a measurement before its id is dropped
  double velocity_gain = 0.7;  // 0..1, how fast the box velocity follows new detections
  double box_smoothing = 0.0;  // 0..1, weight of the prediction in the reported box (0 = raw)
  // Between Haar runs a detected face is followed by whole-face matching with the previous
  // frame (stereo/face_motion.h) for at most this many frames, then re-anchored by Haar
  // (0 = Haar near every tracked face in every frame).
  int follow_frames = 4;
  double follow_min_zncc = 0.8;        // a weaker match re-anchors with Haar in the same frame
  int follow_inner_width_px = 40;      // px; the followed inner face is matched at most this wide
  double follow_max_shift_frac = 0.2;  // of box width; search around the predicted motion

  bool IsValid(std::string* error) const;
};

// Constant-velocity Kalman filter on depth, per tracked face.
struct FilterOptions {
  bool enabled = false;               // false: raw per-frame values are reported
  double accel_sigma_mps2 = 4.0;      // m/s^2, white-noise acceleration of a head
  double reset_innovation_sigma = 4;  // innovations beyond this many sigma restart the filter

  bool IsValid(std::string* error) const;
};

// Depth filter state of one face. Thread-bound value.
class DepthFilter {
 public:
  explicit DepthFilter(const FilterOptions& options) : options_(options) {}
  // Adds a measurement (depth and sigma, m) at time t (ns); returns the filtered depth and
  // its sigma. With the filter disabled, returns the measurement unchanged.
  std::pair<double, double> Update(int64_t t_ns, double depth_m, double sigma_m);

 private:
  FilterOptions options_;
  bool initialised_ = false;
  int64_t t_ns_ = 0;
  double z_ = 0.0, v_ = 0.0;                  // depth (m), velocity (m/s)
  double p00_ = 0.0, p01_ = 0.0, p11_ = 0.0;  // covariance
};

struct Track {
  int id = 0;                    // 1, 2, ... in order of appearance; never reused
  cv::Rect2d box;                // last box (rectified left px)
  cv::Point2d velocity_px;       // box centre motion per frame
  int missed = 0;                // consecutive frames without a detection
  int unmeasured = 0;            // consecutive frames without a depth measurement
  int64_t frames = 0;            // frames since the track started
  double last_depth_m = 0.0;     // last raw depth measured
  int frames_since_depth = 0;    // frames since last_depth_m
  double scale_per_frame = 1.0;  // predicted box size change per frame (from the depth change)
  int followed = 0;              // consecutive frames followed by matching since Haar found it
  DepthFilter filter{FilterOptions{}};
};

// Associates detections with tracks. Thread-bound.
class FaceTracker {
 public:
  FaceTracker(const TrackerOptions& tracker, const FilterOptions& filter)
      : options_(tracker), filter_options_(filter) {}

  // Where each live track's face is expected in the next frame (order of tracks()).
  std::vector<cv::Rect2d> Predict() const;

  // Applies a frame's detection: `tracked[i]` is the detection for the i-th predicted box
  // (or none), `found` are new faces. Returns the indices into tracks() of the faces to
  // measure in this frame: detected ones and those coasting within max_coast_frames.
  std::vector<size_t> Update(const std::vector<std::optional<cv::Rect2d>>& tracked,
                             const std::vector<cv::Rect2d>& found);

  // Records whether a track got a depth this frame (tracks unmeasured for too long end).
  // `depth_m` (raw, > 0 when measured) also predicts the box size: a face's image size is
  // inversely proportional to its depth, which the disparity measures far more precisely than
  // the detector measures box sizes.
  void MarkMeasured(size_t index, bool measured, double depth_m = 0.0);
  // Drops tracks that are lost; call once per frame after MarkMeasured.
  void Prune();

  std::vector<Track>& tracks() { return tracks_; }
  const std::vector<Track>& tracks() const { return tracks_; }

 private:
  TrackerOptions options_;
  FilterOptions filter_options_;
  std::vector<Track> tracks_;
  int next_id_ = 1;
};

}  // namespace stereodist
