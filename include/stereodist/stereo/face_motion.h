// Motion of one face between two frames of the SAME camera: sub-pixel whole-face matching
// (shift and scale about the face centre, gain and offset), far more precise than the change
// of a detector's box. Used to bring the right view to the left frame's instant (sync) and to
// follow a face between detector runs.
//
// Method: the inner face region of `prev` is (1) located in `cur` by ZNCC template matching
// at a coarse scale around the guess, then (2) refined by Gauss-Newton over all its pixels
// at a scale where it is at most max_inner_width_px wide, with the model
//   cur(c + s * (x - c) + t) = a * prev(x) + b,
// c the face centre, t the shift, s the scale ratio. (3) Uncertainty: a cluster-robust
// (block sandwich) covariance of t and s, which holds for noise correlated between
// neighbouring pixels (JPEG blocks), times the residual's robust scale.
#pragma once

#include <memory>
#include <opencv2/core.hpp>
#include <string>

#include "stereodist/stereo/inner_patch.h"

namespace stereodist {

// The inner face matched: 0.6 x 0.7 of the box, centred at 0.55 of its height, at most 40 px
// wide at the matching scale.
struct FaceMotionOptions : InnerPatchOptions {
  FaceMotionOptions() : InnerPatchOptions{0.6, 0.7, 0.55, 40} {}
  double max_shift_frac = 0.35;     // largest shift searched around the guess, of box width
  int iterations = 10;              // Gauss-Newton iterations at most
  double presmooth_sigma_px = 0.6;  // px at the matching scale, Gaussian before matching
  double min_zncc = 0.6;            // matched patches correlating less: no match
  double max_scale_change = 0.15;   // |scale - 1| beyond this between frames: no match
  // Level px: Gauss-Newton has converged once the shift's step is below this (the log scale's
  // below a tenth of it).
  double min_step_px = 1e-4;
  int pixel_stride = 1;  // of each patch row's pixels every this many (staggered by row) are fit

  bool IsValid(std::string* error) const;
};

enum class FaceMotionStatus {
  kOk,
  kOutsideImage,  // the face region (or where it went) is mostly outside the image
  kNoTexture,     // too flat to match
  kNoMatch,       // no clear match, or the model did not converge
};

const char* FaceMotionStatusName(FaceMotionStatus status);

// The motion of the face from `prev` to `cur`. Pixel quantities at full resolution.
struct FaceMotion {
  FaceMotionStatus status = FaceMotionStatus::kNoMatch;
  cv::Point2d center_px;        // the face centre c in `prev` the model is about
  cv::Point2d shift_px;         // t: where c went, minus c
  double scale = 1.0;           // s: size in `cur` over size in `prev` (> 1: the face came nearer)
  double shift_sigma_px = 0.0;  // standard uncertainty of each shift component
  double scale_sigma = 0.0;     // standard uncertainty of the scale
  double zncc = 0.0;            // correlation of the matched patches (-1..1)
  int level = 0;                // matching scale: images downscaled by 2^level
  int iterations = 0;           // Gauss-Newton iterations run

  // Where point `p` of `prev` (full resolution px) went in `cur`, minus p.
  cv::Point2d MotionOf(const cv::Point2d& p) const {
    return shift_px + (scale - 1.0) * (p - center_px);
  }
};

// The buffers the matcher reuses from face to face and frame to frame: the reduced and
// smoothed regions, their gradients, the per-pixel terms, the smoothing kernels. They grow to
// the largest face seen and stay, so that in steady state the matcher allocates nothing itself
// (the OpenCV functions it calls, pyrDown, matchTemplate and the smoothing where OpenCV's filter
// does it, still allocate their own scratch). Results never depend on it. Thread-bound: one per
// thread and caller; never used by two calls at once.
class FaceMotionWorkspace {
 public:
  FaceMotionWorkspace();
  ~FaceMotionWorkspace();
  FaceMotionWorkspace(FaceMotionWorkspace&&) noexcept;
  FaceMotionWorkspace& operator=(FaceMotionWorkspace&&) noexcept;

  struct Buffers;  // defined in face_motion.cpp
  Buffers& buffers() { return *buffers_; }

 private:
  std::unique_ptr<Buffers> buffers_;
};

// One region of an image reduced to a matching level (not yet smoothed): what a match cuts its
// level images from. Matches that read the same image at the same level can share one (the
// right view's motion match and the vertical match both read the current right frame around
// the face): given one that holds the region it reads, a match cuts from it instead of reducing
// the image again, with the same result to the bit (a reduced pixel depends only on the pixels
// under it, but within 2 px of the region's border: shared only where the match reads nothing
// that close to the border of its own region). Thread-bound; keeps its memory from face to face.
class ReducedRegion {
 public:
  ReducedRegion();
  ~ReducedRegion();
  ReducedRegion(ReducedRegion&&) noexcept;
  ReducedRegion& operator=(ReducedRegion&&) noexcept;

  // Reduces the full resolution pixels `full_px` of `image` (CV_8UC1, its pixel coordinates;
  // outside it its border is replicated) to `level`, as a match at that level would. A match
  // given it must see those pixels unchanged.
  void Reduce(const cv::Mat& image, int level, const cv::Rect& full_px);
  void Clear();  // holds nothing

  struct Data;  // defined in face_motion.cpp
  const Data& data() const { return *data_; }

 private:
  std::unique_ptr<Data> data_;
};

// Matches the face in `box_prev` (px of `prev`) into `cur`; `shift_guess_px` is where it is
// expected to have moved (e.g. the last motion), the search covers max_shift_frac of the box
// around it. `prev` and `cur` are CV_8UC1 images in the same pixel coordinates (whole frames,
// or frames of which only the region around the face is filled). Deterministic; thread-safe
// (with a workspace: as the workspace). Without a workspace it uses a temporary one.
FaceMotion MatchFaceBetweenFrames(const cv::Mat& prev, const cv::Mat& cur,
                                  const cv::Rect2d& box_prev, const cv::Point2d& shift_guess_px,
                                  const FaceMotionOptions& options,
                                  FaceMotionWorkspace* workspace = nullptr);

// MatchFaceBetweenFrames without its coarse search: Gauss-Newton from `shift_guess_px`, for a
// guess good to about a pixel at the matching scale (a motion predicted from the last frames).
// It reads far less (RefineFootprint). kOk only if it converged with the whole patch inside what
// it read, at least min_zncc; otherwise the caller searches with MatchFaceBetweenFrames. Where
// both converge they agree to about 1e-3 px (their stopping test, from different starts; 2e-5
// px typical on the bench sessions). Thread-safety as above. `prev_reduced`, `cur_reduced`:
// reductions of `prev` and `cur` (ReducedRegion) it cuts from where they hold its level and
// region; the result is the same without them.
FaceMotion RefineFaceMotion(const cv::Mat& prev, const cv::Mat& cur, const cv::Rect2d& box_prev,
                            const cv::Point2d& shift_guess_px, const FaceMotionOptions& options,
                            FaceMotionWorkspace* workspace = nullptr,
                            const ReducedRegion* prev_reduced = nullptr,
                            const ReducedRegion* cur_reduced = nullptr);

// The full resolution pixels of `prev` and of `cur` that MatchFaceBetweenFrames reads for these
// arguments (before clipping to the image; outside it the border is replicated): a caller that
// fills only the region around a face fills these.
struct FaceMatchFootprint {
  cv::Rect prev, cur;
};
FaceMatchFootprint MatchFootprint(const cv::Rect2d& box_prev, const cv::Point2d& shift_guess_px,
                                  const FaceMotionOptions& options);
// The same for RefineFaceMotion (inside MatchFootprint's).
FaceMatchFootprint RefineFootprint(const cv::Rect2d& box_prev, const cv::Point2d& shift_guess_px,
                                   const FaceMotionOptions& options);

}  // namespace stereodist
