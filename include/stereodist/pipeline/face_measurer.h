// The pair's measuring stage: each found face's disparity (stereo/roi_disparity.h) turned into
// depth, position and uncertainty.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <optional>
#include <vector>

#include "stereodist/io/calibration.h"
#include "stereodist/pipeline/frame_result.h"
#include "stereodist/pipeline/tracker.h"
#include "stereodist/stereo/rectifier.h"
#include "stereodist/stereo/roi_disparity.h"

namespace stereodist {

// Orders a pair's faces as they are reported: largest box first, ties by id (deterministic).
void SortFaces(std::vector<FaceMeasurement>* faces);

// Holds no state from pair to pair but its reused buffers. Thread-bound.
class FaceMeasurer {
 public:
  // `rectifier` is not owned and outlives the measurer; faces are searched in
  // [min_depth_m, max_depth_m]; `reference` is the calibration's, if any.
  FaceMeasurer(const Rectifier* rectifier, const RoiDisparityOptions& disparity, double min_depth_m,
               double max_depth_m, double coast_confidence,
               std::optional<ReferenceFrame> reference);

  // The raw right rows the disparity of a face in `box` (rectified left px) reads (empty:
  // none).
  cv::Range DisparityRows(const cv::Rect2d& box) const;
  // Measures the face of `track` in `view`, whose right view is shifted sideways by
  // `right_dx_px` (rectified px, added to the disparity). False if it cannot be measured or
  // lies outside the depth range; else *m holds its disparity, raw depth and sigma.
  bool Measure(const RectifiedPair& view, const Track& track, double right_dx_px,
               FaceMeasurement* m);
  // Completes a face whose raw depth is final: filtered by `filter` (null: none), its position
  // and the calibration's systematic terms (sigma, reference distance).
  void Conclude(FaceMeasurement* m, DepthFilter* filter, int64_t timestamp_ns) const;

  const StereoGeometry& geometry() const { return rectifier_->geometry(); }
  // Disparity search range (px) from the depth range.
  double min_disparity_px() const { return min_disparity_px_; }
  double max_disparity_px() const { return max_disparity_px_; }

 private:
  const Rectifier* rectifier_;
  RoiDisparityOptions options_;
  double min_depth_m_, max_depth_m_, coast_confidence_;
  std::optional<ReferenceFrame> reference_;
  double min_disparity_px_ = 0.0, max_disparity_px_ = 0.0;
  RoiDisparityWorkspace workspace_;
};

}  // namespace stereodist
