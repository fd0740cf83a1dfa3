// Rectification of a calibrated pair with maps computed once (fixed-point, cv::remap), for
// whole frames or only the regions the pipeline measures in. The one rectifier of the
// project: the pipeline, `depthmap` and the calibration checks all use it.
#pragma once

#include <opencv2/core.hpp>
#include <string>

#include "stereodist/base/result.h"
#include "stereodist/io/calibration.h"
#include "stereodist/stereo/depth.h"

namespace stereodist {

enum class Side { kLeft = 0, kRight = 1 };

// Which rectified views (new camera matrices P1 P2) a Rectifier uses.
enum class RectifiedView {
  // R1 R2 P1 P2 Q of the calibration as they are (from the file, or stereoRectify's alpha 0
  // crop when the file had none).
  kAsCalibrated,
  // R1 R2 of the calibration with new P1 P2 Q of the same image size, chosen so that every
  // pixel of the raw left image lands inside the rectified left image (nothing of the left
  // view is cropped; rectified pixels without a source are marked invalid). The focal
  // length is the one at which the left view just fits; cx of each side centres that
  // side's view, so the two cx may differ (doffs = cx_left - cx_right). For a pair that is
  // already rectified and undistorted (R1 = R2 = I, D = 0, same focal length) both maps
  // are the identity: no resampling.
  kFullLeft,
};

struct RectifierOptions {
  RectifiedView view = RectifiedView::kAsCalibrated;  // see RectifiedView
  // Refuse calibrations that cannot be measured with (different rectified focal lengths or
  // cy, vertical rig, right camera on the left, maps that see under half of the source).
  // Off only for diagnostics that must show any calibration (check-calib's views).
  bool check_geometry = true;
  // What rectified pixels whose source lies outside the raw image get: cv::BORDER_REPLICATE
  // (the nearest raw pixel) or cv::BORDER_CONSTANT (black).
  int border_mode = cv::BORDER_REPLICATE;

  bool IsValid(std::string* error) const;
};

// Holds the rectification maps of one calibration. Immutable after Create(): its const
// methods are safe to call from any thread.
class Rectifier {
 public:
  // Checks that the calibration describes a horizontal pair that can be rectified (same
  // rectified focal length and cy on both sides, right camera to the right, the maps see
  // most of the source images) and computes the maps (CV_16SC2 + CV_16UC1). Errors are one
  // line; code kInvalidArgument. Same as Create(calib, RectifierOptions{}).
  static Result<Rectifier> Create(const StereoCalibration& calib);
  static Result<Rectifier> Create(const StereoCalibration& calib, const RectifierOptions& options);

  // Size of the raw frames the calibration is for (and of the rectified images).
  cv::Size image_size() const { return image_size_; }
  const StereoGeometry& geometry() const { return geometry_; }
  // The calibration with the R1 R2 P1 P2 Q actually used (for kFullLeft the new ones):
  // what maps rectified pixels back to the cameras.
  const StereoCalibration& calibration() const { return calib_; }
  const RectifierOptions& options() const { return options_; }

  // Rectifies both raw frames (same size and type) at once.
  void RectifyPair(const cv::Mat& raw_left, const cv::Mat& raw_right, cv::Mat* left_rect,
                   cv::Mat* right_rect) const;
  // 255 where the rectified pixel of `side` has its source inside the raw image, else 0
  // (CV_8UC1, image_size()).
  const cv::Mat& ValidMask(Side side) const { return valid_mask_[static_cast<int>(side)]; }

  // Rectifies a whole raw frame of `side` (CV_8UC1 or CV_8UC3) into `rectified`.
  void Rectify(Side side, const cv::Mat& raw, cv::Mat* rectified) const;

  // Rectifies only `roi` of the rectified image (rectified px; parts outside the image are
  // filled by replicating the border). `out` gets roi.size(). Cost is proportional to roi.
  void RectifyRoi(Side side, const cv::Mat& raw, const cv::Rect& roi, cv::Mat* out) const;

  // Where rectified point `p` of `side` comes from in the raw frame (px), from the maps
  // (1/32 px; bilinear between map samples, clamped to the image).
  cv::Point2d RawFromRectified(Side side, const cv::Point2d& p) const;
  // Rectified px of raw point `p` of `side` (undistortPoints with the calibration's M D R P).
  cv::Point2d RectifiedFromRaw(Side side, const cv::Point2d& p) const;
  // A box through the rectification, either way: the box whose edges pass through the mapped
  // midpoints of the input box's edges (faces are small, so the map is nearly affine there).
  cv::Rect2d RawFromRectifiedBox(Side side, const cv::Rect2d& box) const;
  cv::Rect2d RectifiedFromRawBox(Side side, const cv::Rect2d& box) const;
  // The raw pixels that rectifying `roi` (rectified px) of `side` reads, grown by `margin_px`
  // and clipped to the raw image; empty if roi is outside the image. From the maps on roi's
  // border (the map is continuous, so its extremes over roi lie there) plus the bilinear
  // neighbour: what a partial decode must provide.
  cv::Rect SourceRect(Side side, const cv::Rect& roi, int margin_px) const;

  // Fraction of the rectified image of `side` whose source pixel lies inside the raw image.
  double ValidFraction(Side side) const { return valid_fraction_[static_cast<int>(side)]; }

 private:
  Rectifier() = default;
  cv::Size image_size_;
  StereoGeometry geometry_;
  StereoCalibration calib_;
  RectifierOptions options_;
  cv::Mat valid_mask_[2];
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
