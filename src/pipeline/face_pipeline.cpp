#include "stereodist/pipeline/face_pipeline.h"

#include <algorithm>
#include <cmath>
#include <ctime>
#include <opencv2/imgproc.hpp>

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
  p->min_disparity_px_ = g.DisparityFromDepth(options.depth.max_m);
  p->max_disparity_px_ = g.DisparityFromDepth(options.depth.min_m);
  return p;
}

namespace {

int64_t ThreadCpuNs() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<int64_t>(t.tv_sec) * 1'000'000'000 + t.tv_nsec;
}

}  // namespace

Result<FrameResult> FacePipeline::Process(const StereoFrame& pair) {
  const int64_t t0 = MonotonicNowNs();
  const int64_t c0 = ThreadCpuNs();
  const cv::Size size = rectifier_->image_size();
  for (const Frame* f : {&pair.left, &pair.right}) {
    if (f->gray.empty() || f->gray.type() != CV_8UC1) {
      return MakeError(ErrorCode::kInvalidArgument,
                       "pair " + std::to_string(pair.pair_id) + ": no grey image");
    }
    if (f->gray.size() != size) {
      return MakeError(ErrorCode::kInvalidArgument,
                       "pair " + std::to_string(pair.pair_id) + ": frames are " +
                           std::to_string(f->gray.cols) + "x" + std::to_string(f->gray.rows) +
                           " but the calibration is for " + std::to_string(size.width) + "x" +
                           std::to_string(size.height));
    }
  }
  FrameResult out;
  out.frame = pair.pair_id;
  out.timestamp_ns = pair.timestamp_ns;
  if (!have_first_) {
    have_first_ = true;
    first_timestamp_ns_ = pair.timestamp_ns;
  }
  out.t_ns = pair.timestamp_ns - first_timestamp_ns_;
  out.skew_ms = pair.skew_ms;

  rectifier_->Rectify(Side::kLeft, pair.left.gray, &rect_left_);
  const int64_t t1 = MonotonicNowNs();
  const int64_t c1 = ThreadCpuNs();

  const std::vector<cv::Rect2d> predicted = tracker_->Predict();
  const DetectionResult det = detector_->Detect(rect_left_, predicted);
  const int64_t t2 = MonotonicNowNs();
  const int64_t c2 = ThreadCpuNs();

  const std::vector<size_t> to_measure = tracker_->Update(det.tracked, det.found);
  std::vector<char> measured(tracker_->tracks().size(), 0);
  std::vector<double> raw_depth(tracker_->tracks().size(), 0.0);
  const RectifiedPair view(rectifier_.get(), pair.left.gray, pair.right.gray, &rect_left_);
  const StereoGeometry& g = rectifier_->geometry();
  int64_t disparity_ns = 0, disparity_cpu_ns = 0;
  for (size_t idx : to_measure) {
    Track& track = tracker_->tracks()[idx];
    const int64_t ta = MonotonicNowNs(), ca = ThreadCpuNs();
    const FaceDisparity fd = MeasureFaceDisparity(view, track.box, min_disparity_px_,
                                                  max_disparity_px_, options_.disparity);
    disparity_ns += MonotonicNowNs() - ta;
    disparity_cpu_ns += ThreadCpuNs() - ca;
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
    m.raw_depth_m = z;
    m.raw_sigma_m = g.DepthSigma(z, fd.sigma_px);
    const auto [zf, sf] = track.filter.Update(pair.timestamp_ns, m.raw_depth_m, m.raw_sigma_m);
    m.depth_m = zf;
    m.sigma_m = sf;
    m.xyz_m = g.PointAt(fd.center_px.x, fd.center_px.y, m.depth_m);
    m.confidence = fd.confidence * std::pow(options_.coast_confidence, track.missed);
    m.detail = fd;
    out.faces.push_back(m);
  }
  for (size_t i = 0; i < measured.size(); ++i) {
    tracker_->MarkMeasured(i, measured[i], measured[i] ? raw_depth[i] : 0.0);
  }
  tracker_->Prune();
  // Largest first; ties by id so the order is deterministic.
  std::sort(out.faces.begin(), out.faces.end(),
            [](const FaceMeasurement& a, const FaceMeasurement& b) {
              if (a.box.area() != b.box.area()) return a.box.area() > b.box.area();
              return a.id < b.id;
            });
  if (keep_rectified_) out.rectified_left = rect_left_.clone();
  const int64_t t3 = MonotonicNowNs();
  out.times.rectify_ns = t1 - t0;
  out.times.detect_ns = t2 - t1;
  out.times.disparity_ns = disparity_ns;
  out.times.total_ns = t3 - t0;
  out.times.rectify_cpu_ns = c1 - c0;
  out.times.detect_cpu_ns = c2 - c1;
  out.times.disparity_cpu_ns = disparity_cpu_ns;
  out.times.total_cpu_ns = ThreadCpuNs() - c0;
  out.times.other_ns =
      out.times.total_ns - out.times.rectify_ns - out.times.detect_ns - disparity_ns;
  return out;
}

}  // namespace stereodist
