// The per-pair work: rectify, detect and track faces, measure each face's disparity, turn it
// into depth, position and uncertainty.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "stereodist/base/result.h"
#include "stereodist/capture/frame.h"
#include "stereodist/detect/face_detector.h"
#include "stereodist/io/calibration.h"
#include "stereodist/pipeline/sync.h"
#include "stereodist/pipeline/tracker.h"
#include "stereodist/stereo/face_motion.h"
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
  SyncOptions sync;               // free-running cameras: right view brought to the left instant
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
  int64_t sync_cpu_ns = 0;    // right-view motion and compensation (sync.mode not off)
  int64_t decode_cpu_ns = 0;  // deferred frames decoded here (the right view's face rows)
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

// Thread-bound: one pipeline per processing thread.
class FacePipeline {
 public:
  // Validates options, builds the rectification maps and loads the cascade. Errors are
  // one line (non-rectifiable calibration, missing cascade, bad option) for exit code 2.
  static Result<std::unique_ptr<FacePipeline>> Create(const StereoCalibration& calib,
                                                      const PipelineOptions& options);

  // Processes one pair and returns its result. Never waits: in sync mode interpolate a pair
  // whose right frame is the earlier one is extrapolated as in mode extrapolate. Fails
  // (kInvalidArgument) if the frames do not match the calibration, and with kCorrupt if a
  // deferred frame (Frame::deferred) cannot be decoded where it is read: a decode failure, the
  // pair skipped (the pipeline's state is as if it had not come). A deferred right frame is
  // decoded only in the rows the face regions' rectification reads (in full with sync on); a
  // deferred left frame in full.
  Result<FrameResult> Process(const StereoFrame& pair);
  // Processes one pair and returns the results that are complete, in pair order: in sync mode
  // interpolate a pair whose right frame is the earlier one waits for the next pair (so zero,
  // one or two results); otherwise exactly this pair's result.
  Result<std::vector<FrameResult>> Push(const StereoFrame& pair);
  // The result still waiting, if any (end of the stream).
  std::vector<FrameResult> Flush();
  // The time offset of the right timestamps as estimated (or fixed) so far.
  const TimeOffsetEstimate& time_offset() const { return offset_.estimate(); }

  // Keeps each pair's whole rectified left frame in FrameResult::rectified_left (annotation,
  // the web view). The whole frame is then rectified at once; otherwise only the regions that
  // following, detection and the disparity read (the output is the same either way).
  void set_keep_rectified(bool keep) { keep_rectified_ = keep; }
  // Tests: the left view's pixels that were not rectified are overwritten with a pattern every
  // pair, so that a read of a region that was not rectified changes the result.
  void set_scramble_unrectified_left(bool scramble);
  // Tests: the rows of a partially decoded right frame that were not decoded, and (sync) the
  // pixels of the vertically aligned right frame that were not made, are overwritten with a
  // pattern every pair, so that a read outside what was provided changes the result.
  void set_scramble_undecoded_rows(bool scramble) { scramble_undecoded_ = scramble; }
  // The last pair's partially decoded right frame (raw px) and its rows that were decoded.
  const cv::Mat& right_decoded() const { return right_decoded_; }
  const std::vector<cv::Range>& right_rows_decoded() const { return right_rows_; }
  // The rectangles of the last pair's left view that were rectified so far (rectified px;
  // the next pair's following may add some).
  const std::vector<cv::Rect>& left_rectified() const {
    return left_views_[1 - cur_left_].rect.rects();
  }
  const Rectifier& rectifier() const { return *rectifier_; }
  const PipelineOptions& options() const { return options_; }
  // Disparity search range (px) from the depth range.
  double min_disparity_px() const { return min_disparity_px_; }
  double max_disparity_px() const { return max_disparity_px_; }

 private:
  // Per track: the right view's per-frame displacement of the face point (px per frame period),
  // and the pair it was last measured in.
  struct TrackSync {
    std::optional<cv::Point2d> prev, cur;
    double shift_sigma_px = 0.0;
    uint64_t pair_index = 0;
  };
  // A face of a pair that waits for the next right frame.
  struct PendingFace {
    size_t result_index = 0;
    int id = 0;
    double tau = 0.0;
    std::optional<cv::Point2d> prev, cur;
    double shift_sigma_px = 0.0;
    double prior_px_pf = 0.0;
  };
  struct Pending {
    FrameResult result;
    std::vector<PendingFace> faces;
    uint64_t pair_index = 0;
    double skew_sigma_s = 0.0, period_s = 0.0, t_s = 0.0, offset_used_ms = 0.0;
  };

  FacePipeline() : offset_(SyncOptions{}) {}
  // Processes a pair; complete results go to ready_ (a waiting pair to pending_).
  Status ProcessPair(const StereoFrame& pair, bool may_wait);
  // Fills the right-view motion of the face measured at `right_px` (rectified right px) with
  // box width `box_w`; returns false if it could not be measured.
  bool MeasureRightMotion(const cv::Mat& raw_right, const cv::Rect2d& box_right,
                          const TrackSync& state, double interval_frames, cv::Point2d* shift,
                          double* sigma_px);
  // Rectifies the parts of `roi` (rectified right px, inside the image) of `raw` that `valid`
  // does not cover yet into `buf`, and adds them to `valid`.
  void FillRightView(const cv::Mat& raw, const cv::Rect& roi, cv::Mat* buf,
                     std::vector<cv::Rect>* valid) const;
  // Sync: shifts the right frame vertically around `track`'s face by its last right-view
  // motion times `tau` into right_aligned_ (the face's height at the left instant); sets
  // the horizontal shift (rectified px) that came with it. False: nothing to shift.
  bool AlignRightView(const cv::Mat& raw_right, const Track& track, double tau, double* dx_rect_px);
  // Applies a bridge to a face: corrected disparity, depth, sigma, position.
  void Finish(FaceMeasurement* m, const Bridge& b, double tau, double skew_sigma_s, double period_s,
              int64_t timestamp_ns, bool update_filter);
  void CompletePending(Pending* pending, bool have_next);
  void AddOffsetSample(const FaceMeasurement& m, bool good_motion, double t_s,
                       double offset_used_ms);
  // Deferred frames: the error for a decode failure (kCorrupt, naming the pair and the side);
  // a whole grey image into *full; the right frame's rows that the faces of `to_measure` read.
  static Error DecodeFailure(uint64_t pair_id, const char* side, const Error& error);
  static Status DecodeDeferredInFull(const EncodedImage& image, cv::Mat* full);
  Status DecodeRightRows(const EncodedImage& image, const std::vector<size_t>& to_measure);
  // Follows each face seen in the last frame from the previous left view to the current one
  // by whole-face matching (rectifying the regions each match reads in both); per track the
  // box in rectified px, or none where Haar must look (a weak match, or due for re-anchoring).
  std::vector<std::optional<cv::Rect2d>> FollowFaces();

  PipelineOptions options_;
  std::unique_ptr<Rectifier> rectifier_;
  std::unique_ptr<FaceDetector> detector_;
  std::unique_ptr<FaceTracker> tracker_;
  double min_disparity_px_ = 0.0, max_disparity_px_ = 0.0;
  bool have_first_ = false;
  int64_t first_timestamp_ns_ = 0;
  bool keep_rectified_ = false;
  // Deferred frames: the right one decoded into this reused full-size buffer (only in the
  // rows read); the tracker as it was before this pair, restored if the right frame fails.
  cv::Mat right_decoded_;
  std::vector<cv::Range> right_rows_;
  std::unique_ptr<FaceTracker> tracker_before_;
  bool scramble_undecoded_ = false;
  // Per-pair scratch, reused: per predicted box whether Haar looks near it; per track whether
  // it was measured and its raw depth.
  std::vector<char> search_near_, measured_;
  std::vector<double> raw_depth_;
  // The left view of this pair and of the last one (following reads both): each raw frame
  // (decoded or copied into a reused buffer) and its rectification, done only where read.
  // Swapped every pair.
  struct LeftView {
    cv::Mat raw;
    PartialRectification rect;
  };
  LeftView left_views_[2];
  int cur_left_ = 0;             // left_views_[cur_left_] is this pair's
  bool have_prev_left_ = false;  // the other one holds the last pair's frame
  cv::Mat quarter_scratch_;      // the raw left frame at 1/4 scale (motion search)
  // Buffers reused pair to pair: every face's disparity, and the whole-face matching (sync's
  // right-view motion, following faces).
  RoiDisparityWorkspace disparity_ws_;
  FaceMotionWorkspace motion_ws_;
  // Sync state.
  SkewSmoother skew_;
  TimeOffsetEstimator offset_;
  std::map<int, TrackSync> track_sync_;
  cv::Mat prev_right_raw_;  // the previous pair's right frame
  bool have_prev_right_ = false;
  uint64_t pair_index_ = 0;  // pairs processed
  int64_t prev_left_ns_ = 0;
  double prev_right_s_ = 0.0;   // previous right frame's time (left clock, smoothed skew), s
  double period_s_ = 1.0 / 30;  // left frame period, s (from the timestamps)
  // The rectified right view around faces: this pair's and the last pair's (swapped every
  // pair, so a region rectified as this pair's is the next one's previous view), and the
  // rectangles of each that are filled.
  cv::Mat right_cur_buf_, right_prev_buf_;
  std::vector<cv::Rect> right_cur_valid_, right_prev_valid_;
  // The right frame shifted vertically around one face: reused, and made only in the raw
  // pixels that face's disparity reads (MeasuredRegion through the rectification).
  cv::Mat right_aligned_;
  std::optional<Pending> pending_;
  std::vector<FrameResult> ready_;
};

}  // namespace stereodist
