#include "stereodist/detect/face_detector.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <opencv2/imgproc.hpp>

#include "stereodist/base/files.h"

namespace stereodist {

namespace {

double Iou(const cv::Rect2d& a, const cv::Rect2d& b) {
  const double inter = (a & b).area();
  const double uni = a.area() + b.area() - inter;
  return uni > 0 ? inter / uni : 0.0;
}

// A face is found at a few neighbouring pyramid levels (separate jobs): overlapping boxes
// are averaged, in the order found (deterministic).
std::vector<cv::Rect2d> MergeOverlapping(const std::vector<cv::Rect2d>& boxes) {
  std::vector<cv::Rect2d> sum;
  std::vector<int> count;
  for (const cv::Rect2d& b : boxes) {
    size_t i = 0;
    for (; i < sum.size(); ++i) {
      const cv::Rect2d mean(sum[i].x / count[i], sum[i].y / count[i], sum[i].width / count[i],
                            sum[i].height / count[i]);
      if (Iou(mean, b) > 0.3) break;
    }
    if (i == sum.size()) {
      sum.push_back(b);
      count.push_back(1);
    } else {
      sum[i].x += b.x;
      sum[i].y += b.y;
      sum[i].width += b.width;
      sum[i].height += b.height;
      ++count[i];
    }
  }
  std::vector<cv::Rect2d> out;
  for (size_t i = 0; i < sum.size(); ++i) {
    out.emplace_back(sum[i].x / count[i], sum[i].y / count[i], sum[i].width / count[i],
                     sum[i].height / count[i]);
  }
  return out;
}

}  // namespace

std::string DefaultCascadePath() {
  return std::string(STEREODIST_CASCADE_DIR) + "/haarcascade_frontalface_alt2.xml";
}

bool FaceDetectorOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* what) {
    if (error) *error = what;
    return false;
  };
  if (cascade_path.empty()) return fail("cascade_path must not be empty");
  if (min_face_px < 16) return fail("min_face_px must be >= 16");
  if (max_face_px < min_face_px) return fail("max_face_px must be >= min_face_px");
  if (!(search_scale_factor > 1.01 && search_scale_factor <= 2.0)) {
    return fail("search_scale_factor must be in (1.01, 2]");
  }
  if (search_min_neighbors < 0) return fail("search_min_neighbors must be >= 0");
  if (search_frames_tracking < 1 || search_frames_tracking > 300) {
    return fail("search_frames_tracking must be in [1, 300]");
  }
  if (search_frames_idle < 1 || search_frames_idle > 300) {
    return fail("search_frames_idle must be in [1, 300]");
  }
  if (!(track_margin >= 0.05 && track_margin <= 2.0))
    return fail("track_margin must be in [0.05, 2]");
  if (track_window_px < 24 || track_window_px > 200)
    return fail("track_window_px must be in [24, 200]");
  if (!(track_scale_factor > 1.01 && track_scale_factor <= 1.5)) {
    return fail("track_scale_factor must be in (1.01, 1.5]");
  }
  if (track_min_neighbors < 0) return fail("track_min_neighbors must be >= 0");
  if (!(track_min_scale > 0.2 && track_min_scale < 1.0))
    return fail("track_min_scale must be in (0.2, 1)");
  if (!(track_max_scale > 1.0 && track_max_scale < 5.0))
    return fail("track_max_scale must be in (1, 5)");
  return true;
}

Result<std::unique_ptr<FaceDetector>> FaceDetector::Create(const FaceDetectorOptions& options,
                                                           cv::Size image_size) {
  std::string err;
  if (!options.IsValid(&err)) return MakeError(ErrorCode::kInvalidArgument, "detect: " + err);
  std::error_code ec;
  if (!std::filesystem::is_regular_file(options.cascade_path, ec)) {
    return MakeError(ErrorCode::kNotFound, options.cascade_path +
                                               ": no such cascade file (install opencv-data or set "
                                               "detect.cascade_path)");
  }
  std::unique_ptr<FaceDetector> d(new FaceDetector());
  d->options_ = options;
  d->image_size_ = image_size;
  bool loaded = false;
  try {
    loaded = d->cascade_.load(options.cascade_path);
  } catch (const cv::Exception&) {
    loaded = false;
  }
  if (!loaded || d->cascade_.empty()) {
    return MakeError(ErrorCode::kCorrupt,
                     options.cascade_path + ": cannot be loaded as an OpenCV cascade classifier");
  }
  d->window_ = d->cascade_.getOriginalWindowSize();
  if (d->window_.width <= 0) d->window_ = cv::Size(24, 24);
  d->tracking_slices_ = d->PlanSlices(options.search_frames_tracking);
  d->idle_slices_ = d->PlanSlices(options.search_frames_idle);
  return d;
}

// The full search is every pyramid level whose window lies in [min_face_px, max_face_px]
// (the levels detectMultiScale itself would visit), each level cut into horizontal stripes
// so that no job is much more than one frame's share, packed in order into `frames` slices
// of about equal cost.
std::vector<FaceDetector::Slice> FaceDetector::PlanSlices(int frames) const {
  struct Level {
    int window_px;
    double cost;
  };
  std::vector<Level> levels;
  double total = 0.0;
  const double sf = options_.search_scale_factor;
  for (double factor = 1.0;; factor *= sf) {
    const int win = cvRound(window_.width * factor);
    const int win_h = cvRound(window_.height * factor);
    if (win > options_.max_face_px) break;
    if (win_h > image_size_.height || win > image_size_.width) break;
    if (win < options_.min_face_px) continue;
    // Windows evaluated at this level: positions on the scaled image, step 2 below a scale
    // of 2 and 1 above (OpenCV's rule).
    const double step = factor > 2.0 ? 1.0 : 2.0;
    const double nx = (image_size_.width / factor - window_.width) / step + 1;
    const double ny = (image_size_.height / factor - window_.height) / step + 1;
    const double cost = std::max(nx, 1.0) * std::max(ny, 1.0);
    levels.push_back({win, cost});
    total += cost;
  }
  std::vector<Slice> slices(static_cast<size_t>(frames));
  if (levels.empty()) return slices;
  const double target = total / frames;
  double done = 0.0;
  for (const Level& l : levels) {
    const int stripes = std::max(1, static_cast<int>(std::lround(l.cost / target)));
    for (int i = 0; i < stripes; ++i) {
      Job job;
      const int y0 = image_size_.height * i / stripes;
      const int y1 = image_size_.height * (i + 1) / stripes;
      // Windows starting in [y0, y1) belong to this stripe.
      const int h = std::min(image_size_.height,
                             y1 + cvRound(l.window_px * 1.0 * window_.height / window_.width)) -
                    y0;
      job.roi = cv::Rect(0, y0, image_size_.width, h);
      job.min_px = l.window_px;
      job.max_px = l.window_px;
      job.cost = l.cost / stripes;
      const double mid = done + 0.5 * job.cost;
      const int slice = std::min(frames - 1, static_cast<int>(mid / target));
      slices[static_cast<size_t>(slice)].push_back(job);
      done += job.cost;
    }
  }
  return slices;
}

void WholeDetectionImage::Quarter(cv::Mat* small) {
  cv::resize(gray_, *small, cv::Size(gray_.cols / 4, gray_.rows / 4), 0, 0, cv::INTER_AREA);
}

std::vector<cv::Rect2d> FaceDetector::RunJobs(DetectionImage& image, const Slice& slice) {
  std::vector<cv::Rect2d> out;
  const cv::Size size = image.size();
  for (const Job& job : slice) {
    const cv::Rect roi = job.roi & cv::Rect(0, 0, size.width, size.height);
    if (roi.width < job.min_px || roi.height < job.min_px) continue;
    const cv::Mat& gray = image.Ensure(roi);
    std::vector<cv::Rect> rects;
    cascade_.detectMultiScale(gray(roi), rects, options_.search_scale_factor,
                              options_.search_min_neighbors, 0, cv::Size(job.min_px, job.min_px),
                              cv::Size(job.max_px, job.max_px));
    for (const cv::Rect& r : rects) out.emplace_back(r.x + roi.x, r.y + roi.y, r.width, r.height);
  }
  return MergeOverlapping(out);
}

cv::Rect FaceDetector::Grown(const cv::Rect2d& box) const {
  // Faces move about as many pixels per frame whatever their size, so the margin has a floor.
  const double mx = std::max(options_.track_margin * box.width, 1.0 * options_.track_min_margin_px);
  const double my =
      std::max(options_.track_margin * box.height, 1.0 * options_.track_min_margin_px);
  const cv::Rect2d grown(box.x - mx, box.y - my, box.width + 2 * mx, box.height + 2 * my);
  return cv::Rect(cvFloor(grown.x), cvFloor(grown.y), cvCeil(grown.width), cvCeil(grown.height)) &
         cv::Rect(0, 0, image_size_.width, image_size_.height);
}

std::vector<cv::Rect> FaceDetector::MotionRegions(DetectionImage& image,
                                                  const std::vector<cv::Rect2d>& known) {
  constexpr int kScale = 4;
  const cv::Size size = image.size();
  image.Quarter(&small_);
  std::vector<cv::Rect> regions;
  if (previous_small_.size() == small_.size()) {
    cv::Mat mask;
    cv::absdiff(small_, previous_small_, mask);
    cv::threshold(mask, mask, options_.motion_threshold_grey, 255, cv::THRESH_BINARY);
    // A known face moves its whole person: head, hair and shoulders around and below the
    // face box change too. That change is not a new face.
    for (const cv::Rect2d& k : known) {
      const cv::Rect g = Grown(k);
      const double w = g.width, h = g.height;
      const cv::Rect person(cvFloor(g.x - 0.3 * w), cvFloor(g.y - 0.3 * h), cvCeil(1.6 * w),
                            cvCeil(2.5 * h));
      cv::rectangle(mask,
                    cv::Rect(person.x / kScale, person.y / kScale, person.width / kScale + 1,
                             person.height / kScale + 1),
                    cv::Scalar(0), cv::FILLED);
    }
    if (cv::countNonZero(mask) <= options_.motion_max_area_frac * mask.total()) {
      // Isolated changed pixels are noise; a face in motion changes a patch.
      cv::morphologyEx(mask, mask, cv::MORPH_OPEN, cv::Mat());
      cv::dilate(mask, mask, cv::Mat(), cv::Point(-1, -1), 3);
      std::vector<std::vector<cv::Point>> contours;
      cv::findContours(mask, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
      for (const auto& c : contours) {
        const cv::Rect b = cv::boundingRect(c);
        // Around the change by the largest face that fits it: a face that moved covers it.
        const int side = std::max(b.width, b.height) * kScale;
        const int pad = std::max(options_.min_face_px, side / 2);
        cv::Rect r(b.x * kScale - pad, b.y * kScale - pad, b.width * kScale + 2 * pad,
                   b.height * kScale + 2 * pad);
        r &= cv::Rect(0, 0, size.width, size.height);
        if (r.width >= options_.min_face_px && r.height >= options_.min_face_px) {
          regions.push_back(r);
        }
      }
    }
  }
  std::swap(small_, previous_small_);  // buffers reused
  return regions;
}

std::optional<cv::Rect2d> FaceDetector::TrackNear(DetectionImage& image,
                                                  const cv::Rect2d& predicted) {
  const cv::Size size = image.size();
  const cv::Rect roi = Grown(predicted) & cv::Rect(0, 0, size.width, size.height);
  if (roi.width < window_.width || roi.height < window_.height) return std::nullopt;
  const cv::Mat& gray = image.Ensure(roi);
  // Never upscale: a face smaller than the target is searched at full resolution.
  const double scale = std::min(1.0, options_.track_window_px / predicted.width);
  cv::Mat small;
  if (scale < 1.0) {
    cv::resize(gray(roi), small, cv::Size(), scale, scale, cv::INTER_AREA);
  } else {
    small = gray(roi);
  }
  const double face = predicted.width * scale;
  const int min_px = std::max(window_.width, cvRound(options_.track_min_scale * face));
  const int max_px =
      std::min(std::min(small.cols, small.rows), cvRound(options_.track_max_scale * face));
  if (max_px < min_px) return std::nullopt;
  std::vector<cv::Rect> rects;
  cascade_.detectMultiScale(small, rects, options_.track_scale_factor, options_.track_min_neighbors,
                            0, cv::Size(min_px, min_px), cv::Size(max_px, max_px));
  // The detection nearest the predicted centre (relative to the face size) is the face.
  std::optional<cv::Rect2d> best;
  double best_dist = 1e18;
  const cv::Point2d pc(predicted.x + 0.5 * predicted.width, predicted.y + 0.5 * predicted.height);
  for (const cv::Rect& r : rects) {
    const cv::Rect2d box(roi.x + r.x / scale, roi.y + r.y / scale, r.width / scale,
                         r.height / scale);
    const cv::Point2d c(box.x + 0.5 * box.width, box.y + 0.5 * box.height);
    const double dist = std::hypot(c.x - pc.x, c.y - pc.y) / predicted.width;
    if (dist < best_dist) {
      best_dist = dist;
      best = box;
    }
  }
  return best;
}

DetectionResult FaceDetector::Detect(const cv::Mat& gray, const std::vector<cv::Rect2d>& predicted,
                                     const std::vector<char>* search_near) {
  WholeDetectionImage image(gray);
  return Detect(image, predicted, search_near);
}

DetectionResult FaceDetector::Detect(DetectionImage& image,
                                     const std::vector<cv::Rect2d>& predicted,
                                     const std::vector<char>* search_near) {
  DetectionResult result;
  const int64_t c0 = ThreadCpuNs();
  for (size_t i = 0; i < predicted.size(); ++i) {
    const bool near = search_near == nullptr || i >= search_near->size() || (*search_near)[i];
    result.tracked.push_back(near ? TrackNear(image, predicted[i]) : std::nullopt);
  }
  const int64_t c1 = ThreadCpuNs();
  result.track_cpu_ns = c1 - c0;
  const bool idle = predicted.empty();
  std::vector<Slice>& slices = idle ? idle_slices_ : tracking_slices_;
  int& next = idle ? next_idle_ : next_tracking_;
  result.search_slices = static_cast<int>(slices.size());
  result.search_slice = next;
  std::vector<cv::Rect2d> found = RunJobs(image, slices[static_cast<size_t>(next)]);
  next = (next + 1) % static_cast<int>(slices.size());
  const int64_t c2 = ThreadCpuNs();
  result.search_cpu_ns = c2 - c1;
  if (options_.motion_search) {
    std::vector<cv::Rect2d> known = predicted;
    for (const auto& t : result.tracked) {
      if (t) known.push_back(*t);
    }
    const std::vector<cv::Rect> regions = MotionRegions(image, known);
    // While nothing is tracked the full search runs anyway; changes only count with faces.
    if (!idle) {
      result.motion_regions = static_cast<int>(regions.size());
      for (const cv::Rect& r : regions) {
        std::vector<cv::Rect> rects;
        const int max_px = std::min({options_.max_face_px, r.width, r.height});
        const cv::Mat& gray = image.Ensure(r);
        cascade_.detectMultiScale(
            gray(r), rects, options_.search_scale_factor, options_.search_min_neighbors, 0,
            cv::Size(options_.min_face_px, options_.min_face_px), cv::Size(max_px, max_px));
        for (const cv::Rect& b : rects) found.emplace_back(b.x + r.x, b.y + r.y, b.width, b.height);
      }
      found = MergeOverlapping(found);
    }
  }
  result.motion_cpu_ns = ThreadCpuNs() - c2;
  for (const cv::Rect2d& f : found) {
    bool known = false;
    for (size_t i = 0; i < predicted.size(); ++i) {
      known |= Iou(f, predicted[i]) > 0.25;
      if (result.tracked[i]) known |= Iou(f, *result.tracked[i]) > 0.25;
    }
    if (!known) result.found.push_back(f);
  }
  return result;
}

std::vector<cv::Rect2d> FaceDetector::FullSearch(const cv::Mat& gray) {
  std::vector<cv::Rect2d> all;
  WholeDetectionImage image(gray);
  for (const Slice& s : idle_slices_) {
    for (const cv::Rect2d& b : RunJobs(image, s)) all.push_back(b);
  }
  return MergeOverlapping(all);
}

}  // namespace stereodist
