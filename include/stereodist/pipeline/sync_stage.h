// The pair's sync stage (sync.mode not off: free-running cameras): the skew the measurement
// uses (smoothed stamps minus the time offset), each face's right-view motion between the
// right frames, the bridge of its disparity to the left frame's instant, the vertical
// alignment of the right view before the disparity, the time offset's samples, and in mode
// interpolate the pair that waits for the next right frame.
#pragma once

#include <cstdint>
#include <map>
#include <opencv2/core.hpp>
#include <optional>
#include <vector>

#include "stereodist/base/result.h"
#include "stereodist/capture/frame.h"
#include "stereodist/pipeline/face_measurer.h"
#include "stereodist/pipeline/frame_result.h"
#include "stereodist/pipeline/lazy_frame.h"
#include "stereodist/pipeline/sync.h"
#include "stereodist/pipeline/tracker.h"
#include "stereodist/stereo/face_motion.h"
#include "stereodist/stereo/rectifier.h"

namespace stereodist {

// Sync's vertical shift of the right view around one face (SyncStage::AlignRightView): the
// horizontal shift that comes with it (rectified px), the raw pixels made (`read`), those of them
// interpolated from rows i and i + 1 below (`shifted`) with weight f of the lower.
struct AlignPlan {
  double dx_rect_px = 0.0;
  cv::Rect read, shifted;
  int i = 0;
  double f = 0.0;
};

// Its state across pairs (skew, time offset, per-track motion, the rectified right regions of
// the previous frame, the waiting pair) changes only at Commit: a pair that fails before it
// leaves the stage as it was. Thread-bound.
class SyncStage {
 public:
  // `rectifier` is not owned and outlives the stage; the disparity range and options are the
  // measurer's (what the disparity reads is planned here too).
  SyncStage(const SyncOptions& options, const Rectifier* rectifier,
            const RoiDisparityOptions& disparity, double min_disparity_px, double max_disparity_px);

  // Starts a pair at `t_ns` (since the first pair), the `pair_index`-th accepted one; sets
  // out->sync_skew_ms. `have_previous`: the previous pair's right frame is kept.
  void Begin(const StereoFrame& pair, int64_t t_ns, uint64_t pair_index, bool have_previous,
             FrameResult* out);
  // Plans the vertical shift of the right frame around `track`'s face by its last right-view
  // motion (the face's height at the left instant). False: nothing to shift (*dx_rect_px may
  // still have been set: the disparity gets it either way).
  bool PlanAlignment(const Track& track, AlignPlan* plan, double* dx_rect_px) const;
  // Appends the raw right rows this pair's motion and vertical offset may read of `track`'s
  // face at any disparity of the search range, and those the next pair's will likely read of
  // it (planned before the disparity is known).
  void AppendRows(const Track& track, std::vector<cv::Range>* rows) const;
  // Makes the right frame shifted as planned around one face (decoding the rows it reads of
  // `right`, passes counted in *passes); its pixels are valid where the face's disparity reads
  // them. Fails if those rows cannot be decoded.
  Status AlignRightView(LazyFrame* right, const AlignPlan& plan, uint64_t* passes);
  const cv::Mat& aligned() const { return right_aligned_; }
  // Measures the right-view motion (and vertical offset) of a face measured as `m`
  // (FaceMeasurement::raw_*), to be bridged at Commit (or, waiting, when the next right frame
  // has come); it is out->faces[result_index]. Fails only if rows of this pair's right frame
  // that it reads cannot be decoded.
  Status MeasureFace(LazyFrameHistory* right, const RectifiedPair& view, const Track& track,
                     const FaceMeasurement& m, size_t result_index, bool may_wait);
  // Accepts the pair: the waiting pair, if any, is completed and appended to *ready; this pair's
  // faces that do not wait are bridged (filtered with `tracker`'s depth filters, concluded by
  // `measurer`); the state becomes this pair's.
  void Commit(int64_t timestamp_ns, FaceTracker* tracker, const FaceMeasurer& measurer,
              FrameResult* out, std::vector<FrameResult>* ready);
  // True if this (committed) pair waits for the next right frame: *out is held until then.
  bool Wait(FrameResult* out);
  // The waiting pair completed without a next frame (end of the stream), if there is one.
  std::optional<FrameResult> Flush(FaceTracker* tracker, const FaceMeasurer& measurer);

  const TimeOffsetEstimate& time_offset() const { return offset_.estimate(); }
  // This pair's CPU time in the stage (ns; its share of StageTimes::sync_cpu_ns).
  int64_t cpu_ns() const { return cpu_ns_; }
  // Tests: the pixels of the vertically aligned right frame and of the rectified right views
  // that were not made are overwritten with a pattern every pair.
  void set_scramble(bool scramble) { scramble_ = scramble; }

 private:
  // Per track: the right view's per-frame displacement of the face point (px per frame period),
  // and the pair it was last measured in.
  struct TrackSync {
    std::optional<cv::Point2d> prev, cur;
    double shift_sigma_px = 0.0;
    uint64_t pair_index = 0;
  };
  // The right view's vertical offset from the left one at the face, the right frame as it
  // is (at its own instant). In rectified views a point is on the same row in both cameras at
  // one instant, so what the bridge to the left instant leaves of it is the face's vertical
  // velocity times the timing error, whatever the face does in depth (TimeOffsetEstimator).
  struct VerticalOffset {
    bool ok = false;
    double dy_px = 0.0, sigma_px = 0.0;
  };
  // A face of a pair that waits for the next right frame.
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
  // A face of this pair bridged at Commit.
  struct Current {
    size_t index;
    Bridge bridge;
    bool good_motion;
    VerticalOffset vertical;
  };

  // The right view's motion is measured only with a previous frame about a period back.
  bool CanMeasureMotion() const {
    return have_previous_ && interval_frames_ > 0.5 && interval_frames_ < 2.5;
  }
  // The track's motion state as this pair sees it (none after a gap).
  const TrackSync* LastSync(int id) const;
  // Fills the right-view motion of the face in `box_right` (rectified right px) between the
  // previous right frame and this one; *measured is false if it could not be measured. Fails
  // only if rows of this frame that it reads cannot be decoded (rows of the previous frame that
  // cannot be decoded leave the motion unmeasured: that pair was already accepted).
  // `vertical`: where the vertical match will read this frame (or null), reduced with the face
  // if it matches at the same level (right_reduced_).
  struct VerticalPlan;
  Status MeasureRightMotion(LazyFrameHistory* right, const cv::Rect2d& box_right,
                            const TrackSync& state, const VerticalPlan* vertical,
                            cv::Point2d* shift, double* sigma_px, bool* measured);
  // The options MeasureRightMotion matches with: for a track whose motion is known (searched
  // closer to where it predicts) or not.
  FaceMotionOptions RightMotionOptions(bool known) const;
  // Sync with the time offset estimated online (not fixed).
  bool EstimatingOffset() const {
    return options_.estimate_time_offset && !options_.time_offset_ms;
  }
  // This pair measures the faces' vertical offset (MeasureVerticalOffset) for the estimate.
  bool MeasuringVerticalOffset() const {
    return EstimatingOffset() && pair_index_ % options_.vertical_every_pairs == 0;
  }
  // The raw rows of this pair's right frame that MeasureRightMotion may read for the face in
  // `box` (rectified left px) at any disparity of the search range, if it is `measured_now`,
  // and those the next pair's will likely read of it (empty if none).
  cv::Range MotionRows(const cv::Rect2d& box, const TrackSync* state, bool measured_now) const;
  // Rectifies the parts of `roi` (rectified right px, inside the image) of `frame` that `valid`
  // does not cover yet into `buf`, and adds them to `valid`; first decodes the raw rows they
  // read that are missing (passes counted in *passes). Fails if those cannot be decoded.
  Status FillRightView(LazyFrame* frame, uint64_t* passes, const cv::Rect& roi, cv::Mat* buf,
                       std::vector<cv::Rect>* valid);
  // Applies a bridge to a face: the corrected disparity, its sigma, the raw depth it gives.
  void ApplyBridge(FaceMeasurement* m, const Bridge& b, double tau, double skew_sigma_s,
                   double period_s) const;
  // Bridges a face and completes it (ApplyBridge, then the measurer with the track's filter).
  void Finish(FaceMeasurement* m, const Bridge& b, double tau, double skew_sigma_s, double period_s,
              int64_t timestamp_ns, FaceTracker* tracker, const FaceMeasurer& measurer) const;
  void CompletePending(Pending* pending, bool have_next, FaceTracker* tracker,
                       const FaceMeasurer& measurer);
  void AddOffsetSample(const FaceMeasurement& m, const Bridge& bridge, bool good_motion,
                       const VerticalOffset& vertical, double t_s, double period_s,
                       double offset_used_ms, double skew_ms);
  // The options MeasureVerticalOffset matches with.
  FaceMotionOptions VerticalOptions() const;
  // How MeasureVerticalOffset matches the face in `box` (left view px) at `disparity_px`: the
  // left view's inner face into the right view where the disparity puts it, each view seen
  // from a column (so that the matching level's pixels fall on the same places of the face in
  // both), and the rectified pixels each reads.
  struct VerticalPlan {
    int left_x0 = 0, right_x0 = 0;  // first column of each view as the match sees it
    cv::Rect2d box_in;              // the face in the left view so seen
    cv::Point2d guess;              // where the match starts, px
    int level = 0;                  // the matching level
    cv::Rect right_px;              // the right view's pixels it reads (image coordinates)
    cv::Rect left_roi, right_roi;   // of those of each view, what is inside the image
    bool usable = false;            // enough of the face inside both views
  };
  VerticalPlan PlanVertical(const cv::Rect2d& box, double disparity_px) const;
  // Measures the right view's vertical offset from the left at the face (see VerticalOffset):
  // whole-face sub-pixel matching of the left view's inner face into the right view. The
  // right rows it reads are planned with the disparity's (PlanVertical); a missing one
  // is decoded (fails as LazyFrame::Need does).
  Status MeasureVerticalOffset(const RectifiedPair& view, LazyFrameHistory* right,
                               const VerticalPlan& plan, VerticalOffset* out);

  SyncOptions options_;
  const Rectifier* rectifier_;
  RoiDisparityOptions disparity_options_;
  double min_disparity_px_, max_disparity_px_;
  bool scramble_ = false;

  // Committed state.
  SkewSmoother skew_;
  TimeOffsetEstimator offset_;
  std::map<int, TrackSync> track_sync_;
  int64_t prev_left_ns_ = 0;
  double prev_right_s_ = 0.0;   // previous right frame's time (left clock, smoothed skew), s
  double period_s_ = 1.0 / 30;  // left frame period, s (from the timestamps)
  std::optional<Pending> pending_;
  // The rectified right view around faces: this pair's and the last pair's (swapped at Commit,
  // so a region rectified as this pair's is the next one's previous view), and the rectangles
  // of each that are filled.
  cv::Mat right_cur_buf_, right_prev_buf_;
  std::vector<cv::Rect> right_cur_valid_, right_prev_valid_;

  // This pair's, made from the committed state at Begin and committed at Commit.
  SkewSmoother skew_next_;
  double period_next_s_ = 1.0 / 30;
  std::vector<std::pair<int, TrackSync>> track_sync_next_;
  std::vector<Current> current_;
  Pending next_pending_;
  uint64_t pair_index_ = 0;
  bool have_previous_ = false;
  double t_s_ = 0.0, tau_ = 0.0, skew_sigma_s_ = 0.0, right_s_ = 0.0, interval_frames_ = 1.0;
  double offset_used_ms_ = 0.0;
  int64_t cpu_ns_ = 0;

  // Reused buffers: the right frame shifted vertically around one face (made only in the raw
  // pixels that face's disparity reads), the rectified left view where MeasureVerticalOffset
  // reads it (full size, filled only there: it matches in image coordinates, on the right
  // view's grid), the matching's, and FillRightView's rows.
  cv::Mat right_aligned_, vertical_left_;
  FaceMotionWorkspace motion_ws_;
  // The current right view reduced around one face for its motion match and its vertical match
  // (MeasureRightMotion), both of which read it at one level; cleared for each face.
  ReducedRegion right_reduced_;
  std::vector<cv::Range> rows_fill_, rows_want_;
};

}  // namespace stereodist
