#include "stereodist/pipeline/face_measurer.h"

#include <algorithm>
#include <cmath>

namespace stereodist {

void SortFaces(std::vector<FaceMeasurement>* faces) {
  std::sort(faces->begin(), faces->end(), [](const FaceMeasurement& a, const FaceMeasurement& b) {
    if (a.box.area() != b.box.area()) return a.box.area() > b.box.area();
    return a.id < b.id;
  });
}

FaceMeasurer::FaceMeasurer(const Rectifier* rectifier, const RoiDisparityOptions& disparity,
                           double min_depth_m, double max_depth_m, double coast_confidence,
                           std::optional<ReferenceFrame> reference)
    : rectifier_(rectifier),
      options_(disparity),
      min_depth_m_(min_depth_m),
      max_depth_m_(max_depth_m),
      coast_confidence_(coast_confidence),
      reference_(std::move(reference)) {
  min_disparity_px_ = geometry().DisparityFromDepth(max_depth_m);
  max_disparity_px_ = geometry().DisparityFromDepth(min_depth_m);
}

cv::Range FaceMeasurer::DisparityRows(const cv::Rect2d& box) const {
  // The rows MeasureFaceDisparity reads of the rectified right view for the face (its
  // FaceRegionPlan, FetchLevel's padding, the full-resolution refinement's rows), mapped to raw
  // rows through the rectification with its bilinear neighbour. The columns are not cropped:
  // the entropy decoding of a row, which cannot be skipped, is most of its cost.
  const cv::Size size = rectifier_->image_size();
  FaceRegionPlan plan;
  FaceDisparity unused;
  if (!PlanFaceRegion(size, box, min_disparity_px_, max_disparity_px_, options_, &plan, &unused)) {
    return cv::Range();  // measured as outside the image: nothing read
  }
  const cv::Rect read = MeasuredRegion(plan, Side::kRight, options_);
  const int margin = 2;
  const cv::Rect src = rectifier_->SourceRect(
      Side::kRight, cv::Rect(0, read.y - margin, size.width, read.height + 2 * margin), 1);
  return src.area() > 0 ? cv::Range(src.y, src.br().y) : cv::Range();
}

bool FaceMeasurer::Measure(const RectifiedPair& view, const Track& track, double right_dx_px,
                           FaceMeasurement* m) {
  FaceDisparity fd = MeasureFaceDisparity(view, track.box, min_disparity_px_, max_disparity_px_,
                                          options_, &workspace_);
  fd.disparity_px += right_dx_px;
  if (fd.status != DisparityStatus::kOk) return false;
  const StereoGeometry& g = geometry();
  const double z = g.DepthFromDisparity(fd.disparity_px);
  if (!(z > 0) || z < min_depth_m_ || z > max_depth_m_) return false;
  *m = FaceMeasurement{};
  m->id = track.id;
  m->box = track.box;
  m->detected = track.missed == 0;
  m->disparity_px = fd.disparity_px;
  m->disparity_sigma_px = fd.sigma_px;
  m->raw_disparity_px = fd.disparity_px;
  m->raw_depth_m = z;
  m->raw_sigma_m = g.DepthSigma(z, fd.sigma_px);
  m->confidence = fd.confidence * std::pow(coast_confidence_, track.missed);
  m->detail = fd;
  return true;
}

void FaceMeasurer::Conclude(FaceMeasurement* m, DepthFilter* filter, int64_t timestamp_ns) const {
  if (filter) {
    const auto [zf, sf] = filter->Update(timestamp_ns, m->raw_depth_m, m->raw_sigma_m);
    m->depth_m = zf;
    m->sigma_m = sf;
  } else {
    m->depth_m = m->raw_depth_m;
    m->sigma_m = m->raw_sigma_m;
  }
  const StereoGeometry& g = geometry();
  m->xyz_m = g.PointAt(m->detail.center_px.x, m->detail.center_px.y, m->depth_m);
  // The calibration's share is systematic: added after the filter, never averaged down.
  m->sigma_calib_m = g.CalibrationSigma(m->depth_m);
  m->sigma_m = std::hypot(m->sigma_m, m->sigma_calib_m);
  if (reference_) {
    const auto [dist, sigma] = reference_->Distance(m->xyz_m, m->sigma_m);
    m->reference_distance_m = dist;
    m->reference_sigma_m = sigma;
  }
}

}  // namespace stereodist
