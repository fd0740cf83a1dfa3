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
  // decoded only in the rows that are read (the face regions' rectification; with sync on also
  // the right view's motion and alignment, and later rows of the previous frame); a deferred
  // left frame in full.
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
  // Measures each stage's CPU time (StageTimes' *_cpu_ns but total_cpu_ns, which is always
  // measured). Off by default: the thread CPU clock is a system call, about 30 a pair for the
  // breakdown (0.05 ms on a VM); the benchmarks turn it on.
  void set_stage_cpu_times(bool on) { stage_cpu_times_ = on; }
  // Tests: the left view's pixels that were not rectified are overwritten with a pattern every
  // pair, so that a read of a region that was not rectified changes the result.
  void set_scramble_unrectified_left(bool scramble);
  // Tests: the rows of a partially decoded right frame that were not decoded (this pair's, and
  // with sync on the previous pair's, which sync reads too) and (sync) the pixels of the
  // vertically aligned right frame and of the rectified right views that were not made, are
  // overwritten with a pattern every pair, so that a read outside what was provided changes
  // the result.
  void set_scramble_undecoded_rows(bool scramble) { scramble_undecoded_ = scramble; }
  // The last pair's partially decoded right frame (raw px) and its rows that were decoded.
  const cv::Mat& right_decoded() const { return right_frames_[cur_right_].raw; }
  std::vector<cv::Range> right_rows_decoded() const;
  // Decoding passes over deferred right frames so far: the one per pair planned before the
  // faces are measured, and the extra ones for rows a later stage found missing (of this
  // pair's frame; of the previous pair's, which sync's motion reads).
  struct RightDecodeCounts {
    uint64_t planned = 0;
    uint64_t extra_current = 0;
    uint64_t extra_previous = 0;
  };
  const RightDecodeCounts& right_decode_counts() const { return right_decode_counts_; }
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
  // A right frame as it is held: decoded into a reused full-size buffer in the rows read (all
  // of them if it came decoded) and, once it is the previous frame of sync, a copy of its
  // encoded form, so that rows the next pair reads can still be decoded.
  struct RightFrame {
    cv::Mat raw;                     // CV_8UC1, valid in the rows of row_valid
    std::vector<uint8_t> row_valid;  // per raw row: 1 if decoded
    EncodedImage encoded;            // the previous frame's bytes; empty: nothing left to decode
    bool failed = false;             // a later decode of it failed: no rows are added
  };
  // Sync's vertical shift of the right view around one face (AlignRightView): the horizontal
  // shift that comes with it (rectified px), the raw pixels made (`read`), those of them
  // interpolated from rows i and i + 1 below (`shifted`) with weight f of the lower.
  struct AlignPlan {
    double dx_rect_px = 0.0;
    cv::Rect read, shifted;
    int i = 0;
    double f = 0.0;
  };
  // Per face to measure: the raw right rows its disparity reads (empty: it reads none), its
  // alignment if it has one, and the horizontal shift (rectified px) the disparity gets for it.
  struct FaceRows {
    cv::Range disparity;
    std::optional<AlignPlan> align;
    double align_dx_px = 0.0;
  };
  // Per track: the right view's per-frame displacement of the face point (px per frame period),
  // and the pair it was last measured in.
  struct TrackSync {
    std::optional<cv::Point2d> prev, cur;
    double shift_sigma_px = 0.0;
    uint64_t pair_index = 0;
  };
  // A face of a pair that waits for the next right frame.
  // Sync: the right view's vertical offset from the left one at the face, the right frame as it
  // is (at its own instant). In rectified views a point is on the same row in both cameras at
  // one instant, so what the bridge to the left instant leaves of it is the face's vertical
  // velocity times the timing error, whatever the face does in depth (TimeOffsetEstimator).
  struct VerticalOffset {
    bool ok = false;
    double dy_px = 0.0, sigma_px = 0.0;
  };
  struct PendingFace {
    size_t result_index = 0;
    int id = 0;
    double tau = 0.0;
    VerticalOffset vertical;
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
  // Fills the right-view motion of the face in `box_right` (rectified right px) between the
  // previous right frame and this one (`cur`, whose deferred form is `cur_image`, or null if
  // it came decoded); *measured is false if it could not be measured. Fails only if rows of
  // this frame that it reads cannot be decoded (rows of the previous frame that cannot be
  // decoded leave the motion unmeasured: that pair was already accepted).
  Status MeasureRightMotion(RightFrame* cur, const EncodedImage* cur_image,
                            const cv::Rect2d& box_right, const TrackSync& state,
                            double interval_frames, cv::Point2d* shift, double* sigma_px,
                            bool* measured);
  // The options MeasureRightMotion matches with: for a track whose motion is known (searched
  // closer to where it predicts) or not.
  FaceMotionOptions RightMotionOptions(bool known) const;
  // Sync with the time offset estimated online (not fixed, not switched off).
  bool EstimatingOffset() const {
    return options_.sync.mode != SyncMode::kOff && options_.sync.estimate_time_offset &&
           !options_.sync.time_offset_ms;
  }
  // This pair measures the faces' vertical offset (MeasureVerticalOffset) for the estimate.
  bool MeasuringVerticalOffset() const {
    return EstimatingOffset() && pair_index_ % options_.sync.vertical_every_pairs == 0;
  }
  // The raw rows of this pair's right frame that MeasureRightMotion may read for the face in
  // `box` (rectified left px) at any disparity of the search range, if it is `measured_now`,
  // and those the next pair's will likely read of it (empty if none): planned before the
  // disparity is known.
  cv::Range MotionRows(const cv::Rect2d& box, const TrackSync* state, double interval_frames,
                       bool measured_now) const;
  // Rectifies the parts of `roi` (rectified right px, inside the image) of `frame` that `valid`
  // does not cover yet into `buf`, and adds them to `valid`; first decodes the raw rows they
  // read that are missing from `image` (null: none can be). Fails if those cannot be decoded.
  Status FillRightView(RightFrame* frame, const EncodedImage* image, const cv::Rect& roi,
                       cv::Mat* buf, std::vector<cv::Rect>* valid);
  // Sync: plans the vertical shift of the right frame around `track`'s face by its last
  // right-view motion times `tau` (the face's height at the left instant). False: nothing to
  // shift (*dx_rect_px may still have been set: see PlanRightRows).
  bool PlanAlignment(const Track& track, double tau, AlignPlan* plan, double* dx_rect_px) const;
  // Makes right_aligned_ from `raw_right` as planned (rows of the plan must be decoded).
  void AlignRightView(const cv::Mat& raw_right, const AlignPlan& plan);
  // After the filter: adds the calibration's sigma to the face's and its reference distance.
  void AddSystematicTerms(FaceMeasurement* m) const;
  // Applies a bridge to a face: corrected disparity, depth, sigma, position.
  void Finish(FaceMeasurement* m, const Bridge& b, double tau, double skew_sigma_s, double period_s,
              int64_t timestamp_ns, bool update_filter);
  void CompletePending(Pending* pending, bool have_next);
  void AddOffsetSample(const FaceMeasurement& m, const Bridge& bridge, bool good_motion,
                       const VerticalOffset& vertical, double t_s, double period_s,
                       double offset_used_ms);
  // The rectified region of the left view (and, moved by the rounded disparity, of the right
  // one) that MeasureVerticalOffset reads for the face in `box` at `disparity_px`.
  cv::Rect VerticalOffsetRegion(const cv::Rect2d& box) const;
  // Measures the right view's vertical offset from the left at the face (see VerticalOffset):
  // whole-face sub-pixel matching of the left view's inner face into the right view. The
  // right rows it reads are planned with the disparity's (VerticalOffsetRegion); a missing one
  // is decoded (fails as EnsureRightRows does).
  Status MeasureVerticalOffset(const RectifiedPair& view, RightFrame* right,
                               const EncodedImage* right_image, const cv::Rect2d& box,
                               double disparity_px, VerticalOffset* out);
  // Deferred frames: the error for a decode failure (kCorrupt, naming the pair and the side);
  // a whole grey image into *full.
  static Error DecodeFailure(uint64_t pair_id, const char* side, const Error& error);
  static Status DecodeDeferredInFull(const EncodedImage& image, cv::Mat* full);
  // The raw right rows the disparity of a face in `box` reads (empty: none).
  cv::Range DisparityRows(const cv::Rect2d& box) const;
  // Plans face_rows_ for the faces of `to_measure` and, if `rows` is not null, appends every
  // raw right row they read to it (with sync on: generously, for the motion, whose box is not
  // known before the disparity is).
  void PlanRightRows(const std::vector<size_t>& to_measure, double tau, double interval_frames,
                     std::vector<cv::Range>* rows);
  // Starts `frame` as this pair's right frame: nothing decoded (scrambled in tests).
  void BeginRightFrame(RightFrame* frame);
  // Decodes the rows of `want` (any order, may overlap; sorted here) that `frame` does not hold
  // yet from `image` (null: the frame came decoded), in one pass counted in *pass_count.
  // Fails (and marks the frame failed) if they cannot be decoded.
  Status EnsureRightRows(RightFrame* frame, const EncodedImage* image, std::vector<cv::Range>* want,
                         uint64_t* pass_count);
  // Keeps what the next pair needs of this pair's right frame `frame` to read it as its
  // previous one: the encoded form `image` (null: it came decoded, every row is valid).
  static void KeepEncoded(RightFrame* frame, const EncodedImage* image);
  // Follows each face seen in the last frame from the previous left view to the current one
  // by whole-face matching (rectifying the regions each match reads in both); per track the
  // box in rectified px, or none where Haar must look (a weak match, or due for re-anchoring).
  std::vector<std::optional<cv::Rect2d>> FollowFaces();

  PipelineOptions options_;
  std::optional<ReferenceFrame> reference_;  // the calibration's, if any
  std::unique_ptr<Rectifier> rectifier_;
  std::unique_ptr<FaceDetector> detector_;
  std::unique_ptr<FaceTracker> tracker_;
  double min_disparity_px_ = 0.0, max_disparity_px_ = 0.0;
  bool have_first_ = false;
  int64_t first_timestamp_ns_ = 0;
  bool keep_rectified_ = false;
  bool stage_cpu_times_ = false;
  // This pair's right frame (right_frames_[cur_right_], decoded into its reused buffer only in
  // the rows read) and, with sync on, the previous pair's (the other one; the two are swapped
  // every sync pair, no copy). The state a failing right frame restores: the tracker and the
  // skew's as they were before this pair, the track sync states it changed.
  RightFrame right_frames_[2];
  int cur_right_ = 0;
  std::unique_ptr<FaceTracker> tracker_before_;
  SkewSmoother skew_before_;
  std::vector<std::pair<int, std::optional<TrackSync>>> sync_before_;
  bool scramble_undecoded_ = false;
  RightDecodeCounts right_decode_counts_;
  int64_t right_decode_cpu_ns_ = 0;  // this pair's, in EnsureRightRows
  // Scratch reused pair to pair: per face to measure its rows and alignment; row ranges.
  std::vector<FaceRows> face_rows_;
  std::vector<cv::Range> rows_want_, rows_fill_, rows_missing_;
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
  bool have_prev_right_ = false;  // right_frames_[1 - cur_right_] holds the previous frame
  uint64_t pair_index_ = 0;       // pairs processed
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
  cv::Mat vertical_left_, vertical_right_;  // MeasureVerticalOffset's regions, reused
  std::optional<Pending> pending_;
  std::vector<FrameResult> ready_;
};

}  // namespace stereodist
