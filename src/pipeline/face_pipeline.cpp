#include "stereodist/pipeline/face_pipeline.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "stereodist/base/files.h"
#include "stereodist/capture/frame_decoder.h"
#include "stereodist/stereo/face_motion.h"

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
  std::unique_ptr<FacePipeline> p(new FacePipeline());
  p->options_ = options;
  p->reference_ = calib.reference;
  p->rectifier_ = std::make_unique<Rectifier>(std::move(*rect));
  const StereoGeometry& g = p->rectifier_->geometry();
  // Face sizes follow from the depth range: the smallest face is a narrow face at the far
  // end, the largest a wide one at the near end (never more than the image).
  FaceDetectorOptions& d = p->options_.detect;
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
  if (!p->options_.IsValid(&err)) return MakeError(ErrorCode::kInvalidArgument, err);
  auto det = FaceDetector::Create(p->options_.detect, size);
  if (!det) return det.error();
  p->detector_ = std::move(*det);
  p->tracker_ = std::make_unique<FaceTracker>(options.tracker, options.filter);
  p->tracker_before_ = std::make_unique<FaceTracker>(options.tracker, options.filter);
  p->offset_ = TimeOffsetEstimator(p->options_.sync);
  p->skew_ = SkewSmoother(static_cast<int>(p->options_.sync.skew_window));
  if (p->options_.sync.mode != SyncMode::kOff) {  // only sync matches the right view's motion
    p->right_cur_buf_ = cv::Mat::zeros(size, CV_8UC1);
    p->right_prev_buf_ = cv::Mat::zeros(size, CV_8UC1);
  }
  p->min_disparity_px_ = g.DisparityFromDepth(options.depth.max_m);
  p->max_disparity_px_ = g.DisparityFromDepth(options.depth.min_m);
  return p;
}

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
  if (!pending_) return out;
  Pending p = std::move(*pending_);
  pending_.reset();
  CompletePending(&p, false);
  out.push_back(std::move(p.result));
  return out;
}

namespace {

// Largest first; ties by id so the order is deterministic.
void SortFaces(std::vector<FaceMeasurement>* faces) {
  std::sort(faces->begin(), faces->end(), [](const FaceMeasurement& a, const FaceMeasurement& b) {
    if (a.box.area() != b.box.area()) return a.box.area() > b.box.area();
    return a.id < b.id;
  });
}

// The left view as the detector reads it: full resolution regions rectified where asked;
// the 1/4 scale view of the motion search rectified directly from the raw frame
// (Rectifier::RectifyQuarter), whether or not the whole frame is rectified, so that the output
// does not depend on it.
class LeftDetectionImage final : public DetectionImage {
 public:
  LeftDetectionImage(const Rectifier* rectifier, PartialRectification* view, cv::Mat* scratch)
      : rectifier_(rectifier), view_(view), scratch_(scratch) {}
  cv::Size size() const override { return rectifier_->image_size(); }
  const cv::Mat& Ensure(const cv::Rect& roi) override {
    view_->Ensure(roi);
    return view_->image();
  }
  void Quarter(cv::Mat* small) override {
    const int64_t c0 = StageCpuNs();
    rectifier_->RectifyQuarter(Side::kLeft, *view_->raw(), small, scratch_);
    quarter_cpu_ns_ += StageCpuNs() - c0;
  }
  int64_t quarter_cpu_ns() const { return quarter_cpu_ns_; }

 private:
  const Rectifier* rectifier_;
  PartialRectification* view_;
  cv::Mat* scratch_;
  int64_t quarter_cpu_ns_ = 0;
};

}  // namespace

Status FacePipeline::FillRightView(RightFrame* frame, const EncodedImage* image,
                                   const cv::Rect& roi, cv::Mat* buf,
                                   std::vector<cv::Rect>* valid) {
  std::vector<cv::Rect> todo{roi}, rest;
  for (const cv::Rect& v : *valid) {
    rest.clear();
    for (const cv::Rect& t : todo) SubtractRect(t, v, &rest);
    todo.swap(rest);
  }
  // The raw rows the rectification of what is missing reads, decoded first where they are not.
  rows_fill_.clear();
  for (const cv::Rect& t : todo) {
    if (t.area() <= 0) continue;
    const cv::Rect src = rectifier_->SourceRect(Side::kRight, t, 1);
    if (src.area() > 0) rows_fill_.emplace_back(src.y, src.br().y);
  }
  uint64_t* passes = frame == &right_frames_[cur_right_] ? &right_decode_counts_.extra_current
                                                         : &right_decode_counts_.extra_previous;
  if (Status s = EnsureRightRows(frame, image, &rows_fill_, passes); !s) return s;
  for (const cv::Rect& t : todo) {
    if (t.area() <= 0) continue;
    cv::Mat dst = (*buf)(t);  // RectifyRoi writes into it (same size and type: no reallocation)
    rectifier_->RectifyRoi(Side::kRight, frame->raw, t, &dst);
    valid->push_back(t);
  }
  return OkStatus();
}

FaceMotionOptions FacePipeline::RightMotionOptions(bool known) const {
  const SyncOptions& so = options_.sync;
  // Matched at the sync's own (coarser) scale; with a motion known the face is searched closer
  // to where it predicts.
  FaceMotionOptions mo = so.motion;
  mo.max_inner_width_px = std::min(mo.max_inner_width_px, so.motion_inner_width_px);
  if (known) mo.max_shift_frac = std::min(mo.max_shift_frac, so.known_motion_shift_frac);
  return mo;
}

Status FacePipeline::MeasureRightMotion(RightFrame* cur, const EncodedImage* cur_image,
                                        const cv::Rect2d& box_r, const TrackSync& st,
                                        double interval_frames, cv::Point2d* shift,
                                        double* sigma_px, bool* measured) {
  *measured = false;
  const FaceMotionOptions mo = RightMotionOptions(st.cur.has_value());
  const FaceMotionOptions known = RightMotionOptions(true);
  const cv::Point2d guess = st.cur ? *st.cur * interval_frames : cv::Point2d(0, 0);
  const cv::Size size = rectifier_->image_size();
  const cv::Rect image(0, 0, size.width, size.height);
  // Matched backwards (current box into the previous frame), so a face seen for the first time
  // has a motion too. It reads fp.prev of this frame and fp.cur of the previous one; this frame
  // is rectified also where the next pair's match will read it (the face where it is now,
  // refined from a known motion), so that the next pair finds it rectified. (MotionRows plans
  // the rows of the search, a superset, before the box is known.) A face whose motion is known
  // is refined from it first: that reads far less than the search, which is the fallback.
  const cv::Rect ahead = RefineFootprint(box_r, cv::Point2d(0, 0), known).cur;
  RightFrame& prev = right_frames_[1 - cur_right_];
  // Rows of the previous frame that cannot be decoded (a frame damaged below the rows its own
  // pair read) leave this motion unmeasured: that pair was accepted, and skipping this one
  // would skip every pair after it that reads those rows too.
  bool unmeasured = false;
  auto fill = [&](const FaceMatchFootprint& fp) -> Status {
    const cv::Rect cur_roi = (fp.prev | ahead) & image;
    const cv::Rect prev_roi = fp.cur & image;
    if (cur_roi.area() <= 0 || prev_roi.area() <= 0) {
      unmeasured = true;  // nothing to match
      return OkStatus();
    }
    if (Status s = FillRightView(cur, cur_image, cur_roi, &right_cur_buf_, &right_cur_valid_); !s) {
      return s;
    }
    unmeasured =
        !FillRightView(&prev, &prev.encoded, prev_roi, &right_prev_buf_, &right_prev_valid_);
    return OkStatus();
  };
  FaceMotion fm;
  if (st.cur) {
    if (Status s = fill(RefineFootprint(box_r, -guess, mo)); !s) return s;
    if (unmeasured) return OkStatus();
    fm = RefineFaceMotion(right_cur_buf_, right_prev_buf_, box_r, -guess, mo, &motion_ws_);
  }
  if (fm.status != FaceMotionStatus::kOk) {
    if (Status s = fill(MatchFootprint(box_r, -guess, mo)); !s) return s;
    if (unmeasured) return OkStatus();
    fm = MatchFaceBetweenFrames(right_cur_buf_, right_prev_buf_, box_r, -guess, mo, &motion_ws_);
  }
  if (fm.status != FaceMotionStatus::kOk) return OkStatus();
  *shift = -fm.shift_px;
  *sigma_px = fm.shift_sigma_px;
  *measured = true;
  return OkStatus();
}

cv::Range FacePipeline::MotionRows(const cv::Rect2d& box, const TrackSync* st,
                                   double interval_frames, bool measured_now) const {
  const bool have_motion = st && st->cur;
  const FaceMotionOptions mo = RightMotionOptions(have_motion);
  // The next pair matches its face back into this frame: the footprint of the face where it
  // is now, searched as the next pair will (with the motion this pair measures, or as a face
  // seen for the first time), grown by what the box may still move between the pairs (the
  // tracker's jitter and a change of size: a few rows). Without these rows that pair would
  // decode this frame again, entropy data from the top, for a few rows at the edge. (Callgrind,
  // interpolate, per pair at 640x480 / 1280x720: without them 40.71 / - M instructions, with
  // 0 px 40.70, 4 px + 5 % of the box 40.35 / 81.69, 8 px + 10 % 40.48 / 82.01.)
  const FaceMotionOptions next = RightMotionOptions(measured_now);
  const int next_margin_px = 4 + static_cast<int>(std::ceil(0.05 * box.height));
  const cv::Point2d guess = have_motion ? *st->cur * interval_frames : cv::Point2d(0, 0);
  // MeasureRightMotion's box is the face's moved left by its disparity, which the depth check
  // keeps inside [min_disparity_px_, max_disparity_px_] (here 1 px more each way for rounding).
  // The footprint only moves with the box (its rows do not depend on x), so the footprints at
  // both ends span every one between, but for the rounding of their columns to the matching
  // scale (at most 2 px of level 5): 64 px more each side covers it.
  cv::Rect reach;
  for (const double d : {min_disparity_px_ - 1.0, max_disparity_px_ + 1.0}) {
    const cv::Rect2d b(box.x - d, box.y, box.width, box.height);
    cv::Rect r = MatchFootprint(b, cv::Point2d(0, 0), next).cur;
    r.y -= next_margin_px;
    r.height += 2 * next_margin_px;
    if (measured_now) r |= MatchFootprint(b, -guess, mo).prev;
    reach |= r;
  }
  reach.x -= 64;
  reach.width += 128;
  const cv::Rect src = rectifier_->SourceRect(Side::kRight, reach, 1);  // clipped to the image
  return src.area() > 0 ? cv::Range(src.y, src.br().y) : cv::Range();
}

bool FacePipeline::PlanAlignment(const Track& track, double tau, AlignPlan* a,
                                 double* dx_rect_px) const {
  const auto it = track_sync_.find(track.id);
  if (it == track_sync_.end() || !it->second.cur || it->second.pair_index + 1 != pair_index_) {
    return false;
  }
  // Rectified px the face moves down from the right frame's time to the left instant.
  const double down_px = tau * it->second.cur->y;
  if (!(std::abs(down_px) >= options_.sync.min_align_px)) return false;
  // The raw vertical shift that moves the rectified face by down_px (and sideways by a little:
  // the rectification rotates), from the map at the face.
  const cv::Rect2d& box = track.box;
  const cv::Point2d c(box.x + 0.5 * box.width, box.y + 0.5 * box.height);
  const cv::Point2d raw_c = rectifier_->RawFromRectified(Side::kRight, c);
  const cv::Point2d e = rectifier_->RectifiedFromRaw(Side::kRight, raw_c + cv::Point2d(0, 1)) -
                        rectifier_->RectifiedFromRaw(Side::kRight, raw_c);
  if (!(e.y > 0.5)) return false;
  const double delta = down_px / e.y;
  // Set before the checks below (which can still refuse the shift), as it always was: the
  // disparity gets it either way. Those refusals are for faces that cannot be measured anyway.
  *dx_rect_px = e.x * delta;
  a->dx_rect_px = *dx_rect_px;
  // The raw pixels the face's disparity region comes from (generously: the box and its whole
  // disparity search range, grown by 0.3 of its height and 16 px), each the linear
  // interpolation of the two pixels delta above it; the rest of the frame as it is.
  const cv::Size size = rectifier_->image_size();
  const double margin = 0.3 * box.height + 16;
  const cv::Rect image(0, 0, size.width, size.height);
  const cv::Rect region =
      cv::Rect(static_cast<int>(std::floor(box.x - max_disparity_px_ - margin)),
               static_cast<int>(std::floor(box.y - margin)),
               static_cast<int>(std::ceil(box.width + max_disparity_px_ + 2 * margin)),
               static_cast<int>(std::ceil(box.height + 2 * margin))) &
      image;
  if (region.area() <= 0) return false;
  const cv::Rect src = rectifier_->SourceRect(Side::kRight, region, 2);
  const int i = static_cast<int>(std::floor(-delta));
  const int r0 = std::max(src.y, -i), r1 = std::min(src.y + src.height, size.height - i - 1);
  if (r1 <= r0 || src.width <= 0) return false;
  // Only the raw pixels the disparity of this face reads are made (for speed: a copy of
  // the whole frame per face was most of the alignment's cost): the shifted ones where they
  // meet `src`, the frame's own elsewhere.
  FaceRegionPlan plan;
  FaceDisparity unused;
  if (!PlanFaceRegion(size, box, min_disparity_px_, max_disparity_px_, options_.disparity, &plan,
                      &unused)) {
    return false;  // measured as outside the image: nothing is read
  }
  a->read = rectifier_->SourceRect(
      Side::kRight, MeasuredRegion(plan, Side::kRight, options_.disparity) & image, 2);
  if (a->read.area() <= 0) return false;
  a->shifted = cv::Rect(src.x, r0, src.width, r1 - r0) & a->read;
  a->i = i;
  a->f = -delta - i;
  return true;
}

void FacePipeline::AlignRightView(const cv::Mat& raw_right, const AlignPlan& a) {
  // The rest of the reused buffer is stale (scrambled in tests, so that a read outside shows).
  right_aligned_.create(rectifier_->image_size(), raw_right.type());  // allocated once
  if (scramble_undecoded_) right_aligned_.setTo(cv::Scalar((pair_index_ % 2) ? 255 : 0));
  raw_right(a.read).copyTo(right_aligned_(a.read));
  if (a.shifted.area() > 0) {
    const cv::Range cols(a.shifted.x, a.shifted.x + a.shifted.width);
    const int s0 = a.shifted.y, s1 = a.shifted.y + a.shifted.height;
    cv::addWeighted(raw_right(cv::Range(s0 + a.i, s1 + a.i), cols), 1.0 - a.f,
                    raw_right(cv::Range(s0 + a.i + 1, s1 + a.i + 1), cols), a.f, 0.0,
                    right_aligned_(cv::Range(s0, s1), cols));
  }
}

void FacePipeline::Finish(FaceMeasurement* m, const Bridge& b, double tau, double skew_sigma_s,
                          double period_s, int64_t timestamp_ns, bool update_filter) {
  const StereoGeometry& g = rectifier_->geometry();
  const SyncOptions& so = options_.sync;
  const double v_px_s = b.velocity_px_pf.x / period_s;
  double sync_sigma = std::hypot(b.sigma_px, v_px_s * skew_sigma_s);
  // Beyond what the model bridges, the sigma grows with the distance in time.
  if (std::abs(tau) > so.max_bridge_frames) {
    sync_sigma =
        std::hypot(sync_sigma, (std::abs(tau) - so.max_bridge_frames) * b.velocity_px_pf.x);
  }
  m->sync_correction_px = -b.shift_px.x;
  m->sync_sigma_px = sync_sigma;
  m->right_velocity_px_s = v_px_s;
  m->compensated = b.have_motion;
  double d = m->raw_disparity_px + m->sync_correction_px;
  double z = g.DepthFromDisparity(d);
  if (!(z > 0)) {  // the correction cannot make a face leave the rig's front
    d = m->raw_disparity_px;
    z = g.DepthFromDisparity(d);
  }
  const double sigma_d = std::hypot(m->detail.sigma_px, sync_sigma);
  m->disparity_px = d;
  m->disparity_sigma_px = sigma_d;
  m->raw_depth_m = z;
  m->raw_sigma_m = g.DepthSigma(z, sigma_d);
  m->depth_m = z;
  m->sigma_m = m->raw_sigma_m;
  if (update_filter) {
    for (Track& t : tracker_->tracks()) {
      if (t.id != m->id) continue;
      const auto [zf, sf] = t.filter.Update(timestamp_ns, m->raw_depth_m, m->raw_sigma_m);
      m->depth_m = zf;
      m->sigma_m = sf;
    }
  }
  m->xyz_m = g.PointAt(m->detail.center_px.x, m->detail.center_px.y, m->depth_m);
  AddSystematicTerms(m);
}

void FacePipeline::AddSystematicTerms(FaceMeasurement* m) const {
  m->sigma_calib_m = rectifier_->geometry().CalibrationSigma(m->depth_m);
  m->sigma_m = std::hypot(m->sigma_m, m->sigma_calib_m);
  if (reference_) {
    const auto [dist, sigma] = reference_->Distance(m->xyz_m, m->sigma_m);
    m->reference_distance_m = dist;
    m->reference_sigma_m = sigma;
  }
}

void FacePipeline::CompletePending(Pending* p, bool have_next) {
  for (const PendingFace& pf : p->faces) {
    std::optional<cv::Point2d> next;
    auto it = track_sync_.find(pf.id);
    if (have_next && it != track_sync_.end() && it->second.pair_index == p->pair_index + 1) {
      next = it->second.cur;
    }
    const Bridge b =
        BridgeToLeftInstant(pf.tau, pf.prev, pf.cur, next, pf.shift_sigma_px, pf.prior_px_pf);
    FaceMeasurement& m = p->result.faces[pf.result_index];
    Finish(&m, b, pf.tau, p->skew_sigma_s, p->period_s, p->result.timestamp_ns, true);
    AddOffsetSample(m, b, pf.prev.has_value() || next.has_value(), pf.vertical, p->t_s, p->period_s,
                    p->offset_used_ms);
  }
  p->result.delayed = true;
  SortFaces(&p->result.faces);
}

void FacePipeline::AddOffsetSample(const FaceMeasurement& m, const Bridge& b, bool good_motion,
                                   const VerticalOffset& vertical, double t_s, double period_s,
                                   double offset_used_ms) {
  const SyncOptions& so = options_.sync;
  if (!so.estimate_time_offset || so.time_offset_ms || !m.compensated || !good_motion) return;
  // Both as the stamps' own skew would have corrected them (see TimeOffsetEstimator), weighted
  // by their noise and the bridge's own error (a face bridged half a frame at a change of
  // direction says little about the offset).
  const double used_s = offset_used_ms * 1e-3;
  const double z = m.disparity_px + m.right_velocity_px_s * used_s;
  offset_.Add(m.id, t_s, z, std::hypot(std::hypot(m.detail.sigma_px, b.sigma_px), 0.02),
              m.right_velocity_px_s);
  if (!vertical.ok || !(period_s > 0)) return;
  // The right view brought to the left instant, minus the left view: the vertical velocity
  // times (offset used - true offset), plus the rectification's own vertical error.
  const double vy_px_s = b.velocity_px_pf.y / period_s;
  const double r = vertical.dy_px + b.shift_px.y;
  offset_.AddVertical(m.id, t_s, r - vy_px_s * used_s,
                      std::hypot(std::hypot(vertical.sigma_px, b.sigma_px), 0.01), -vy_px_s);
}

cv::Rect FacePipeline::VerticalOffsetRegion(const cv::Rect2d& box) const {
  const FaceMatchFootprint fp = RefineFootprint(box, cv::Point2d(0, 0), RightMotionOptions(true));
  // The footprint of a guess within half a pixel sideways (the rounding of the disparity).
  cv::Rect r = fp.prev | fp.cur;
  r.x -= 1;
  r.width += 2;
  return r;
}

Status FacePipeline::MeasureVerticalOffset(const RectifiedPair& view, RightFrame* right,
                                           const EncodedImage* right_image, const cv::Rect2d& box,
                                           double disparity_px, VerticalOffset* out) {
  *out = VerticalOffset{};
  // The right region is the left one moved by the rounded disparity, so the match starts
  // within half a pixel of the face and reads only the face's neighbourhood of each view.
  const int dx = static_cast<int>(std::lround(disparity_px));
  const cv::Rect left_roi = VerticalOffsetRegion(box);
  const cv::Rect right_roi = left_roi - cv::Point(dx, 0);
  const cv::Size size = rectifier_->image_size();
  const cv::Rect inside = right_roi & cv::Rect(0, 0, size.width, size.height);
  if (inside.area() < right_roi.area() / 2) return OkStatus();  // mostly outside the image
  if (right_image) {
    const cv::Rect src = rectifier_->SourceRect(Side::kRight, inside, 1);
    rows_want_.assign(1, cv::Range(src.y, src.br().y));
    if (Status s =
            EnsureRightRows(right, right_image, &rows_want_, &right_decode_counts_.extra_current);
        !s) {
      return s;
    }
  }
  view.Region(Side::kLeft, left_roi, &vertical_left_);
  view.Region(Side::kRight, right_roi, &vertical_right_);
  const cv::Rect2d box_in(box.x - left_roi.x, box.y - left_roi.y, box.width, box.height);
  const FaceMotion fm =
      RefineFaceMotion(vertical_left_, vertical_right_, box_in, cv::Point2d(dx - disparity_px, 0),
                       RightMotionOptions(true), &motion_ws_);
  if (fm.status != FaceMotionStatus::kOk) return OkStatus();
  out->ok = true;
  out->dy_px = fm.shift_px.y;
  out->sigma_px = fm.shift_sigma_px;
  return OkStatus();
}

Error FacePipeline::DecodeFailure(uint64_t pair_id, const char* side, const Error& error) {
  return MakeError(ErrorCode::kCorrupt,
                   "pair " + std::to_string(pair_id) + ": " + side + " frame: " + error.message);
}

Status FacePipeline::DecodeDeferredInFull(const EncodedImage& image, cv::Mat* full) {
  const cv::Range all(0, image.height);
  return DecodeDeferredRows(image, std::span(&all, 1), full);
}

cv::Range FacePipeline::DisparityRows(const cv::Rect2d& box) const {
  // The rows MeasureFaceDisparity reads of the rectified right view for the face (its
  // FaceRegionPlan, FetchLevel's padding, the full-resolution refinement's rows), mapped to raw
  // rows through the rectification with its bilinear neighbour. The columns are not cropped:
  // the entropy decoding of a row, which cannot be skipped, is most of its cost.
  const cv::Size size = rectifier_->image_size();
  const RoiDisparityOptions& o = options_.disparity;
  FaceRegionPlan plan;
  FaceDisparity unused;
  if (!PlanFaceRegion(size, box, min_disparity_px_, max_disparity_px_, o, &plan, &unused)) {
    return cv::Range();  // measured as outside the image: nothing read
  }
  const cv::Rect read = MeasuredRegion(plan, Side::kRight, o);
  const int margin = 2;
  const cv::Rect src = rectifier_->SourceRect(
      Side::kRight, cv::Rect(0, read.y - margin, size.width, read.height + 2 * margin), 1);
  return src.area() > 0 ? cv::Range(src.y, src.br().y) : cv::Range();
}

void FacePipeline::PlanRightRows(const std::vector<size_t>& to_measure, double tau,
                                 double interval_frames, std::vector<cv::Range>* rows) {
  const bool sync = options_.sync.mode != SyncMode::kOff;
  // The motion is measured (MeasureRightMotion) only with a previous frame about a period back.
  const bool motion = sync && have_prev_right_ && interval_frames > 0.5 && interval_frames < 2.5;
  face_rows_.resize(to_measure.size());
  for (size_t k = 0; k < to_measure.size(); ++k) {
    const Track& track = tracker_->tracks()[to_measure[k]];
    FaceRows& fr = face_rows_[k];
    fr.align_dx_px = 0.0;
    fr.align.reset();
    AlignPlan a;
    if (sync && PlanAlignment(track, tau, &a, &fr.align_dx_px)) fr.align = a;
    if (!rows) continue;
    // An aligned face's disparity reads the shifted copy, made from these rows.
    fr.disparity = fr.align ? cv::Range() : DisparityRows(track.box);
    if (!fr.disparity.empty()) rows->push_back(fr.disparity);
    if (fr.align) {
      rows->emplace_back(a.read.y, a.read.br().y);
      if (a.shifted.area() > 0) {
        rows->emplace_back(a.shifted.y + a.i, a.shifted.br().y + a.i + 1);
      }
    }
    if (!sync) continue;
    // The motion's state as the loop over the faces will see it (a gap resets it).
    const auto it = track_sync_.find(track.id);
    const TrackSync* st =
        it != track_sync_.end() && it->second.pair_index + 1 == pair_index_ ? &it->second : nullptr;
    const cv::Range m = MotionRows(track.box, st, interval_frames, motion);
    if (!m.empty()) rows->push_back(m);
    if (motion && MeasuringVerticalOffset()) {
      const cv::Rect v = VerticalOffsetRegion(track.box);
      const cv::Rect src = rectifier_->SourceRect(
          Side::kRight, cv::Rect(0, v.y, rectifier_->image_size().width, v.height), 1);
      if (src.area() > 0) rows->emplace_back(src.y, src.br().y);
    }
  }
}

void FacePipeline::BeginRightFrame(RightFrame* frame) {
  const cv::Size size = rectifier_->image_size();
  frame->raw.create(size, CV_8UC1);  // allocated once
  frame->row_valid.assign(size.height, 0);
  frame->failed = false;
  if (scramble_undecoded_) frame->raw.setTo(cv::Scalar((pair_index_ % 2) ? 255 : 0));
}

Status FacePipeline::EnsureRightRows(RightFrame* frame, const EncodedImage* image,
                                     std::vector<cv::Range>* want, uint64_t* pass_count) {
  const int h = static_cast<int>(frame->row_valid.size());
  std::sort(want->begin(), want->end(),
            [](const cv::Range& a, const cv::Range& b) { return a.start < b.start; });
  rows_missing_.clear();
  int covered = 0;  // rows above this were looked at
  for (const cv::Range& r : *want) {
    for (int y = std::max(r.start, covered); y < std::min(r.end, h); ++y) {
      if (frame->row_valid[y]) continue;
      if (!rows_missing_.empty() && rows_missing_.back().end == y) {
        ++rows_missing_.back().end;
      } else {
        rows_missing_.emplace_back(y, y + 1);
      }
    }
    covered = std::max(covered, r.end);
  }
  if (rows_missing_.empty()) return OkStatus();
  if (!image || image->empty() || frame->failed) {
    frame->failed = true;
    return MakeError(ErrorCode::kCorrupt,
                     "rows " + std::to_string(rows_missing_[0].start) + ".. cannot be decoded");
  }
  // One pass for all of them: a JPEG's entropy data is read from the top every pass.
  ++*pass_count;
  const int64_t c0 = StageCpuNs();
  const Status s = DecodeDeferredRows(*image, rows_missing_, &frame->raw);
  right_decode_cpu_ns_ += StageCpuNs() - c0;
  if (!s) {
    frame->failed = true;
    return s;
  }
  for (const cv::Range& r : rows_missing_) {
    std::fill(frame->row_valid.begin() + r.start, frame->row_valid.begin() + r.end, 1);
  }
  return OkStatus();
}

std::vector<cv::Range> FacePipeline::right_rows_decoded() const {
  const std::vector<uint8_t>& valid = right_frames_[cur_right_].row_valid;
  std::vector<cv::Range> rows;
  for (int y = 0; y < static_cast<int>(valid.size()); ++y) {
    if (!valid[y]) continue;
    if (!rows.empty() && rows.back().end == y) {
      ++rows.back().end;
    } else {
      rows.emplace_back(y, y + 1);
    }
  }
  return rows;
}

void FacePipeline::KeepEncoded(RightFrame* frame, const EncodedImage* image) {
  EncodedImage& e = frame->encoded;
  if (!image) {
    e.kind = EncodedImage::Kind::kNone;
    e.packed.release();
    return;
  }
  e.kind = image->kind;
  e.width = image->width;
  e.height = image->height;
  e.stride = image->stride;
  // A JPEG's bytes (tens of kB) are copied into the reused vector; YUYV's packed rows are
  // shared (cv::Mat counts references; a deferred frame's rows are never written).
  e.bytes.assign(image->bytes.begin(), image->bytes.end());
  e.packed = image->packed;
}

void FacePipeline::set_scramble_unrectified_left(bool scramble) {
  for (LeftView& v : left_views_) v.rect.set_scramble(scramble);
}

std::vector<std::optional<cv::Rect2d>> FacePipeline::FollowFaces() {
  const std::vector<Track>& tracks = tracker_->tracks();
  std::vector<std::optional<cv::Rect2d>> out(tracks.size());
  const TrackerOptions& to = options_.tracker;
  if (to.follow_frames == 0 || !have_prev_left_) return out;
  PartialRectification& cur = left_views_[cur_left_].rect;
  PartialRectification& prev = left_views_[1 - cur_left_].rect;
  // A box needs about a pixel, not sync's hundredths: matched at a coarser scale, searched
  // closer to the predicted motion.
  FaceMotionOptions mo = options_.sync.motion;
  mo.max_inner_width_px = std::min(mo.max_inner_width_px, to.follow_inner_width_px);
  mo.max_shift_frac = std::min(mo.max_shift_frac, to.follow_max_shift_frac);
  for (size_t i = 0; i < tracks.size(); ++i) {
    const Track& t = tracks[i];
    if (t.missed != 0 || t.followed >= to.follow_frames) continue;
    const cv::Rect2d& box = t.box;
    // Refined from the track's velocity first: it reads (and needs rectified) far less than the
    // search, which is the fallback. The last pair's view was rectified where that pair read
    // it; the match may read more.
    const FaceMatchFootprint rf = RefineFootprint(box, t.velocity_px, mo);
    prev.Ensure(rf.prev);
    cur.Ensure(rf.cur);
    FaceMotion fm =
        RefineFaceMotion(prev.image(), cur.image(), box, t.velocity_px, mo, &motion_ws_);
    if (fm.status != FaceMotionStatus::kOk || fm.zncc < to.follow_min_zncc) {
      const FaceMatchFootprint fp = MatchFootprint(box, t.velocity_px, mo);
      prev.Ensure(fp.prev);
      cur.Ensure(fp.cur);
      fm = MatchFaceBetweenFrames(prev.image(), cur.image(), box, t.velocity_px, mo, &motion_ws_);
    }
    if (fm.status != FaceMotionStatus::kOk || fm.zncc < to.follow_min_zncc) continue;
    // The box through the matched similarity: x' = c + s (x - c) + t.
    const double s = fm.scale;
    const cv::Point2d& c = fm.center_px;
    out[i] = cv::Rect2d(c.x + s * (box.x - c.x) + fm.shift_px.x,
                        c.y + s * (box.y - c.y) + fm.shift_px.y, s * box.width, s * box.height);
  }
  return out;
}

Status FacePipeline::ProcessPair(const StereoFrame& pair, bool may_wait) {
  const int64_t t0 = MonotonicNowNs();
  const int64_t c0 = ThreadCpuNs();
  struct StageTiming {  // the thread's setting as it was, on every return
    bool old;
    ~StageTiming() { SetStageCpuTiming(old); }
  } stage_timing{SetStageCpuTiming(stage_cpu_times_)};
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
  // Deferred frames: the left one is read across the whole frame (the full search
  // and the motion search), so decoded in full; the right one only in the rows that are read
  // (below, once the boxes are known). A left frame that came decoded is copied: the next
  // pair's following reads it too.
  const int64_t cd0 = StageCpuNs();
  LeftView& left = left_views_[cur_left_];
  if (!pair.left.deferred.empty()) {
    if (Status s = DecodeDeferredInFull(pair.left.deferred, &left.raw); !s) {
      return DecodeFailure(pair.pair_id, "left", s.error());
    }
  } else {
    pair.left.gray.copyTo(left.raw);  // the buffer is reused
  }
  const bool right_deferred = !pair.right.deferred.empty();
  int64_t decode_cpu_ns = StageCpuNs() - cd0;
  right_decode_cpu_ns_ = 0;
  FrameResult out;
  out.frame = pair.pair_id;
  out.timestamp_ns = pair.timestamp_ns;
  // Set for good only once the pair cannot fail any more (a deferred right frame).
  const int64_t first_timestamp_ns = have_first_ ? first_timestamp_ns_ : pair.timestamp_ns;
  out.t_ns = pair.timestamp_ns - first_timestamp_ns;
  out.skew_ms = pair.skew_ms;
  out.sync_mode = options_.sync.mode;

  // Sync: the skew the measurement uses, from smoothed stamps and the time offset.
  const SyncOptions& so = options_.sync;
  const bool sync = so.mode != SyncMode::kOff;
  const double t_s = out.t_ns * 1e-9;
  double tau = 0.0, skew_sigma_s = 0.0, right_s = t_s, interval_frames = 1.0;
  double offset_used_ms = 0.0;
  // What a deferred right frame that fails where it is read restores (the pair as if it had
  // not come): the skew's state, from here on; the tracker's and the track sync states, below.
  const double period_before_s = period_s_;
  if (sync && right_deferred) skew_before_ = skew_;  // capacity reused: no allocation
  sync_before_.clear();
  if (sync) {
    if (pair_index_ > 0) {
      const double dt = (pair.timestamp_ns - prev_left_ns_) * 1e-9;
      // The left frame period, from the intervals in whole periods: a gap of dropped pairs is
      // several, and a first interval that is one must not set the period.
      const double periods = std::round(dt / period_s_);
      if (pair_index_ == 1 && dt > 0) {
        period_s_ = dt;
      } else if (dt < 0.75 * period_s_ && dt > 0.25 * period_s_) {
        period_s_ = dt;  // the first intervals were gaps
      } else if (periods >= 1 && periods <= 8 &&
                 std::abs(dt / periods - period_s_) < 0.2 * period_s_) {
        period_s_ = 0.95 * period_s_ + 0.05 * dt / periods;
      }
    }
    skew_.set_period_s(period_s_);
    right_cur_valid_.clear();  // nothing of this pair's right frame is rectified yet
    if (scramble_undecoded_) right_cur_buf_.setTo(cv::Scalar((pair_index_ % 2) ? 255 : 0));
    double stamp_sigma_ms = 0.0;
    const double skew_ms = skew_.Add(t_s, pair.skew_ms, &stamp_sigma_ms);
    // The offset in use (the stamps' 0 until the data prove one) and what the measurements'
    // sigma carries for it (the prior, or what the faces have shown so far).
    const TimeOffsetEstimate& est = offset_.estimate();
    offset_used_ms = est.used_ms;
    const double offset_sigma_ms = est.used_sigma_ms;
    out.sync_skew_ms = skew_ms - offset_used_ms;
    tau = -out.sync_skew_ms * 1e-3 / period_s_;
    skew_sigma_s = std::hypot(stamp_sigma_ms, offset_sigma_ms) * 1e-3;
    right_s = t_s + out.sync_skew_ms * 1e-3;
    if (have_prev_right_) interval_frames = (right_s - prev_right_s_) / period_s_;
  }
  // The right frame. A deferred one is decoded below, once the boxes say which rows are read.
  // With sync on the last pair's frame becomes the previous one (the two buffers change roles,
  // nothing is copied), and a frame that came decoded is copied (the next pair reads it as its
  // previous one). The previous frame's rows that were not decoded are scrambled anew in tests.
  if (sync) cur_right_ = 1 - cur_right_;
  RightFrame& right = right_frames_[cur_right_];
  if (right_deferred) {
    BeginRightFrame(&right);
  } else if (sync) {
    pair.right.gray.copyTo(right.raw);  // the buffer is reused
    right.row_valid.assign(size.height, 1);
    right.failed = false;
  }
  if (sync && scramble_undecoded_ && have_prev_right_) {
    RightFrame& prev = right_frames_[1 - cur_right_];
    for (int y = 0; y < size.height; ++y) {
      if (!prev.row_valid[y]) prev.raw.row(y).setTo(cv::Scalar((pair_index_ % 2) ? 255 : 0));
    }
  }
  const cv::Mat* right_raw = right_deferred || sync ? &right.raw : &pair.right.gray;
  const EncodedImage* right_image = right_deferred ? &pair.right.deferred : nullptr;

  // The left view is rectified where following, detection and the disparity read it: the same
  // pixels as a whole-frame rectification there, so the same output, for about a third of
  // the cost on a typical pair. (Detecting on the raw frame and mapping the boxes
  // through the rectification cost accuracy: Haar's boxes on the distorted frame differ; the
  // one-face 95th pct error grew from 0.19 % to 0.34 %.) The whole frame only when kept.
  left.rect.Reset(rectifier_.get(), Side::kLeft, &left.raw);
  if (keep_rectified_) left.rect.EnsureAll();
  PartialRectification& prev_left = left_views_[1 - cur_left_].rect;
  const int64_t prev_rect_cpu0 = have_prev_left_ ? prev_left.rectify_cpu_ns() : 0;
  const int64_t prev_rect_px0 = have_prev_left_ ? prev_left.pixels_rectified() : 0;
  const int64_t t1 = MonotonicNowNs();
  const int64_t c1 = StageCpuNs();

  // Still photographs (a complete search every pair): each pair is a scene of its own, with no
  // faces followed or filtered from the one before.
  if (options_.detect.search_every_frame) {
    *tracker_ = FaceTracker(options_.tracker, options_.filter);
  }
  const std::vector<cv::Rect2d> predicted = tracker_->Predict();
  // Faces seen in the last frame are followed by matching; Haar looks only where that failed
  // or a face is due for re-anchoring.
  const std::vector<std::optional<cv::Rect2d>> followed = FollowFaces();
  const int64_t c1f = StageCpuNs();
  std::vector<char>& search_near = search_near_;  // reused: no allocation per pair
  search_near.assign(predicted.size(), 1);
  for (size_t i = 0; i < followed.size() && i < search_near.size(); ++i) {
    search_near[i] = followed[i] ? 0 : 1;
  }
  LeftDetectionImage detect_img(rectifier_.get(), &left.rect, &quarter_scratch_);
  DetectionResult det = detector_->Detect(detect_img, predicted, &search_near);
  for (size_t i = 0; i < followed.size() && i < det.tracked.size(); ++i) {
    if (followed[i]) det.tracked[i] = followed[i];
  }
  const int64_t t2 = MonotonicNowNs();
  const int64_t c2 = StageCpuNs();

  if (right_deferred) *tracker_before_ = *tracker_;  // capacity reused: no allocation
  const std::vector<size_t> to_measure = tracker_->Update(det.tracked, det.found);
  for (size_t idx : to_measure) out.faces_detected += tracker_->tracks()[idx].missed == 0;
  for (size_t i = 0; i < followed.size() && i < tracker_->tracks().size(); ++i) {
    Track& t = tracker_->tracks()[i];
    t.followed = followed[i] ? t.followed + 1 : 0;
  }
  // A deferred right frame that fails where it is read: the pair is skipped, the state as if it
  // had not come. (Only a deferred frame can fail: a decoded one has every row; what this
  // restores is saved for deferred frames only.)
  auto right_failed = [&](const Status& s) -> Error {
    std::swap(tracker_, tracker_before_);
    if (sync) {
      skew_ = skew_before_;
      period_s_ = period_before_s;
      for (const auto& [id, before] : sync_before_) {
        if (before) {
          track_sync_[id] = *before;
        } else {
          track_sync_.erase(id);
        }
      }
      cur_right_ = 1 - cur_right_;  // the last pair's frame is again the newest
    }
    return DecodeFailure(pair.pair_id, "right", s.error());
  };
  // The right frame's rows that the faces read, decoded in one pass: the disparity's, and with
  // sync on the alignment's and the motion's (planned generously: its box depends on the
  // disparity). A stage that finds rows missing all the same decodes them then.
  const int64_t cp = StageCpuNs();
  rows_want_.clear();
  PlanRightRows(to_measure, tau, interval_frames, right_deferred ? &rows_want_ : nullptr);
  // The plan is mostly the alignment's with sync on, the decode's without.
  const int64_t plan_cpu_ns = StageCpuNs() - cp;
  if (right_deferred) {
    if (Status s = EnsureRightRows(&right, right_image, &rows_want_, &right_decode_counts_.planned);
        !s) {
      return right_failed(s);
    }
  }
  std::vector<char>& measured = measured_;  // reused: no allocation per pair
  std::vector<double>& raw_depth = raw_depth_;
  measured.assign(tracker_->tracks().size(), 0);
  raw_depth.assign(tracker_->tracks().size(), 0.0);
  const RectifiedPair view(rectifier_.get(), &left.rect, *right_raw);
  const StereoGeometry& g = rectifier_->geometry();
  struct Current {
    size_t index;
    Bridge bridge;
    bool good_motion;
    VerticalOffset vertical;
  };
  std::vector<Current> current;
  Pending next_pending;
  int64_t disparity_ns = 0, disparity_cpu_ns = 0, sync_cpu_ns = sync ? plan_cpu_ns : 0;
  if (!sync) decode_cpu_ns += plan_cpu_ns;
  for (size_t k = 0; k < to_measure.size(); ++k) {
    const size_t idx = to_measure[k];
    Track& track = tracker_->tracks()[idx];
    const FaceRows& rows = face_rows_[k];
    const int64_t ta = MonotonicNowNs(), ca = StageCpuNs();
    // Sync: the disparity model is horizontal, so a face that moves vertically between the two
    // exposures leaves a residual (counted as noise: a sigma several times too large at 16 ms);
    // the right frame is first brought to the face's height at the left instant (planned in
    // PlanRightRows). The rows read were decoded there; checked here all the same.
    const double align_dx_px = rows.align_dx_px;
    std::optional<RectifiedPair> aligned;
    const int64_t align_c0 = StageCpuNs();
    if (rows.align) {
      const AlignPlan& a = *rows.align;
      rows_want_.assign({cv::Range(a.read.y, a.read.br().y),
                         cv::Range(a.shifted.y + a.i, a.shifted.br().y + a.i + 1)});
      if (a.shifted.area() <= 0) rows_want_.pop_back();
      if (Status s = EnsureRightRows(&right, right_image, &rows_want_,
                                     &right_decode_counts_.extra_current);
          !s) {
        return right_failed(s);
      }
      AlignRightView(*right_raw, a);
      aligned.emplace(rectifier_.get(), &left.rect, right_aligned_);
    } else if (right_deferred && !rows.disparity.empty()) {
      rows_want_.assign(1, rows.disparity);
      if (Status s = EnsureRightRows(&right, right_image, &rows_want_,
                                     &right_decode_counts_.extra_current);
          !s) {
        return right_failed(s);
      }
    }
    const int64_t align_cpu_ns = StageCpuNs() - align_c0;  // sync's, not the disparity's
    FaceDisparity fd = MeasureFaceDisparity(aligned ? *aligned : view, track.box, min_disparity_px_,
                                            max_disparity_px_, options_.disparity, &disparity_ws_);
    fd.disparity_px += align_dx_px;  // the shift moved the right view sideways by this too
    disparity_ns += MonotonicNowNs() - ta;
    disparity_cpu_ns += StageCpuNs() - ca - align_cpu_ns;
    sync_cpu_ns += align_cpu_ns;
    if (fd.status != DisparityStatus::kOk) continue;
    const double z = g.DepthFromDisparity(fd.disparity_px);
    if (!(z > 0) || z < options_.depth.min_m || z > options_.depth.max_m) continue;
    measured[idx] = 1;
    raw_depth[idx] = z;
    FaceMeasurement m;
    m.id = track.id;
    m.box = track.box;
    m.detected = track.missed == 0;
    m.disparity_px = fd.disparity_px;
    m.disparity_sigma_px = fd.sigma_px;
    m.raw_disparity_px = fd.disparity_px;
    m.raw_depth_m = z;
    m.raw_sigma_m = g.DepthSigma(z, fd.sigma_px);
    m.confidence = fd.confidence * std::pow(options_.coast_confidence, track.missed);
    m.detail = fd;
    if (!sync) {
      const auto [zf, sf] = track.filter.Update(pair.timestamp_ns, m.raw_depth_m, m.raw_sigma_m);
      m.depth_m = zf;
      m.sigma_m = sf;
      m.xyz_m = g.PointAt(fd.center_px.x, fd.center_px.y, m.depth_m);
      AddSystematicTerms(&m);
      out.faces.push_back(m);
      continue;
    }
    const int64_t cs = StageCpuNs();
    if (right_deferred) {  // restored if a later read of the right frame fails
      const auto before = track_sync_.find(track.id);
      sync_before_.emplace_back(track.id, before != track_sync_.end()
                                              ? std::optional<TrackSync>(before->second)
                                              : std::nullopt);
    }
    TrackSync& st = track_sync_[track.id];
    if (st.pair_index + 1 != pair_index_) {  // a gap: the old motion no longer applies
      st.prev.reset();
      st.cur.reset();
    }
    cv::Point2d shift;
    double shift_sigma = 0.0;
    const cv::Rect2d box_r(track.box.x - fd.disparity_px, track.box.y, track.box.width,
                           track.box.height);
    bool moved = false;
    if (have_prev_right_ && interval_frames > 0.5 && interval_frames < 2.5) {
      if (Status s = MeasureRightMotion(&right, right_image, box_r, st, interval_frames, &shift,
                                        &shift_sigma, &moved);
          !s) {
        return right_failed(s);
      }
    }
    VerticalOffset vertical;
    if (moved && MeasuringVerticalOffset()) {
      if (Status s = MeasureVerticalOffset(view, &right, right_image, track.box, fd.disparity_px,
                                           &vertical);
          !s) {
        return right_failed(s);
      }
    }
    if (moved) {
      st.prev = st.cur;
      st.cur = shift / interval_frames;
      st.shift_sigma_px = shift_sigma / interval_frames;
    } else {
      st.prev.reset();
      st.cur.reset();
    }
    st.pair_index = pair_index_;
    const double prior_px_pf = g.focal_px * so.prior_speed_mps / z * period_s_;
    if (may_wait && tau > 0 && st.cur) {
      PendingFace pf;
      pf.result_index = out.faces.size();
      pf.id = track.id;
      pf.tau = tau;
      pf.prev = st.prev;
      pf.cur = st.cur;
      pf.shift_sigma_px = st.shift_sigma_px;
      pf.prior_px_pf = prior_px_pf;
      pf.vertical = vertical;
      next_pending.faces.push_back(pf);
    } else {
      current.push_back(
          {out.faces.size(),
           BridgeToLeftInstant(tau, st.prev, st.cur, std::nullopt, st.shift_sigma_px, prior_px_pf),
           st.prev.has_value(), vertical});
    }
    out.faces.push_back(m);
    sync_cpu_ns += StageCpuNs() - cs;
  }
  // Nothing below can fail: the pair is accepted.
  have_first_ = true;
  first_timestamp_ns_ = first_timestamp_ns;
  decode_cpu_ns += right_decode_cpu_ns_;
  for (size_t i = 0; i < measured.size(); ++i) {
    tracker_->MarkMeasured(i, measured[i], measured[i] ? raw_depth[i] : 0.0);
  }
  tracker_->Prune();
  if (sync) {
    const int64_t cs = StageCpuNs();
    // The pair that waited for this right frame is complete now; then this pair's faces.
    if (pending_) {
      Pending p = std::move(*pending_);
      pending_.reset();
      CompletePending(&p, true);
      ready_.push_back(std::move(p.result));
    }
    for (const Current& c : current) {
      FaceMeasurement& m = out.faces[c.index];
      Finish(&m, c.bridge, tau, skew_sigma_s, period_s_, pair.timestamp_ns, true);
      AddOffsetSample(m, c.bridge, c.good_motion, c.vertical, t_s, period_s_, offset_used_ms);
    }
    out.time_offset = offset_.Update();
    // State for the next pair: this right frame is its previous one (it stays in its buffer).
    KeepEncoded(&right, right_image);
    have_prev_right_ = true;
    // This pair's rectified right regions are the next pair's previous ones.
    std::swap(right_cur_buf_, right_prev_buf_);
    right_prev_valid_.swap(right_cur_valid_);
    right_cur_valid_.clear();
    prev_right_s_ = right_s;
    for (auto it = track_sync_.begin(); it != track_sync_.end();) {
      const bool alive = std::any_of(tracker_->tracks().begin(), tracker_->tracks().end(),
                                     [&](const Track& t) { return t.id == it->first; });
      it = alive ? std::next(it) : track_sync_.erase(it);
    }
    sync_cpu_ns += StageCpuNs() - cs;
  }
  prev_left_ns_ = pair.timestamp_ns;
  ++pair_index_;
  if (keep_rectified_) out.rectified_left = left.rect.image().clone();
  int64_t left_rect_cpu_ns = left.rect.rectify_cpu_ns();
  int64_t left_rect_px = left.rect.pixels_rectified();
  if (have_prev_left_) {  // what following rectified of the last pair's frame
    left_rect_cpu_ns += prev_left.rectify_cpu_ns() - prev_rect_cpu0;
    left_rect_px += prev_left.pixels_rectified() - prev_rect_px0;
  }
  // This pair's left view is the next one's previous.
  cur_left_ = 1 - cur_left_;
  have_prev_left_ = true;
  const int64_t t3 = MonotonicNowNs();
  out.times.rectify_ns = t1 - t0;
  out.times.detect_ns = t2 - t1;
  out.times.disparity_ns = disparity_ns;
  out.times.total_ns = t3 - t0;
  out.times.rectify_cpu_ns = left_rect_cpu_ns + detect_img.quarter_cpu_ns();
  out.times.rectify_quarter_cpu_ns = detect_img.quarter_cpu_ns();
  out.times.left_rectified_frac = static_cast<double>(left_rect_px) / size.area();
  out.times.detect_cpu_ns = c2 - c1;
  out.times.disparity_cpu_ns = disparity_cpu_ns;
  out.times.sync_cpu_ns = sync_cpu_ns;
  out.times.decode_cpu_ns = decode_cpu_ns;
  out.times.total_cpu_ns = ThreadCpuNs() - c0;
  out.times.follow_cpu_ns = c1f - c1;
  out.times.detect_track_cpu_ns = det.track_cpu_ns;
  out.times.detect_search_cpu_ns = det.search_cpu_ns;
  out.times.detect_motion_cpu_ns = det.motion_cpu_ns;
  out.times.other_ns =
      out.times.total_ns - out.times.rectify_ns - out.times.detect_ns - disparity_ns;
  if (!next_pending.faces.empty()) {
    next_pending.pair_index = pair_index_ - 1;
    next_pending.skew_sigma_s = skew_sigma_s;
    next_pending.period_s = period_s_;
    next_pending.t_s = t_s;
    next_pending.offset_used_ms = offset_used_ms;
    next_pending.result = std::move(out);
    pending_ = std::move(next_pending);
    return OkStatus();
  }
  SortFaces(&out.faces);
  ready_.push_back(std::move(out));
  return OkStatus();
}

}  // namespace stereodist
