#include "stereodist/pipeline/face_finder.h"

#include <algorithm>

#include "stereodist/base/files.h"
#include "stereodist/capture/frame_decoder.h"

namespace stereodist {

namespace {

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

FaceFinder::FaceFinder(const TrackerOptions& tracker, const FilterOptions& filter,
                       const FaceMotionOptions& motion, bool search_every_frame,
                       const Rectifier* rectifier, std::unique_ptr<FaceDetector> detector)
    : tracker_options_(tracker),
      filter_options_(filter),
      search_every_frame_(search_every_frame),
      rectifier_(rectifier),
      detector_(std::move(detector)),
      tracker_(tracker, filter),
      working_(tracker, filter) {
  // A box needs about a pixel, not sync's hundredths: matched at a coarser scale, searched
  // closer to the predicted motion.
  follow_motion_ = motion;
  follow_motion_.max_inner_width_px =
      std::min(follow_motion_.max_inner_width_px, tracker.follow_inner_width_px);
  follow_motion_.max_shift_frac =
      std::min(follow_motion_.max_shift_frac, tracker.follow_max_shift_frac);
}

Status FaceFinder::Begin(const Frame& left, bool rectify_all) {
  LeftView& view = left_views_[cur_];
  if (!left.deferred.empty()) {
    const cv::Range all(0, left.deferred.height);
    if (Status s = DecodeDeferredRows(left.deferred, std::span(&all, 1), &view.raw); !s) return s;
  } else {
    left.gray.copyTo(view.raw);  // the buffer is reused
  }
  // The left view is rectified where following, detection and the disparity read it: the same
  // pixels as a whole-frame rectification there, so the same output, for about a third of
  // the cost on a typical pair. (Detecting on the raw frame and mapping the boxes
  // through the rectification cost accuracy: Haar's boxes on the distorted frame differ; the
  // one-face 95th pct error grew from 0.19 % to 0.34 %.) The whole frame only when kept.
  view.rect.Reset(rectifier_, Side::kLeft, &view.raw);
  if (rectify_all) view.rect.EnsureAll();
  const PartialRectification& last = left_views_[1 - cur_].rect;
  last_rect_cpu0_ = have_last_ ? last.rectify_cpu_ns() : 0;
  last_rect_px0_ = have_last_ ? last.pixels_rectified() : 0;
  return OkStatus();
}

FoundFaces FaceFinder::Find() {
  FoundFaces found;
  const int64_t t0 = MonotonicNowNs();
  const int64_t c0 = StageCpuNs();
  // Still photographs (a complete search every pair): each pair is a scene of its own, with no
  // faces followed or filtered from the one before.
  if (search_every_frame_) {
    working_ = FaceTracker(tracker_options_, filter_options_);
  } else {
    working_ = tracker_;  // capacity reused: no allocation
  }
  const std::vector<cv::Rect2d> predicted = working_.Predict();
  // Faces seen in the last frame are followed by matching; Haar looks only where that failed
  // or a face is due for re-anchoring.
  const std::vector<std::optional<cv::Rect2d>> followed = FollowFaces();
  found.follow_cpu_ns = StageCpuNs() - c0;
  search_near_.assign(predicted.size(), 1);
  for (size_t i = 0; i < followed.size() && i < search_near_.size(); ++i) {
    search_near_[i] = followed[i] ? 0 : 1;
  }
  LeftDetectionImage detect_img(rectifier_, &left_view(), &quarter_scratch_);
  DetectionResult det = detector_->Detect(detect_img, predicted, &search_near_);
  for (size_t i = 0; i < followed.size() && i < det.tracked.size(); ++i) {
    if (followed[i]) det.tracked[i] = followed[i];
  }
  found.detect_ns = MonotonicNowNs() - t0;
  found.detect_cpu_ns = StageCpuNs() - c0;
  found.detect_track_cpu_ns = det.track_cpu_ns;
  found.detect_search_cpu_ns = det.search_cpu_ns;
  found.detect_motion_cpu_ns = det.motion_cpu_ns;
  found.rectify_quarter_cpu_ns = detect_img.quarter_cpu_ns();

  found.to_measure = working_.Update(det.tracked, det.found);
  std::vector<Track>& tracks = working_.tracks();
  for (size_t idx : found.to_measure) found.detected += tracks[idx].missed == 0;
  for (size_t i = 0; i < followed.size() && i < tracks.size(); ++i) {
    tracks[i].followed = followed[i] ? tracks[i].followed + 1 : 0;
  }
  measured_.assign(tracks.size(), 0);
  raw_depth_.assign(tracks.size(), 0.0);
  return found;
}

std::vector<std::optional<cv::Rect2d>> FaceFinder::FollowFaces() {
  const std::vector<Track>& tracks = working_.tracks();
  std::vector<std::optional<cv::Rect2d>> out(tracks.size());
  const TrackerOptions& to = tracker_options_;
  if (to.follow_frames == 0 || !have_last_) return out;
  PartialRectification& cur = left_views_[cur_].rect;
  PartialRectification& prev = left_views_[1 - cur_].rect;
  const FaceMotionOptions& mo = follow_motion_;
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

void FaceFinder::SetMeasured(size_t index, double depth_m) {
  measured_[index] = 1;
  raw_depth_[index] = depth_m;
}

int64_t FaceFinder::rectify_cpu_ns() const {
  int64_t ns = left_views_[cur_].rect.rectify_cpu_ns();
  if (have_last_) ns += left_views_[1 - cur_].rect.rectify_cpu_ns() - last_rect_cpu0_;
  return ns;
}

int64_t FaceFinder::pixels_rectified() const {
  int64_t px = left_views_[cur_].rect.pixels_rectified();
  if (have_last_) px += left_views_[1 - cur_].rect.pixels_rectified() - last_rect_px0_;
  return px;
}

void FaceFinder::Commit() {
  for (size_t i = 0; i < measured_.size(); ++i) {
    working_.MarkMeasured(i, measured_[i], measured_[i] ? raw_depth_[i] : 0.0);
  }
  working_.Prune();
  std::swap(tracker_, working_);
  // This pair's left view is the next one's last.
  cur_ = 1 - cur_;
  have_last_ = true;
}

void FaceFinder::set_scramble_unrectified(bool scramble) {
  for (LeftView& v : left_views_) v.rect.set_scramble(scramble);
}

}  // namespace stereodist
