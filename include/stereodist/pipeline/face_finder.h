// The pair's first stage: where the faces are in the rectified left view. Faces seen in the
// last pair are followed by whole-face matching; Haar looks where that fails or a face is due
// for re-anchoring, and for new faces; the tracks give them stable ids.
#pragma once

#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <vector>

#include "stereodist/base/result.h"
#include "stereodist/capture/frame.h"
#include "stereodist/detect/face_detector.h"
#include "stereodist/pipeline/tracker.h"
#include "stereodist/stereo/face_motion.h"
#include "stereodist/stereo/rectifier.h"

namespace stereodist {

// What FaceFinder::Find found in one pair, and what it cost.
struct FoundFaces {
  std::vector<size_t> to_measure;  // indices into FaceFinder::tracks() of the faces to measure
  int detected = 0;                // of them, the ones the detector found (not coasting)
  int64_t follow_cpu_ns = 0;       // following by matching (part of detect_cpu_ns)
  int64_t detect_cpu_ns = 0;       // following and the detector
  int64_t detect_ns = 0;           // wall time of the same
  int64_t detect_track_cpu_ns = 0, detect_search_cpu_ns = 0, detect_motion_cpu_ns = 0;
  int64_t rectify_quarter_cpu_ns = 0;  // the detector's 1/4 scale view (motion search)
};

// Holds the left view of this pair and of the last one, and the tracks. A pair's changes to the
// tracks are made on its own copy, which Commit makes the tracks; a pair that is not committed
// leaves them as they were. Thread-bound.
class FaceFinder {
 public:
  // `options`: tracker, filter and following options, the detector's search_every_frame, the
  // sync motion options following refines. `rectifier` is not owned and outlives the finder.
  FaceFinder(const TrackerOptions& tracker, const FilterOptions& filter,
             const FaceMotionOptions& motion, bool search_every_frame, const Rectifier* rectifier,
             std::unique_ptr<FaceDetector> detector);

  // Starts a pair with its left frame: a deferred one decoded in full (following, the full and
  // the motion search read all of it), a decoded one copied into a reused buffer (the next
  // pair's following reads it too). It is rectified where read, or whole with `rectify_all`.
  // Fails (as DecodeDeferredRows) if it cannot be decoded.
  Status Begin(const Frame& left, bool rectify_all);
  // Follows the last pair's faces into this pair's view, detects, and updates this pair's
  // tracks.
  FoundFaces Find();
  // This pair's tracks (its own copy until Commit) and its left view.
  std::vector<Track>& tracks() { return working_.tracks(); }
  PartialRectification& left_view() { return left_views_[cur_].rect; }
  // Records that this pair measured track `index` at raw depth `depth_m` (tracks unmeasured
  // for too long end; the depth predicts the box size).
  void SetMeasured(size_t index, double depth_m);
  // This pair's left rectification so far (what following rectified of the last pair's view
  // included): CPU time (ns) and pixels.
  int64_t rectify_cpu_ns() const;
  int64_t pixels_rectified() const;
  // Accepts the pair: its tracks (pruned) become the tracks, its left view the last one.
  void Commit();
  // The tracks as committed (their depth filters are updated after Commit).
  FaceTracker& tracker() { return tracker_; }
  // The rectangles of the last committed pair's left view that were rectified so far.
  const std::vector<cv::Rect>& last_left_rectified() const {
    return left_views_[1 - cur_].rect.rects();
  }
  // Tests: the left view's pixels that were not rectified are overwritten with a pattern every
  // pair, so that a read of a region that was not rectified changes the result.
  void set_scramble_unrectified(bool scramble);

 private:
  // Per track the box followed into this pair's view by whole-face matching, or none where
  // Haar must look (a weak match, or due for re-anchoring).
  std::vector<std::optional<cv::Rect2d>> FollowFaces();

  TrackerOptions tracker_options_;
  FilterOptions filter_options_;
  FaceMotionOptions follow_motion_;  // following's matching options
  bool search_every_frame_ = false;
  const Rectifier* rectifier_;
  std::unique_ptr<FaceDetector> detector_;
  FaceTracker tracker_;  // as committed
  FaceTracker working_;  // this pair's
  // The left view of this pair (left_views_[cur_]) and of the last one: each raw frame and its
  // rectification, done only where read. Swapped at Commit.
  struct LeftView {
    cv::Mat raw;
    PartialRectification rect;
  };
  LeftView left_views_[2];
  int cur_ = 0;
  bool have_last_ = false;
  int64_t last_rect_cpu0_ = 0, last_rect_px0_ = 0;  // the last view's, at Begin
  cv::Mat quarter_scratch_;                         // the raw left frame at 1/4 scale
  FaceMotionWorkspace motion_ws_;
  // Per-pair scratch, reused: per predicted box whether Haar looks near it; per track whether
  // it was measured and its raw depth.
  std::vector<char> search_near_, measured_;
  std::vector<double> raw_depth_;
};

}  // namespace stereodist
