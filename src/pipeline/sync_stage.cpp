#include "stereodist/pipeline/sync_stage.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "stereodist/base/files.h"

namespace stereodist {

SyncStage::SyncStage(const SyncOptions& options, const Rectifier* rectifier,
                     const RoiDisparityOptions& disparity, double min_disparity_px,
                     double max_disparity_px)
    : options_(options),
      rectifier_(rectifier),
      disparity_options_(disparity),
      min_disparity_px_(min_disparity_px),
      max_disparity_px_(max_disparity_px),
      skew_(static_cast<int>(options.skew_window)),
      offset_(options),
      skew_next_(skew_) {
  if (options.mode != SyncMode::kOff) {  // only sync matches the right view's motion
    right_cur_buf_ = cv::Mat::zeros(rectifier->image_size(), CV_8UC1);
    right_prev_buf_ = cv::Mat::zeros(rectifier->image_size(), CV_8UC1);
    vertical_left_ = cv::Mat::zeros(rectifier->image_size(), CV_8UC1);
  }
}

void SyncStage::Begin(const StereoFrame& pair, int64_t t_ns, uint64_t pair_index,
                      bool have_previous, FrameResult* out) {
  pair_index_ = pair_index;
  have_previous_ = have_previous;
  track_sync_next_.clear();
  current_.clear();
  next_pending_.faces.clear();
  cpu_ns_ = 0;
  t_s_ = t_ns * 1e-9;
  double period_s = period_s_;
  if (pair_index > 0) {
    const double dt = (pair.timestamp_ns - prev_left_ns_) * 1e-9;
    // The left frame period, from the intervals in whole periods: a gap of dropped pairs is
    // several, and a first interval that is one must not set the period.
    const double periods = std::round(dt / period_s);
    if (pair_index == 1 && dt > 0) {
      period_s = dt;
    } else if (dt < 0.75 * period_s && dt > 0.25 * period_s) {
      period_s = dt;  // the first intervals were gaps
    } else if (periods >= 1 && periods <= 8 && std::abs(dt / periods - period_s) < 0.2 * period_s) {
      period_s = 0.95 * period_s + 0.05 * dt / periods;
    }
  }
  period_next_s_ = period_s;
  skew_next_ = skew_;  // capacity reused: no allocation
  skew_next_.set_period_s(period_s);
  right_cur_valid_.clear();  // nothing of this pair's right frame is rectified yet
  if (scramble_) {
    right_cur_buf_.setTo(cv::Scalar((pair_index % 2) ? 255 : 0));
    vertical_left_.setTo(cv::Scalar((pair_index % 2) ? 0 : 255));
  }
  double stamp_sigma_ms = 0.0;
  const double skew_ms = skew_next_.Add(t_s_, pair.skew_ms, &stamp_sigma_ms);
  // The offset in use (the stamps' 0 until the data prove one) and what the measurements'
  // sigma carries for it (the prior, or what the faces have shown so far).
  const TimeOffsetEstimate& est = offset_.estimate();
  offset_used_ms_ = est.used_ms;
  const double offset_sigma_ms = est.used_sigma_ms;
  out->sync_skew_ms = skew_ms - offset_used_ms_;
  tau_ = -out->sync_skew_ms * 1e-3 / period_s;
  skew_sigma_s_ = std::hypot(stamp_sigma_ms, offset_sigma_ms) * 1e-3;
  right_s_ = t_s_ + out->sync_skew_ms * 1e-3;
  interval_frames_ = have_previous ? (right_s_ - prev_right_s_) / period_s : 1.0;
}

const SyncStage::TrackSync* SyncStage::LastSync(int id) const {
  const auto it = track_sync_.find(id);
  return it != track_sync_.end() && it->second.pair_index + 1 == pair_index_ ? &it->second
                                                                             : nullptr;
}

void SyncStage::AppendRows(const Track& track, std::vector<cv::Range>* rows) const {
  const bool motion = CanMeasureMotion();
  const cv::Range m = MotionRows(track.box, LastSync(track.id), motion);
  if (!m.empty()) rows->push_back(m);
  if (motion && MeasuringVerticalOffset()) {
    const cv::Rect v = PlanVertical(track.box, 0.0).right_px;  // its rows: any disparity's
    const cv::Rect src = rectifier_->SourceRect(
        Side::kRight, cv::Rect(0, v.y, rectifier_->image_size().width, v.height), 1);
    if (src.area() > 0) rows->emplace_back(src.y, src.br().y);
  }
}

Status SyncStage::MeasureFace(LazyFrameHistory* right, const RectifiedPair& view,
                              const Track& track, const FaceMeasurement& m, size_t result_index,
                              bool may_wait) {
  const int64_t c0 = StageCpuNs();
  const auto it = track_sync_.find(track.id);
  TrackSync st = it != track_sync_.end() ? it->second : TrackSync{};
  if (st.pair_index + 1 != pair_index_) {  // a gap: the old motion no longer applies
    st.prev.reset();
    st.cur.reset();
  }
  cv::Point2d shift;
  double shift_sigma = 0.0;
  const double disparity_px = m.raw_disparity_px;
  const cv::Rect2d box_r(track.box.x - disparity_px, track.box.y, track.box.width,
                         track.box.height);
  bool moved = false;
  right_reduced_.Clear();
  const bool measure_vertical = CanMeasureMotion() && MeasuringVerticalOffset();
  const VerticalPlan plan =
      measure_vertical ? PlanVertical(track.box, disparity_px) : VerticalPlan{};
  if (CanMeasureMotion()) {
    if (Status s = MeasureRightMotion(right, box_r, st, measure_vertical ? &plan : nullptr, &shift,
                                      &shift_sigma, &moved);
        !s) {
      return s;
    }
  }
  VerticalOffset vertical;
  if (moved && measure_vertical) {
    if (Status s = MeasureVerticalOffset(view, right, plan, &vertical); !s) return s;
  }
  if (moved) {
    st.prev = st.cur;
    st.cur = shift / interval_frames_;
    st.shift_sigma_px = shift_sigma / interval_frames_;
  } else {
    st.prev.reset();
    st.cur.reset();
  }
  st.pair_index = pair_index_;
  const double prior_px_pf =
      rectifier_->geometry().focal_px * options_.prior_speed_mps / m.raw_depth_m * period_next_s_;
  if (may_wait && tau_ > 0 && st.cur) {
    PendingFace pf;
    pf.result_index = result_index;
    pf.id = track.id;
    pf.tau = tau_;
    pf.prev = st.prev;
    pf.cur = st.cur;
    pf.shift_sigma_px = st.shift_sigma_px;
    pf.prior_px_pf = prior_px_pf;
    pf.vertical = vertical;
    next_pending_.faces.push_back(pf);
  } else {
    current_.push_back(
        {result_index,
         BridgeToLeftInstant(tau_, st.prev, st.cur, std::nullopt, st.shift_sigma_px, prior_px_pf),
         st.prev.has_value(), vertical});
  }
  track_sync_next_.emplace_back(track.id, st);
  cpu_ns_ += StageCpuNs() - c0;
  return OkStatus();
}

void SyncStage::Commit(int64_t timestamp_ns, FaceTracker* tracker, const FaceMeasurer& measurer,
                       FrameResult* out, std::vector<FrameResult>* ready) {
  const int64_t c0 = StageCpuNs();
  std::swap(skew_, skew_next_);
  period_s_ = period_next_s_;
  for (const auto& [id, st] : track_sync_next_) track_sync_[id] = st;
  prev_left_ns_ = timestamp_ns;
  prev_right_s_ = right_s_;
  // The pair that waited for this right frame is complete now; then this pair's faces.
  if (pending_) {
    Pending p = std::move(*pending_);
    pending_.reset();
    CompletePending(&p, true, tracker, measurer);
    ready->push_back(std::move(p.result));
  }
  for (const Current& c : current_) {
    FaceMeasurement& m = out->faces[c.index];
    Finish(&m, c.bridge, tau_, skew_sigma_s_, period_s_, timestamp_ns, tracker, measurer);
    AddOffsetSample(m, c.bridge, c.good_motion, c.vertical, t_s_, period_s_, offset_used_ms_,
                    -tau_ * period_s_ * 1e3);
  }
  out->time_offset = offset_.Update();
  // This pair's rectified right regions are the next pair's previous ones.
  std::swap(right_cur_buf_, right_prev_buf_);
  right_prev_valid_.swap(right_cur_valid_);
  right_cur_valid_.clear();
  for (auto it = track_sync_.begin(); it != track_sync_.end();) {
    const bool alive = std::any_of(tracker->tracks().begin(), tracker->tracks().end(),
                                   [&](const Track& t) { return t.id == it->first; });
    it = alive ? std::next(it) : track_sync_.erase(it);
  }
  cpu_ns_ += StageCpuNs() - c0;
}

bool SyncStage::Wait(FrameResult* out) {
  if (next_pending_.faces.empty()) return false;
  next_pending_.pair_index = pair_index_;
  next_pending_.skew_sigma_s = skew_sigma_s_;
  next_pending_.period_s = period_s_;
  next_pending_.t_s = t_s_;
  next_pending_.offset_used_ms = offset_used_ms_;
  next_pending_.result = std::move(*out);
  pending_ = std::move(next_pending_);
  return true;
}

std::optional<FrameResult> SyncStage::Flush(FaceTracker* tracker, const FaceMeasurer& measurer) {
  if (!pending_) return std::nullopt;
  Pending p = std::move(*pending_);
  pending_.reset();
  CompletePending(&p, false, tracker, measurer);
  return std::move(p.result);
}

Status SyncStage::FillRightView(LazyFrame* frame, uint64_t* passes, const cv::Rect& roi,
                                cv::Mat* buf, std::vector<cv::Rect>* valid) {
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
  if (Status s = frame->Need(&rows_fill_, passes); !s) return s;
  for (const cv::Rect& t : todo) {
    if (t.area() <= 0) continue;
    cv::Mat dst = (*buf)(t);  // RectifyRoi writes into it (same size and type: no reallocation)
    rectifier_->RectifyRoi(Side::kRight, frame->raw(), t, &dst);
    valid->push_back(t);
  }
  return OkStatus();
}

FaceMotionOptions SyncStage::RightMotionOptions(bool known) const {
  const SyncOptions& so = options_;
  // Matched at the sync's own (coarser) scale; with a motion known the face is searched closer
  // to where it predicts.
  FaceMotionOptions mo = so.motion;
  mo.max_inner_width_px = std::min(mo.max_inner_width_px, so.motion_inner_width_px);
  if (known) mo.max_shift_frac = std::min(mo.max_shift_frac, so.known_motion_shift_frac);
  return mo;
}

Status SyncStage::MeasureRightMotion(LazyFrameHistory* right, const cv::Rect2d& box_r,
                                     const TrackSync& st, const VerticalPlan* vertical,
                                     cv::Point2d* shift, double* sigma_px, bool* measured) {
  const double interval_frames = interval_frames_;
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
  LazyFrame* cur = &right->current();
  LazyFrame& prev = right->previous();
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
    if (Status s = FillRightView(cur, &right->passes().extra_current, cur_roi, &right_cur_buf_,
                                 &right_cur_valid_);
        !s) {
      return s;
    }
    unmeasured = !FillRightView(&prev, &right->passes().extra_previous, prev_roi, &right_prev_buf_,
                                &right_prev_valid_);
    return OkStatus();
  };
  FaceMotion fm;
  if (st.cur) {
    const FaceMatchFootprint fp = RefineFootprint(box_r, -guess, mo);
    if (Status s = fill(fp); !s) return s;
    if (unmeasured) return OkStatus();
    // The vertical match reads this frame around the face too, at the same level unless its
    // options differ (and on the same grid unless its view starts at another column): reduced
    // once for both. (Callgrind, demo, per face pair: the vertical match 0.06 M instructions
    // less, this match 0.02 M more.)
    const ReducedRegion* reduced = nullptr;
    if (vertical != nullptr && vertical->usable && vertical->right_x0 == 0 &&
        vertical->level == mo.Level(box_r.width, 5)) {
      if (Status s = FillRightView(cur, &right->passes().extra_current, vertical->right_roi,
                                   &right_cur_buf_, &right_cur_valid_);
          !s) {
        return s;
      }
      right_reduced_.Reduce(right_cur_buf_, vertical->level, fp.prev | vertical->right_px);
      reduced = &right_reduced_;
    }
    fm = RefineFaceMotion(right_cur_buf_, right_prev_buf_, box_r, -guess, mo, &motion_ws_, reduced);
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

cv::Range SyncStage::MotionRows(const cv::Rect2d& box, const TrackSync* st,
                                bool measured_now) const {
  const double interval_frames = interval_frames_;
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

bool SyncStage::PlanAlignment(const Track& track, AlignPlan* a, double* dx_rect_px) const {
  const double tau = tau_;
  const auto it = track_sync_.find(track.id);
  if (it == track_sync_.end() || !it->second.cur || it->second.pair_index + 1 != pair_index_) {
    return false;
  }
  // Rectified px the face moves down from the right frame's time to the left instant.
  const double down_px = tau * it->second.cur->y;
  if (!(std::abs(down_px) >= options_.min_align_px)) return false;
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
  if (!PlanFaceRegion(size, box, min_disparity_px_, max_disparity_px_, disparity_options_, &plan,
                      &unused)) {
    return false;  // measured as outside the image: nothing is read
  }
  a->read = rectifier_->SourceRect(
      Side::kRight, MeasuredRegion(plan, Side::kRight, disparity_options_) & image, 2);
  if (a->read.area() <= 0) return false;
  a->shifted = cv::Rect(src.x, r0, src.width, r1 - r0) & a->read;
  a->i = i;
  a->f = -delta - i;
  return true;
}

Status SyncStage::AlignRightView(LazyFrame* right, const AlignPlan& a, uint64_t* passes) {
  rows_want_.assign({cv::Range(a.read.y, a.read.br().y),
                     cv::Range(a.shifted.y + a.i, a.shifted.br().y + a.i + 1)});
  if (a.shifted.area() <= 0) rows_want_.pop_back();
  if (Status s = right->Need(&rows_want_, passes); !s) return s;
  const cv::Mat& raw_right = right->raw();
  // The rest of the reused buffer is stale (scrambled in tests, so that a read outside shows).
  right_aligned_.create(rectifier_->image_size(), raw_right.type());  // allocated once
  if (scramble_) right_aligned_.setTo(cv::Scalar((pair_index_ % 2) ? 255 : 0));
  raw_right(a.read).copyTo(right_aligned_(a.read));
  if (a.shifted.area() > 0) {
    const cv::Range cols(a.shifted.x, a.shifted.x + a.shifted.width);
    const int s0 = a.shifted.y, s1 = a.shifted.y + a.shifted.height;
    cv::addWeighted(raw_right(cv::Range(s0 + a.i, s1 + a.i), cols), 1.0 - a.f,
                    raw_right(cv::Range(s0 + a.i + 1, s1 + a.i + 1), cols), a.f, 0.0,
                    right_aligned_(cv::Range(s0, s1), cols));
  }
  return OkStatus();
}

void SyncStage::ApplyBridge(FaceMeasurement* m, const Bridge& b, double tau, double skew_sigma_s,
                            double period_s) const {
  const StereoGeometry& g = rectifier_->geometry();
  const SyncOptions& so = options_;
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
}

void SyncStage::Finish(FaceMeasurement* m, const Bridge& b, double tau, double skew_sigma_s,
                       double period_s, int64_t timestamp_ns, FaceTracker* tracker,
                       const FaceMeasurer& measurer) const {
  ApplyBridge(m, b, tau, skew_sigma_s, period_s);
  DepthFilter* filter = nullptr;  // none once the track has ended
  for (Track& t : tracker->tracks()) {
    if (t.id == m->id) filter = &t.filter;
  }
  measurer.Conclude(m, filter, timestamp_ns);
}

void SyncStage::CompletePending(Pending* p, bool have_next, FaceTracker* tracker,
                                const FaceMeasurer& measurer) {
  for (const PendingFace& pf : p->faces) {
    std::optional<cv::Point2d> next;
    auto it = track_sync_.find(pf.id);
    if (have_next && it != track_sync_.end() && it->second.pair_index == p->pair_index + 1) {
      next = it->second.cur;
    }
    const Bridge b =
        BridgeToLeftInstant(pf.tau, pf.prev, pf.cur, next, pf.shift_sigma_px, pf.prior_px_pf);
    FaceMeasurement& m = p->result.faces[pf.result_index];
    Finish(&m, b, pf.tau, p->skew_sigma_s, p->period_s, p->result.timestamp_ns, tracker, measurer);
    AddOffsetSample(m, b, pf.prev.has_value() || next.has_value(), pf.vertical, p->t_s, p->period_s,
                    p->offset_used_ms, -pf.tau * p->period_s * 1e3);
  }
  p->result.delayed = true;
  SortFaces(&p->result.faces);
}

void SyncStage::AddOffsetSample(const FaceMeasurement& m, const Bridge& b, bool good_motion,
                                const VerticalOffset& vertical, double t_s, double period_s,
                                double offset_used_ms, double skew_ms) {
  const SyncOptions& so = options_;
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
                      std::hypot(std::hypot(vertical.sigma_px, b.sigma_px), 0.01), -vy_px_s,
                      skew_ms);
}

FaceMotionOptions SyncStage::VerticalOptions() const {
  // The right-view motion's scale: one coarser doubled the vertical samples' error against the
  // rendered truth (the systematic error of their slope over the 24 capture scenarios, 0.39 ->
  // 0.93 ms). That error is mostly systematic (its random part is a fifth of it), so the fit is
  // made cheaper where that does not show: it starts within half a pixel, a step of 3e-3 level
  // px is far below the shift's sigma (0.01 - 0.05 px), and every other pixel of the patch
  // still carries the face's rows (0.39 ms all the same). Callgrind, demo, per face pair: 1.33 M
  // instructions -> 0.66 M; 0.39 M with the right view's reduction shared with the motion match
  // and the smoothing and gradients made without OpenCV's per-call set-up.
  FaceMotionOptions mo = RightMotionOptions(true);
  mo.min_step_px = 3e-3;
  mo.pixel_stride = 2;
  // Smoothed more than the motion match: bilinear sampling smooths the target by an amount that
  // follows the shift's fraction of a pixel, which pulled the vertical shift toward half a level
  // pixel (1.02-1.10 x the truth on the rendered scenarios with true stamps at 0.6 px,
  // 1.01-1.03 x at 1.0). Over the 24 capture scenarios: seed 17's median 0.35 -> 0.20 %, no pair
  // with an offset 1 ms off after settling on seeds 17, 19 and 22.
  mo.presmooth_sigma_px = 1.0;
  return mo;
}

SyncStage::VerticalPlan SyncStage::PlanVertical(const cv::Rect2d& box, double disparity_px) const {
  // One view is seen moved sideways by the rounded disparity, so that the matching scale's
  // pixels fall on the same places of the face in both: matched a fraction of a pixel apart,
  // the 24 capture scenarios had more pairs off after settling in two of them and a wrong
  // proof in a third.
  const cv::Size size = rectifier_->image_size();
  VerticalPlan p;
  const int dx = static_cast<int>(std::lround(disparity_px));
  p.left_x0 = std::max(dx, 0);
  p.right_x0 = std::max(-dx, 0);
  p.box_in = cv::Rect2d(box.x - p.left_x0, box.y, box.width, box.height);
  p.guess = cv::Point2d(dx - disparity_px, 0);
  const FaceMotionOptions vo = VerticalOptions();
  p.level = vo.Level(box.width, 5);
  const FaceMatchFootprint fp = RefineFootprint(p.box_in, p.guess, vo);
  const int left_cols = size.width - p.left_x0, right_cols = size.width - p.right_x0;
  p.left_roi = (fp.prev & cv::Rect(0, 0, left_cols, size.height)) + cv::Point(p.left_x0, 0);
  p.right_px = fp.cur + cv::Point(p.right_x0, 0);
  p.right_roi = (fp.cur & cv::Rect(0, 0, right_cols, size.height)) + cv::Point(p.right_x0, 0);
  p.usable = p.right_roi.area() >= fp.cur.area() / 2 && p.left_roi.area() > 0;
  return p;
}

Status SyncStage::MeasureVerticalOffset(const RectifiedPair& view, LazyFrameHistory* frames,
                                        const VerticalPlan& plan, VerticalOffset* out) {
  *out = VerticalOffset{};
  if (!plan.usable) return OkStatus();
  const cv::Size size = rectifier_->image_size();
  // The left view's face matched into the right view where the disparity puts it. The right
  // view's motion match rectified this frame around the face already (at the same scale; and
  // reduced it to that scale where the vertical match reads it, right_reduced_), so only what
  // it did not read is rectified here, and the left view's region is cut from what the finder
  // rectified.
  const cv::Mat left = vertical_left_.colRange(plan.left_x0, size.width);
  const cv::Mat right = right_cur_buf_.colRange(plan.right_x0, size.width);
  if (Status s = FillRightView(&frames->current(), &frames->passes().extra_current, plan.right_roi,
                               &right_cur_buf_, &right_cur_valid_);
      !s) {
    return s;
  }
  const cv::Mat dst = vertical_left_(plan.left_roi);
  cv::Mat region = dst;  // Region writes into it (same size and type), else it is copied there
  view.Region(Side::kLeft, plan.left_roi, &region);
  if (region.data != dst.data) region.copyTo(dst);
  const FaceMotion fm =
      RefineFaceMotion(left, right, plan.box_in, plan.guess, VerticalOptions(), &motion_ws_,
                       nullptr, plan.right_x0 == 0 ? &right_reduced_ : nullptr);
  if (fm.status != FaceMotionStatus::kOk) return OkStatus();
  out->ok = true;
  out->dy_px = fm.shift_px.y;
  out->sigma_px = fm.shift_sigma_px;
  return OkStatus();
}

}  // namespace stereodist
