// Rectification of a calibrated pair with maps computed once (fixed-point; RemapBilinear, bit
// for bit cv::remap), for whole frames or only the regions the pipeline measures in. The one
// rectifier of the project: the pipeline, `depthmap` and the calibration checks all use it.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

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
  // (CV_8UC1, image_size()). Computed on each call (a few ms at 640x480), not kept.
  cv::Mat ValidMask(Side side) const;

  // Rectifies a whole raw frame of `side` (CV_8UC1 or CV_8UC3) into `rectified`.
  void Rectify(Side side, const cv::Mat& raw, cv::Mat* rectified) const;

  // Rectifies only `roi` of the rectified image (rectified px; parts outside the image are
  // filled by replicating the border). `out` gets roi.size(); inside the image its pixels are
  // Rectify()'s bit for bit (remap is per pixel: the same map entries, the same fixed-point
  // arithmetic). Cost is proportional to roi. `out` may be a region of a larger image of
  // roi's size and raw's type: it is written in place.
  void RectifyRoi(Side side, const cv::Mat& raw, const cv::Rect& roi, cv::Mat* out) const;

  // The rectified image of `side` at 1/4 scale (CV_8UC1, image_size() / 4 rounded down), for
  // searches that only need a coarse whole view: the raw frame averaged over 2x2 blocks
  // (INTER_AREA) into `scratch`, then sampled bilinearly at the centres of the rectified 4x4
  // blocks. Close to, not equal to, the INTER_AREA of the full rectified image (the averaging
  // comes before the resampling instead of after it: they differ where the image has detail
  // finer than the blocks), for about a tenth of Rectify()'s cost.
  void RectifyQuarter(Side side, const cv::Mat& raw, cv::Mat* small, cv::Mat* scratch) const;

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
  cv::Mat map1_[2];                            // CV_16SC2 integer source coordinates
  cv::Mat map2_[2];                            // CV_16UC1 interpolation table index
  cv::Mat quarter_map1_[2], quarter_map2_[2];  // the same for RectifyQuarter
  double valid_fraction_[2] = {0.0, 0.0};
};

// a minus b, as up to four disjoint rectangles appended to `out` (a itself when they do not
// overlap, nothing when b covers a).
void SubtractRect(const cv::Rect& a, const cv::Rect& b, std::vector<cv::Rect>* out);

// One raw frame of one side rectified only where asked, into a full-size buffer reused from
// frame to frame: Ensure(roi) rectifies the parts of `roi` that are not rectified yet, with
// Rectifier::RectifyRoi (so every pixel is Rectify()'s bit for bit), and records them. The
// buffer's other pixels are left from earlier frames (or scrambled, for tests): a reader must
// Ensure what it reads. Holds pointers: the rectifier and the raw frame must outlive the
// frame's use (until the next Reset). Thread-bound.
class PartialRectification {
 public:
  // Starts a frame: `raw` (CV_8UC1, the rectifier's image size) of `side`, nothing rectified.
  void Reset(const Rectifier* rectifier, Side side, const cv::Mat* raw);
  // Rectifies what of `roi` (rectified px, clipped to the image) is not rectified yet.
  void Ensure(const cv::Rect& roi);
  // Rectifies the whole frame (one Rectify, not pieces).
  void EnsureAll();
  // Ensure(roi), then the content of `roi` (may extend past the image: the border is
  // replicated) into `out`, as RectifiedPair::Region gives it.
  void Region(const cv::Rect& roi, cv::Mat* out);

  // The full-size rectified image; valid inside rects().
  const cv::Mat& image() const { return buffer_; }
  const std::vector<cv::Rect>& rects() const { return rects_; }
  const cv::Mat* raw() const { return raw_; }
  bool whole() const { return whole_; }
  // This frame's pixels rectified so far, and the thread CPU time (ns) it took.
  int64_t pixels_rectified() const { return pixels_; }
  int64_t rectify_cpu_ns() const { return cpu_ns_; }
  // Tests: every Reset fills the buffer with a pattern that changes from frame to frame, so
  // that a read of a pixel that was not ensured changes the result.
  void set_scramble(bool scramble) { scramble_ = scramble; }

 private:
  const Rectifier* rectifier_ = nullptr;
  Side side_ = Side::kLeft;
  const cv::Mat* raw_ = nullptr;
  cv::Mat buffer_;
  std::vector<cv::Rect> rects_;        // disjoint, inside the image
  std::vector<cv::Rect> todo_, rest_;  // scratch of Ensure, reused
  bool whole_ = false;
  int64_t pixels_ = 0, cpu_ns_ = 0;
  bool scramble_ = false;
  uint64_t frames_ = 0;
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
  // The left view from a partial rectification of this pair's left frame (its regions are
  // ensured there, so what other stages rectified is not remapped again), the right one
  // rectified on demand from `raw_right`.
  RectifiedPair(const Rectifier* rectifier, PartialRectification* left, const cv::Mat& raw_right);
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
  PartialRectification* partial_left_ = nullptr;
  cv::Size size_;
};

}  // namespace stereodist
