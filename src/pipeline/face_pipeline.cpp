#include "stereodist/pipeline/face_pipeline.h"

#include <algorithm>
#include <cmath>

#include "stereodist/base/files.h"

namespace stereodist {

bool DepthRangeOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* what) {
    if (error) *error = what;
    return false;
  };
  if (!(min_m > 0.05)) return fail("min_m must be > 0.05");
  if (!(max_m > min_m && max_m <= 100)) return fail("max_m must be in (min_m, 100]");
  if (!(min_face_width_m > 0.03 && min_face_width_m < 1))
    return fail("min_face_width_m must be in (0.03, 1)");
  if (!(max_face_width_m > min_face_width_m && max_face_width_m < 2)) {
    return fail("max_face_width_m must be in (min_face_width_m, 2)");
  }
  return true;
}

bool PipelineOptions::IsValid(std::string* error) const {
  std::string e;
  auto fail = [&](const std::string& what) {
    if (error) *error = what;
    return false;
  };
  if (!depth.IsValid(&e)) return fail("depth." + e);
  if (!detect.IsValid(&e)) return fail("detect." + e);
  if (!disparity.IsValid(&e)) return fail("disparity." + e);
  if (!tracker.IsValid(&e)) return fail("tracker." + e);
  if (!filter.IsValid(&e)) return fail("filter." + e);
  if (!sync.IsValid(&e)) return fail("sync." + e);
  if (!(coast_confidence > 0 && coast_confidence <= 1))
    return fail("tracker.coast_confidence must be in (0, 1]");
  return true;
}

Result<std::unique_ptr<FacePipeline>> FacePipeline::Create(const StereoCalibration& calib,
                                                           const PipelineOptions& options) {
  std::string err;
  if (!options.depth.IsValid(&err)) return MakeError(ErrorCode::kInvalidArgument, "depth." + err);
  auto rect = Rectifier::Create(calib);
  if (!rect) return rect.error();
  auto rectifier = std::make_unique<Rectifier>(std::move(*rect));
  PipelineOptions o = options;
  const StereoGeometry& g = rectifier->geometry();
  // Face sizes follow from the depth range: the smallest face is a narrow face at the far
  // end, the largest a wide one at the near end (never more than the image).
  FaceDetectorOptions& d = o.detect;
  const cv::Size size = calib.image_size;
  if (d.min_face_px == 0) {
    d.min_face_px =
        std::max(20, static_cast<int>(std::floor(g.focal_px * options.depth.min_face_width_m /
                                                 options.depth.max_m)));
  }
  if (d.max_face_px == 0) {
    d.max_face_px = static_cast<int>(
        std::ceil(g.focal_px * options.depth.max_face_width_m / options.depth.min_m));
  }
  d.max_face_px =
      std::max(d.min_face_px, std::min(d.max_face_px, std::min(size.width, size.height)));
  if (!o.IsValid(&err)) return MakeError(ErrorCode::kInvalidArgument, err);
  auto det = FaceDetector::Create(o.detect, size);
  if (!det) return det.error();
  return std::unique_ptr<FacePipeline>(
      new FacePipeline(o, std::move(rectifier), std::move(*det), calib.reference));
}

FacePipeline::FacePipeline(const PipelineOptions& options, std::unique_ptr<Rectifier> rectifier,
                           std::unique_ptr<FaceDetector> detector,
                           std::optional<ReferenceFrame> reference)
    : options_(options),
      sync_on_(options.sync.mode != SyncMode::kOff),
      rectifier_(std::move(rectifier)),
      finder_(options.tracker, options.filter, options.sync.motion,
              options.detect.search_every_frame, rectifier_.get(), std::move(detector)),
      measurer_(rectifier_.get(), options.disparity, options.depth.min_m, options.depth.max_m,
                options.coast_confidence, std::move(reference)),
      sync_(options.sync, rectifier_.get(), options.disparity, measurer_.min_disparity_px(),
            measurer_.max_disparity_px()) {}

Result<FrameResult> FacePipeline::Process(const StereoFrame& pair) {
  ready_.clear();
  auto r = ProcessPair(pair, false);
  if (!r) return r.error();
  FrameResult out = std::move(ready_.back());
  ready_.clear();
  return out;
}

Result<std::vector<FrameResult>> FacePipeline::Push(const StereoFrame& pair) {
  ready_.clear();
  auto r = ProcessPair(pair, options_.sync.mode == SyncMode::kInterpolate);
  if (!r) return r.error();
  std::vector<FrameResult> out = std::move(ready_);
  ready_.clear();
  return out;
}

std::vector<FrameResult> FacePipeline::Flush() {
  std::vector<FrameResult> out;
  if (auto r = sync_.Flush(&finder_.tracker(), measurer_)) out.push_back(std::move(*r));
  return out;
}

struct FacePipeline::PassClock {
  explicit PassClock(bool stage_cpu_times) : old(SetStageCpuTiming(stage_cpu_times)) {}
  ~PassClock() { SetStageCpuTiming(old); }
  const bool old;
  const int64_t t0 = MonotonicNowNs();
  const int64_t c0 = ThreadCpuNs();
};

Status FacePipeline::ProcessPair(const StereoFrame& pair, bool may_wait) {
  const PassClock clock(stage_cpu_times_);
  if (Status s = CheckFrames(pair); !s) return s;
  FrameResult out;
  out.frame = pair.pair_id;
  out.timestamp_ns = pair.timestamp_ns;
  out.t_ns = pair.timestamp_ns - (have_first_ ? first_timestamp_ns_ : pair.timestamp_ns);
  out.skew_ms = pair.skew_ms;
  out.sync_mode = options_.sync.mode;
  // The frames: the left one decoded in full (the full and the motion search read all of it),
  // the right one only in the rows that are read, once the faces say which.
  const int64_t cd0 = StageCpuNs();
  if (Status s = finder_.Begin(pair.left, keep_rectified_); !s) {
    return DecodeFailure(pair.pair_id, "left", s.error());
  }
  out.times.decode_cpu_ns = StageCpuNs() - cd0;
  BeginRightFrame(pair);
  if (sync_on_) sync_.Begin(pair, out.t_ns, pair_index_, right_.have_previous(), &out);
  const int64_t t1 = MonotonicNowNs();
  // Where the faces are: followed, detected, tracked.
  const FoundFaces found = finder_.Find();
  out.faces_detected = found.detected;
  // Each face's disparity, depth and (sync) right-view motion.
  if (Status s = MeasureFaces(found.to_measure, may_wait, &out); !s) {
    return DecodeFailure(pair.pair_id, "right", s.error());
  }
  // Nothing below can fail: the pair is accepted.
  Commit(pair, &out);
  RecordTimes(found, clock, t1, &out.times);
  if (sync_on_ && sync_.Wait(&out)) return OkStatus();  // completed with the next right frame
  SortFaces(&out.faces);
  ready_.push_back(std::move(out));
  return OkStatus();
}

void FacePipeline::RecordTimes(const FoundFaces& found, const PassClock& clock, int64_t t1,
                               StageTimes* times) const {
  times->rectify_ns = t1 - clock.t0;
  times->detect_ns = found.detect_ns;
  times->total_ns = MonotonicNowNs() - clock.t0;
  times->other_ns = times->total_ns - times->rectify_ns - times->detect_ns - times->disparity_ns;
  times->rectify_cpu_ns += found.rectify_quarter_cpu_ns;
  times->rectify_quarter_cpu_ns = found.rectify_quarter_cpu_ns;
  times->detect_cpu_ns = found.detect_cpu_ns;
  times->follow_cpu_ns = found.follow_cpu_ns;
  times->detect_track_cpu_ns = found.detect_track_cpu_ns;
  times->detect_search_cpu_ns = found.detect_search_cpu_ns;
  times->detect_motion_cpu_ns = found.detect_motion_cpu_ns;
  times->sync_cpu_ns += sync_.cpu_ns();
  times->total_cpu_ns = ThreadCpuNs() - clock.c0;
}

Status FacePipeline::CheckFrames(const StereoFrame& pair) const {
  const cv::Size size = rectifier_->image_size();
  for (const Frame* f : {&pair.left, &pair.right}) {
    if (!f->has_image() || (f->deferred.empty() && f->gray.type() != CV_8UC1)) {
      return MakeError(ErrorCode::kInvalidArgument,
                       "pair " + std::to_string(pair.pair_id) + ": no grey image");
    }
    if (f->size() != size) {
      return MakeError(ErrorCode::kInvalidArgument,
                       "pair " + std::to_string(pair.pair_id) + ": frames are " +
                           std::to_string(f->size().width) + "x" +
                           std::to_string(f->size().height) + " but the calibration is for " +
                           std::to_string(size.width) + "x" + std::to_string(size.height));
    }
  }
  return OkStatus();
}

LazyFrame& FacePipeline::BeginRightFrame(const StereoFrame& pair) {
  // With sync on the last pair's frame becomes the previous one (the two buffers change roles,
  // nothing is copied).
  LazyFrame& right = right_.Begin(sync_on_);
  if (!pair.right.deferred.empty()) {
    right.BeginDeferred(pair.right.deferred, rectifier_->image_size());
  } else {
    right.BeginDecoded(pair.right.gray);
  }
  if (scramble_right_) {  // the previous frame's rows that were not decoded too
    const uint8_t value = (pair_index_ % 2) ? 255 : 0;
    right.ScrambleInvalidRows(value);
    if (sync_on_ && right_.have_previous()) right_.previous().ScrambleInvalidRows(value);
  }
  return right;
}

Status FacePipeline::DecodePlannedRows(const std::vector<size_t>& to_measure,
                                       int64_t* plan_cpu_ns) {
  const int64_t c0 = StageCpuNs();
  LazyFrame& right = right_.current();
  const bool deferred = right.deferred();
  rows_want_.clear();
  face_rows_.resize(to_measure.size());
  for (size_t k = 0; k < to_measure.size(); ++k) {
    const Track& track = finder_.tracks()[to_measure[k]];
    FaceRows& fr = face_rows_[k];
    fr.align_dx_px = 0.0;
    fr.align.reset();
    AlignPlan a;
    if (sync_on_ && sync_.PlanAlignment(track, &a, &fr.align_dx_px)) fr.align = a;
    if (!deferred) continue;
    // An aligned face's disparity reads the shifted copy, made from these rows.
    fr.disparity = fr.align ? cv::Range() : measurer_.DisparityRows(track.box);
    if (!fr.disparity.empty()) rows_want_.push_back(fr.disparity);
    if (fr.align) {
      rows_want_.emplace_back(a.read.y, a.read.br().y);
      if (a.shifted.area() > 0) {
        rows_want_.emplace_back(a.shifted.y + a.i, a.shifted.br().y + a.i + 1);
      }
    }
    if (sync_on_) sync_.AppendRows(track, &rows_want_);
  }
  *plan_cpu_ns = StageCpuNs() - c0;
  if (!deferred) return OkStatus();
  return right.Need(&rows_want_, &right_.passes().planned);
}

Status FacePipeline::MeasureFaces(const std::vector<size_t>& to_measure, bool may_wait,
                                  FrameResult* out) {
  StageTimes* times = &out->times;
  // The right rows the faces read, decoded in one pass (a stage that finds rows missing all
  // the same decodes them then). The plan is mostly the alignment's with sync on, the decode's
  // without.
  int64_t plan_cpu_ns = 0;
  const Status planned = DecodePlannedRows(to_measure, &plan_cpu_ns);
  (sync_on_ ? times->sync_cpu_ns : times->decode_cpu_ns) += plan_cpu_ns;
  if (!planned) return planned;
  LazyFrame& right = right_.current();
  const RectifiedPair view(rectifier_.get(), &finder_.left_view(), right.raw());
  for (size_t k = 0; k < to_measure.size(); ++k) {
    const size_t idx = to_measure[k];
    Track& track = finder_.tracks()[idx];
    const FaceRows& rows = face_rows_[k];
    const int64_t ta = MonotonicNowNs(), ca = StageCpuNs();
    // Sync: the disparity model is horizontal, so a face that moves vertically between the two
    // exposures leaves a residual (counted as noise: a sigma several times too large at 16 ms);
    // the right frame is first brought to the face's height at the left instant (planned in
    // DecodePlannedRows). The rows read were decoded there; checked here all the same.
    std::optional<RectifiedPair> aligned;
    if (rows.align) {
      if (Status s = sync_.AlignRightView(&right, *rows.align, &right_.passes().extra_current);
          !s) {
        return s;
      }
      aligned.emplace(rectifier_.get(), &finder_.left_view(), sync_.aligned());
    } else if (right.deferred() && !rows.disparity.empty()) {
      rows_want_.assign(1, rows.disparity);
      if (Status s = right.Need(&rows_want_, &right_.passes().extra_current); !s) return s;
    }
    const int64_t align_cpu_ns = StageCpuNs() - ca;  // sync's, not the disparity's
    FaceMeasurement m;
    // The alignment moved the right view sideways too: the disparity gets that shift.
    const bool measured = measurer_.Measure(aligned ? *aligned : view, track, rows.align_dx_px, &m);
    times->disparity_ns += MonotonicNowNs() - ta;
    times->disparity_cpu_ns += StageCpuNs() - ca - align_cpu_ns;
    times->sync_cpu_ns += align_cpu_ns;
    if (!measured) continue;
    finder_.SetMeasured(idx, m.raw_depth_m);
    if (sync_on_) {
      // Bridged to the left instant at Commit, or when the next right frame has come.
      if (Status s = sync_.MeasureFace(&right_, view, track, m, out->faces.size(), may_wait); !s) {
        return s;
      }
    } else {
      measurer_.Conclude(&m, &track.filter, out->timestamp_ns);
    }
    out->faces.push_back(m);
  }
  return OkStatus();
}

void FacePipeline::Commit(const StereoFrame& pair, FrameResult* out) {
  if (!have_first_) {
    have_first_ = true;
    first_timestamp_ns_ = pair.timestamp_ns;
  }
  StageTimes& times = out->times;
  times.decode_cpu_ns += right_.TakeDecodeCpuNs();
  // With sync on this right frame is the next pair's previous one (it stays in its buffer).
  right_.Commit(sync_on_);
  if (keep_rectified_) out->rectified_left = finder_.left_view().image().clone();
  times.rectify_cpu_ns = finder_.rectify_cpu_ns();
  times.left_rectified_frac =
      static_cast<double>(finder_.pixels_rectified()) / rectifier_->image_size().area();
  finder_.Commit();
  // The depth filters are updated here with sync on (the committed tracks'): the pair that
  // waited for this right frame, then this pair's faces.
  if (sync_on_) sync_.Commit(pair.timestamp_ns, &finder_.tracker(), measurer_, out, &ready_);
  ++pair_index_;
}

Error FacePipeline::DecodeFailure(uint64_t pair_id, const char* side, const Error& error) {
  return MakeError(ErrorCode::kCorrupt,
                   "pair " + std::to_string(pair_id) + ": " + side + " frame: " + error.message);
}

}  // namespace stereodist
