// Rectification of a calibrated pair with maps computed once (fixed-point, cv::remap), for
// whole frames or only the regions the pipeline measures in.
#pragma once

#include <opencv2/core.hpp>

#include "stereodist/base/result.h"
#include "stereodist/io/calibration.h"
#include "stereodist/stereo/depth.h"

namespace stereodist {

enum class Side { kLeft = 0, kRight = 1 };

// Holds the rectification maps of one calibration. Immutable after Create(): its const
// methods are safe to call from any thread.
class Rectifier {
 public:
  // Checks that the calibration describes a horizontal pair that can be rectified (same
  // rectified focal length and cy on both sides, right camera to the right, the maps see
  // most of the source images) and computes the maps (CV_16SC2 + CV_16UC1). Errors are one
  // line; code kInvalidArgument.
  static Result<Rectifier> Create(const StereoCalibration& calib);

  // Size of the raw frames the calibration is for (and of the rectified images).
  cv::Size image_size() const { return image_size_; }
  const StereoGeometry& geometry() const { return geometry_; }

  // Rectifies a whole raw frame of `side` (CV_8UC1 or CV_8UC3) into `rectified`.
  void Rectify(Side side, const cv::Mat& raw, cv::Mat* rectified) const;

  // Rectifies only `roi` of the rectified image (rectified px; parts outside the image are
  // filled by replicating the border). `out` gets roi.size(). Cost is proportional to roi.
  void RectifyRoi(Side side, const cv::Mat& raw, const cv::Rect& roi, cv::Mat* out) const;

  // Fraction of the rectified image of `side` whose source pixel lies inside the raw image.
  double ValidFraction(Side side) const { return valid_fraction_[static_cast<int>(side)]; }

 private:
  Rectifier() = default;
  cv::Size image_size_;
  StereoGeometry geometry_;
  cv::Mat map1_[2];  // CV_16SC2 integer source coordinates
  cv::Mat map2_[2];  // CV_16UC1 interpolation table index
  double valid_fraction_[2] = {0.0, 0.0};
};

}  // namespace stereodist

namespace stereodist {

// One frame pair seen through its rectification: hands out regions of the rectified images
// on demand, so only what is measured gets rectified. Holds references: the images and the
// rectifier must outlive it. Thread-bound.
class RectifiedPair {
 public:
  // Raw frames rectified on demand; `rectified_left` (optional) is the whole left frame
  // already rectified, used instead of remapping left regions again.
  RectifiedPair(const Rectifier* rectifier, const cv::Mat& raw_left, const cv::Mat& raw_right,
                const cv::Mat* rectified_left = nullptr);
  // Images that are already rectified (tests, benchmarks).
  RectifiedPair(const cv::Mat& rectified_left, const cv::Mat& rectified_right);

  cv::Size size() const { return size_; }
  // The rectified image content of `roi` (rectified px, may extend past the image: the
  // border is replicated). `out` gets roi.size(), the type of the input frames.
  void Region(Side side, const cv::Rect& roi, cv::Mat* out) const;

 private:
  const Rectifier* rectifier_ = nullptr;
  const cv::Mat* raw_[2] = {nullptr, nullptr};
  const cv::Mat* rectified_[2] = {nullptr, nullptr};
  cv::Size size_;
};

}  // namespace stereodist
