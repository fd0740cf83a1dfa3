// Disparity of one face, measured only inside the face region of a rectified pair (no
// full-frame disparity map), with an uncertainty estimated from the measurement itself.
//
// Method, per face:
//  1. Scale: the pair is area-downscaled by 2^k until the inner face region is at most
//     max_inner_width_px wide, so the cost per face is about constant and near faces are
//     not measured on more pixels than they need.
//  2. Coarse: ZNCC of the whole inner-face patch along the epipolar line over the disparity
//     range the depth range allows; rejects a face with no clear peak or one at the range end.
//  3. Dense: per-pixel ZNCC (gain/offset invariant) in a small window around the coarse
//     disparity, a left-right consistency check on the same cost volume, and a three-point
//     subpixel estimate; a robust (Tukey IRLS) quadratic surface fitted to these disparities
//     rejects outliers (background in the box corners, hair, occlusions, mismatches).
//  4. Refinement: Gauss-Newton over the whole inlier patch of a photometric model
//     L(x, y) = a * R(x - d(x, y), y) + b with d a quadratic surface: continuous parameters,
//     so no locking to integer disparities. The disparity of the face centre point is d(0, 0).
//  5. Uncertainty: a cluster-robust (block sandwich) covariance of d(0, 0), which accounts for
//     noise that is correlated between neighbouring pixels (JPEG blocks, smoothing), plus the
//     effect of the face centre's position uncertainty on a slanted face, plus a floor.
#pragma once

#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "stereodist/stereo/inner_patch.h"
#include "stereodist/stereo/rectifier.h"

namespace stereodist {

// The inner face measured: 0.56 x 0.64 of the box, centred at 0.56 of its height, at most
// 56 px wide at the measuring scale.
struct RoiDisparityOptions : InnerPatchOptions {
  RoiDisparityOptions() : InnerPatchOptions{0.56, 0.64, 0.56, 56} {}
  double center_y_frac = 0.5;       // height of the reported face centre point in the box
  int window_radius_px = 3;         // px; ZNCC window is (2r+1)^2 at the measuring scale
  double min_coarse_zncc = 0.3;     // whole-patch ZNCC below this: no match
  double min_zncc = 0.5;            // per-pixel matches below this ZNCC are rejected
  double min_texture_grey = 1.5;    // grey levels; windows with less std dev are rejected
  double lr_tolerance_px = 1.0;     // px at the measuring scale, left-right check
  double relief_frac = 0.12;        // dense search +- this fraction of the disparity
  int min_relief_px = 2;            // px at the measuring scale, dense search at least +- this
  double presmooth_sigma_px = 0.7;  // px at the measuring scale, Gaussian before matching
  int refine_iterations = 8;        // Gauss-Newton iterations (0 = dense estimate only)
  double min_valid_fraction = 0.2;  // fraction of inner pixels that must pass all checks
  double sigma_floor_px = 0.012;    // px (full resolution), smallest disparity sigma reported
  double center_sigma_frac = 0.02;  // face centre position uncertainty, fraction of box width

  bool IsValid(std::string* error) const;
};

enum class DisparityStatus {
  kOk,
  kOutsideImage,  // the face region (or its match) is mostly outside the image
  kOutOfRange,    // the best match is at an end of the disparity range: nearer/farther than allowed
  kNoMatch,       // no clear match along the epipolar line
  kNoTexture,     // too few pixels passed the texture, ZNCC and left-right checks
};

const char* DisparityStatusName(DisparityStatus status);

// The measurement of one face. Pixel quantities are at full resolution, rectified left image.
struct FaceDisparity {
  DisparityStatus status = DisparityStatus::kNoMatch;
  double disparity_px = 0.0;    // disparity of the face centre point
  double sigma_px = 0.0;        // its standard uncertainty (noise, centre position, floor)
  double noise_sigma_px = 0.0;  // the part from image noise (block sandwich covariance)
  cv::Point2d center_px;        // the face centre point (u, v) the disparity belongs to
  double slope_x = 0.0;         // disparity change per px along x at the centre
  double slope_y = 0.0;         // and along y
  double spread_px = 0.0;       // robust spread of the dense per-pixel disparities
  double zncc = 0.0;            // final normalised correlation of the matched patch (-1..1)
  double coarse_zncc = 0.0;     // whole-patch ZNCC peak
  double valid_fraction = 0.0;  // fraction of inner pixels that passed every check
  int samples = 0;              // pixels used by the refinement
  int level = 0;                // measuring scale: images downscaled by 2^level
  int iterations = 0;           // Gauss-Newton iterations run
  double confidence = 0.0;      // 0..1: zncc (clamped at 0) times sqrt(valid_fraction)
};

// The buffers the measurement reuses from face to face and pair to pair: the level images, the
// cost volume, the dense samples and the fits' scratch (its matrices are fixed-size, on the
// stack). They grow to the largest face seen and stay, so that in steady state the measurement
// allocates nothing itself (the OpenCV filters it calls, GaussianBlur and pyrDown, still allocate
// their own scratch). Results never depend on it. Thread-bound: one per thread
// (the pipeline owns one); it must not be used by two calls at once.
class RoiDisparityWorkspace {
 public:
  RoiDisparityWorkspace();
  ~RoiDisparityWorkspace();
  RoiDisparityWorkspace(RoiDisparityWorkspace&&) noexcept;
  RoiDisparityWorkspace& operator=(RoiDisparityWorkspace&&) noexcept;

  struct Buffers;  // defined in roi_disparity_stages.h (private to the module)
  Buffers& buffers() { return *buffers_; }

 private:
  std::unique_ptr<Buffers> buffers_;
};

// Measures the disparity of the face in `box` (rectified left px) with the disparity searched
// in [min_disparity_px, max_disparity_px]. Deterministic; thread-safe for distinct pairs.
// Runs the five stages below in order; each returns false (with out->status set) when the face
// cannot be measured. Without a workspace it uses a temporary one (allocating every call).
FaceDisparity MeasureFaceDisparity(const RectifiedPair& pair, const cv::Rect2d& box,
                                   double min_disparity_px, double max_disparity_px,
                                   const RoiDisparityOptions& options,
                                   RoiDisparityWorkspace* workspace = nullptr);

// --- The stages, visible to the benchmark and the tests. A `workspace` is used as
// MeasureFaceDisparity uses it (none: a temporary one).

// Where a face is measured: the measuring scale and the level-pixel rectangles of both views.
struct FaceRegionPlan {
  int level = 0;        // images downscaled by 2^level
  int scale = 1;        // 2^level
  int level_width = 0;  // image size at the level, px
  int level_height = 0;
  cv::Point2d center_px;     // face centre point, full resolution
  double ucl = 0, vcl = 0;   // face centre point, level px
  double hw = 0, hh = 0;     // half width / height of the inner face, level px
  int x0 = 0, x1 = 0;        // inner face columns [x0, x1], level px
  int y0 = 0, y1 = 0;        // inner face rows [y0, y1], level px
  int dlo_c = 0, dhi_c = 0;  // whole-patch disparity search range, level px
  int rmax = 0;              // largest dense relief, level px
  cv::Rect left_roi;         // level px of the left view fetched
  cv::Rect right_roi;        // level px of the right view fetched
  int rows() const { return y1 - y0 + 1; }
  int cols() const { return x1 - x0 + 1; }
};

// A float image covering a rectangle of level coordinates.
struct LevelImage {
  cv::Mat img;  // CV_32F
  int x0 = 0;   // level coordinates of img(0, 0)
  int y0 = 0;
  const float* Row(int y) const { return img.ptr<float>(y - y0) - x0; }
};

// A dense per-pixel disparity (level px) at level pixel (x, y).
struct DenseSample {
  int x = 0, y = 0;       // level coordinates
  double xn = 0, yn = 0;  // normalised offsets from the face centre
  double d = 0;           // subpixel disparity, level px
};

// Stage 1, scale: the measuring level and the regions for a face in `box` of an image of
// `size`. kOutsideImage when too little of the face (or its match) is inside.
bool PlanFaceRegion(cv::Size size, const cv::Rect2d& box, double min_disparity_px,
                    double max_disparity_px, const RoiDisparityOptions& options,
                    FaceRegionPlan* plan, FaceDisparity* out);

// The rectified px of `side` that MeasureFaceDisparity reads for a face planned as `plan`
// (before clipping to the image): FetchLevel's padded regions at the plan's level and, when it
// downscales, the refinement's full-resolution regions for any coarse disparity the plan allows.
// A caller that provides only part of a view (a partial decode, a shifted copy) provides these.
cv::Rect MeasuredRegion(const FaceRegionPlan& plan, Side side, const RoiDisparityOptions& options);

// Level-`level` pixels `lroi` (level coordinates) of one side: rectified, pyrDown-ed `level`
// times and smoothed with a Gaussian of `sigma` level px. Level pixel X is centred on
// full-resolution pixel X * 2^level.
LevelImage FetchLevel(const RectifiedPair& pair, Side side, int level, const cv::Rect& lroi,
                      double sigma);

// Stage 2, coarse: ZNCC of the whole inner patch along the epipolar line. Sets *dc (level px)
// and out->coarse_zncc; kNoMatch, kOutOfRange or kNoTexture when there is no clear peak.
bool CoarseFaceMatch(const FaceRegionPlan& plan, const LevelImage& left, const LevelImage& right,
                     const RoiDisparityOptions& options, double* dc, FaceDisparity* out,
                     RoiDisparityWorkspace* workspace = nullptr);

// Stage 3, dense: per-pixel ZNCC in a window around the coarse disparity `dc`, left-right
// checked, subpixel. Sets out->valid_fraction; kNoTexture when too few pixels pass. *rel gets
// the relief searched (level px).
bool DenseFaceDisparities(const FaceRegionPlan& plan, const LevelImage& left,
                          const LevelImage& right, double dc, const RoiDisparityOptions& options,
                          std::vector<DenseSample>* samples, int* rel, FaceDisparity* out,
                          RoiDisparityWorkspace* workspace = nullptr);

// Tukey-IRLS fit of a disparity surface with `nb` (3 or 6) basis functions (1, x, y, x^2,
// xy, y^2 of the normalised offsets) to dense samples: the coefficients (level px); *scale is
// the robust residual scale, *inlier the final inlier flags.
std::vector<double> RobustSurfaceFit(const std::vector<DenseSample>& samples, int nb, double* scale,
                                     std::vector<char>* inlier);

// Stages 4 and 5, refinement and uncertainty: Gauss-Newton of the photometric model over the
// inlier pixels at full resolution from the dense surface `coef` (level px), then the
// cluster-robust covariance. Fills disparity, sigmas, slopes, zncc, samples, iterations and
// confidence; kNoTexture when too few pixels remain.
bool RefineFaceDisparity(const RectifiedPair& pair, const cv::Rect2d& box,
                         const FaceRegionPlan& plan, const LevelImage& left,
                         const LevelImage& right, const std::vector<DenseSample>& samples,
                         const std::vector<char>& inlier, const std::vector<double>& coef, int nb,
                         int rel, double dc, double dense_scale, const RoiDisparityOptions& options,
                         FaceDisparity* out, RoiDisparityWorkspace* workspace = nullptr);

}  // namespace stereodist
