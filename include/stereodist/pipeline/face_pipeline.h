// The per-pair work: rectify, detect and track faces, measure each face's disparity, turn it
// into depth, position and uncertainty. One pair's pass is a short list of stages (FaceFinder,
// FaceMeasurer, SyncStage, on a LazyFrame right view), each holding its own state; the stages
// that hold state across pairs commit it only once the pair can no longer fail.
#pragma once

#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "stereodist/base/result.h"
#include "stereodist/capture/frame.h"
#include "stereodist/detect/face_detector.h"
#include "stereodist/io/calibration.h"
#include "stereodist/pipeline/face_finder.h"
#include "stereodist/pipeline/face_measurer.h"
#include "stereodist/pipeline/frame_result.h"
#include "stereodist/pipeline/lazy_frame.h"
#include "stereodist/pipeline/sync.h"
#include "stereodist/pipeline/sync_stage.h"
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
  SyncOptions sync;               // free-running cameras: right view brought to the left instant
  double coast_confidence = 0.7;  // confidence factor per frame a face is reported undetected

  bool IsValid(std::string* error) const;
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
  const TimeOffsetEstimate& time_offset() const { return sync_.time_offset(); }

  // Keeps each pair's whole rectified left frame in FrameResult::rectified_left (annotation,
  // the web view). The whole frame is then rectified at once; otherwise only the regions that
  // following, detection and the disparity read (the output is the same either way).
  void set_keep_rectified(bool keep) { keep_rectified_ = keep; }
  // Measures each stage's CPU time (StageTimes' *_cpu_ns but total_cpu_ns, which is always
  // measured). Off by default: the thread CPU clock is a system call, about 30 a pair for the
  // breakdown (0.05 ms on a VM); the benchmarks turn it on.
  void set_stage_cpu_times(bool on) { stage_cpu_times_ = on; }
  // Tests: the left view's pixels that were not rectified are overwritten with a pattern every
  // pair, so that a read of a region that was not rectified changes the result (FaceFinder).
  void set_scramble_unrectified_left(bool scramble) { finder_.set_scramble_unrectified(scramble); }
  // Tests: the rows of a partially decoded right frame that were not decoded (this pair's, and
  // with sync on the previous pair's, which sync reads too) and (sync) the pixels of the
  // vertically aligned right frame and of the rectified right views that were not made, are
  // overwritten with a pattern every pair, so that a read outside what was provided changes
  // the result (the right LazyFrames and SyncStage).
  void set_scramble_undecoded_rows(bool scramble) {
    scramble_right_ = scramble;
    sync_.set_scramble(scramble);
  }
  // The last pair's partially decoded right frame (raw px) and its rows that were decoded.
  const cv::Mat& right_decoded() const { return right_.last().raw(); }
  std::vector<cv::Range> right_rows_decoded() const { return right_.last().rows_valid(); }
  // Decoding passes over deferred right frames so far (see DecodePasses).
  using RightDecodeCounts = DecodePasses;
  const RightDecodeCounts& right_decode_counts() const { return right_.passes(); }
  // The rectangles of the last pair's left view that were rectified so far (rectified px;
  // the next pair's following may add some).
  const std::vector<cv::Rect>& left_rectified() const { return finder_.last_left_rectified(); }
  const Rectifier& rectifier() const { return *rectifier_; }
  const PipelineOptions& options() const { return options_; }
  // Disparity search range (px) from the depth range.
  double min_disparity_px() const { return measurer_.min_disparity_px(); }
  double max_disparity_px() const { return measurer_.max_disparity_px(); }

 private:
  // Per face to measure: the raw right rows its disparity reads (empty: it reads none), its
  // alignment if it has one, and the horizontal shift (rectified px) the disparity gets for it.
  struct FaceRows {
    cv::Range disparity;
    std::optional<AlignPlan> align;
    double align_dx_px = 0.0;
  };
  // Wall and CPU clocks of one pass, and the stage timing setting restored when it ends.
  struct PassClock;

  FacePipeline(const PipelineOptions& options, std::unique_ptr<Rectifier> rectifier,
               std::unique_ptr<FaceDetector> detector, std::optional<ReferenceFrame> reference);
  // Processes a pair; complete results go to ready_ (a waiting pair to the sync stage).
  Status ProcessPair(const StereoFrame& pair, bool may_wait);
  // kInvalidArgument if a frame of the pair has no grey image or not the calibration's size.
  Status CheckFrames(const StereoFrame& pair) const;
  // Starts this pair's right frame (nothing decoded of a deferred one yet).
  LazyFrame& BeginRightFrame(const StereoFrame& pair);
  // Plans face_rows_ for the faces of `to_measure` and, for a deferred right frame, decodes
  // in one pass every raw right row they read (with sync on: generously, for the motion,
  // whose box is not known before the disparity is). Fails if those cannot be decoded.
  Status DecodePlannedRows(const std::vector<size_t>& to_measure, int64_t* plan_cpu_ns);
  // Decodes the rows planned, then measures every face of `to_measure` into out->faces (with
  // sync on, its motion too). Fails only if rows of the right frame that it reads cannot be
  // decoded.
  Status MeasureFaces(const std::vector<size_t>& to_measure, bool may_wait, FrameResult* out);
  // The pair cannot fail any more: every stage that holds state across pairs commits it.
  void Commit(const StereoFrame& pair, FrameResult* out);
  // Fills the stage times that Commit and the stages did not (`t1`: detection began).
  void RecordTimes(const FoundFaces& found, const PassClock& clock, int64_t t1,
                   StageTimes* times) const;
  // The error for a deferred frame that cannot be decoded (kCorrupt, naming the pair and side).
  static Error DecodeFailure(uint64_t pair_id, const char* side, const Error& error);

  PipelineOptions options_;
  bool sync_on_ = false;  // options_.sync.mode is not off
  std::unique_ptr<Rectifier> rectifier_;
  // The stages, in the order a pair passes them.
  FaceFinder finder_;
  FaceMeasurer measurer_;
  SyncStage sync_;
  // This pair's right frame and, with sync on, the previous pair's.
  LazyFrameHistory right_;
  bool have_first_ = false;  // first_timestamp_ns_ is set
  int64_t first_timestamp_ns_ = 0;
  uint64_t pair_index_ = 0;  // pairs accepted
  bool keep_rectified_ = false;
  bool stage_cpu_times_ = false;
  bool scramble_right_ = false;
  // Scratch reused pair to pair: per face to measure its rows and alignment; row ranges.
  std::vector<FaceRows> face_rows_;
  std::vector<cv::Range> rows_want_;
  std::vector<FrameResult> ready_;
};

}  // namespace stereodist
