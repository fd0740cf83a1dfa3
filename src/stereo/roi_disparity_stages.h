// Private to module stereo: what the files of the face disparity measurement share. Each file is
// a stage of roi_disparity.h (roi_disparity_plan.cpp: scale; _coarse; _dense, with the surface
// fit; _refine: refinement and uncertainty) and roi_disparity.cpp runs them: the workspace's
// buffers, the disparity surface's basis and fit types, and the entry points the stages share.
#pragma once

#include <Eigen/Dense>
#include <algorithm>
#include <vector>

#include "image_buffer.h"
#include "stereodist/stereo/roi_disparity.h"

namespace stereodist {

namespace roi {

// Unrolls the next loop (its trip count is a template constant below): -O2 does not, and the
// loops over the 3 to 8 parameters are most of the surface fit's and the refinement's cost. By
// 8, as GCC's: clang's bare "unroll" asks for a full unroll, which a loop with a run-time trip
// count (the template's 0 case) cannot have, and clang warns of it.
#if defined(__clang__)
#define STEREODIST_UNROLL _Pragma("unroll 8")
#elif defined(__GNUC__)
#define STEREODIST_UNROLL _Pragma("GCC unroll 8")
#else
#define STEREODIST_UNROLL
#endif

constexpr int kMaxBasis = 6;
constexpr int kMaxParams = kMaxBasis + 2;  // the surface, gain and offset

// Dynamic sizes with fixed maxima: the same arithmetic as Eigen::MatrixXd, on the stack.
using SurfaceVec = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxBasis, 1>;
using SurfaceMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxBasis, kMaxBasis>;
using ParamVec = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxParams, 1>;
using ParamMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxParams, kMaxParams>;

// A refinement pixel: full-resolution coordinates, basis at its normalised offsets, left value.
struct RefinePixel {
  int x, y;
  double phi[kMaxBasis];
  float l;
};

// One level image's buffers: the rectified region, the float image and its reductions; `grey`
// is the rectified grey region (full-resolution px `grey_rect`) of the last fetch, over
// `region` (or memory of its own for colour frames), empty when that fetch cut it from another.
struct FetchBuffers {
  ImageBuffer region, a, b;
  cv::Mat grey;
  cv::Rect grey_rect;
};

// Scratch of BoxSums: the rows' sums (r zero rows above and below) and the running column sums.
struct BoxScratch {
  std::vector<double> rows, sum;
};

// Basis of the disparity surface: 1, x, y, x^2, xy, y^2.
inline void Basis(double xn, double yn, double* phi) {
  phi[0] = 1.0;
  phi[1] = xn;
  phi[2] = yn;
  phi[3] = xn * xn;
  phi[4] = xn * yn;
  phi[5] = yn * yn;
}

// Vertex of the parabola through (-1, a), (0, b), (1, c); 0 if not a maximum.
inline double ParabolaPeak(double a, double b, double c) {
  const double denom = a - 2.0 * b + c;
  if (denom >= 0.0) return 0.0;
  return std::clamp(0.5 * (a - c) / denom, -0.5, 0.5);
}

}  // namespace roi

struct RoiDisparityWorkspace::Buffers {
  roi::FetchBuffers fetch[4];  // left and right at the plan's level, then at full resolution
  ImageBuffer coarse;          // whole-patch ZNCC along the epipolar line
  std::vector<float> coarse_tmpl, coarse_row;  // its zero-mean template, a strip row
  std::vector<double> coarse_sums;             // its window sums (three per shift)
  ImageBuffer lz, rz, sq, sl, sll, sr, srr, prod, slr, vol, lvar, rvar;  // dense stage
  std::vector<int> row_best;  // dense stage: a row's best disparities
  std::vector<float> row_bv;  // and their ZNCC
  roi::BoxScratch box;
  std::vector<DenseSample> samples;
  std::vector<char> inlier;
  std::vector<double> coef, weights, abs_res;  // surface fit
  std::vector<double> abs_photo;               // refinement: the absolute photometric residuals
  std::vector<double> select;                  // the medians' working memory
  std::vector<double> phis;                    // surface fit: each sample's basis
  std::vector<roi::RefinePixel> pix;
  std::vector<double> res, wts;
  std::vector<double> rvs, gvs;  // refinement: the right image and its slope at each pixel
  std::vector<char> used, block_used;
  std::vector<roi::ParamVec> block_grad;
};

namespace roi {

// Stage 1 (roi_disparity_plan.cpp).

// FetchLevel into `fb`: the image is a part of fb's memory, valid until fb is used again. With
// `from` (an earlier fetch of the same side and pair) the rectified pixels are cut from its grey
// region when that holds them: Region gives every pixel the same value whatever rectangle it is
// asked for (the image border replicated), so this rectifies nothing twice and changes no bit.
LevelImage FetchLevelInto(const RectifiedPair& pair, Side side, int level, const cv::Rect& lroi,
                          double sigma, FetchBuffers* fb, const FetchBuffers* from = nullptr);

// The refinement's full-resolution regions (before FetchLevel's padding) for coarse disparity
// `dci` and relief `rel` (level px).
cv::Rect RefineLeftRect(const FaceRegionPlan& p);
cv::Rect RefineRightRect(const FaceRegionPlan& p, int dci, int rel);

// Stage 3 (roi_disparity_dense.cpp).

// Tukey-IRLS fit of the surface to dense disparities. Returns the coefficients; `scale` gets
// the robust residual scale, `inlier` the final inlier flags.
SurfaceVec RobustSurfaceFitEigen(const std::vector<DenseSample>& samples, int nb, double* scale,
                                 std::vector<char>* inlier, RoiDisparityWorkspace::Buffers& ws);

// Stages 4 and 5 (roi_disparity_refine.cpp).

// RefineFaceDisparity; `levels_fetched`: lim and rim were fetched into the workspace's
// fetch[0] and fetch[1] (by MeasureFaceDisparity, for this pair), whose rectified regions the
// full-resolution fetches then cut from.
bool Refine(const RectifiedPair& pair, const cv::Rect2d& box, const FaceRegionPlan& p,
            const LevelImage& lim, const LevelImage& rim, const std::vector<DenseSample>& samples,
            const std::vector<char>& inlier, const std::vector<double>& coef, int nb, int rel,
            double dc, double dense_scale, const RoiDisparityOptions& o, FaceDisparity* out,
            RoiDisparityWorkspace* workspace, bool levels_fetched);

}  // namespace roi

}  // namespace stereodist
