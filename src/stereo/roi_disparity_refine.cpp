// Stages 4 and 5 of the face disparity measurement, refinement and uncertainty: Gauss-Newton of
// the photometric model at full resolution, then the cluster-robust covariance.
#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "huber_weight.h"
#include "roi_disparity_stages.h"
#include "stereodist/stereo/order_statistic.h"
#include "stereodist/stereo/roi_disparity.h"
#include "stereodist/stereo/simd.h"

namespace stereodist {

namespace {

using roi::kMaxParams;
using roi::ParamMat;
using roi::ParamVec;
using roi::RefinePixel;

// The lower triangle of `h` += w v v^T, h column-major with kMaxParams rows a column, formed as
// Eigen's rankUpdate forms it (column a: (w v(a)) v(b) added for b >= a), so the sums are the
// same, without its set-up per call. NP as a constant unrolls the loops; 0: `np`. With SSE2 two
// rows at a time from the even row at or above the diagonal (`simd`, UseSimd() read once by the
// caller): the element above it of an odd column is formed too and never read; `v` must hold
// kMaxParams values.
template <int NP>
void AddLowerOuter(double w, const double* v, int np, [[maybe_unused]] bool simd, double* h) {
  const int n = NP > 0 ? NP : np;
  STEREODIST_UNROLL
  for (int a = 0; a < n; ++a) {
    const double t = w * v[a];
    double* col = h + static_cast<ptrdiff_t>(a) * kMaxParams;
#if defined(__SSE2__)
    if (NP > 0 && simd) {
      const __m128d tv = _mm_set1_pd(t);
      STEREODIST_UNROLL
      for (int b = a & ~1; b < n; b += 2) {
        _mm_storeu_pd(col + b,
                      _mm_add_pd(_mm_loadu_pd(col + b), _mm_mul_pd(tv, _mm_loadu_pd(v + b))));
      }
      continue;
    }
#endif
    STEREODIST_UNROLL
    for (int b = a; b < n; ++b) col[b] += t * v[b];
  }
}

// Sum of c[a] phi[a] over the NB (0: `nb`) basis functions, term by term from 0; a constant NB
// unrolls the loop.
template <int NB>
inline double SurfaceAt(const double* c, const double* phi, int nb) {
  const int count = NB > 0 ? NB : nb;
  double d = 0.0;
  STEREODIST_UNROLL
  for (int a = 0; a < count; ++a) d += c[a] * phi[a];
  return d;
}

// out[a] = k phi[a] for the NB (0: `nb`) basis functions.
template <int NB>
inline void ScaledBasis(double k, const double* phi, int nb, double* out) {
  const int count = NB > 0 ? NB : nb;
  STEREODIST_UNROLL
  for (int a = 0; a < count; ++a) out[a] = k * phi[a];
}

// The refinement's images at full resolution (sampled every 2^level px): the downscaled images
// alias a little, and aliased texture does not move with the disparity, which biases a subpixel
// estimate by a few hundredths of a pixel. Smoothing grows with the stride so that every pixel
// still counts. At level 0 the level images are these. `levels_fetched`: see Refine.
void FetchFullResolution(const RectifiedPair& pair, const FaceRegionPlan& p, int rel, double dc,
                         const RoiDisparityOptions& o, bool levels_fetched,
                         RoiDisparityWorkspace::Buffers& ws, LevelImage* lfull, LevelImage* rfull) {
  const int s = p.scale;
  if (s <= 1) return;
  const int dci = static_cast<int>(std::lround(dc));
  const double sigma_full = o.presmooth_sigma_px * s;
  // Cut from the rectified regions the level images were made of (they hold these: their
  // padding at the level is the wider, as MeasuredRegion shows), rectified once.
  *lfull = roi::FetchLevelInto(pair, Side::kLeft, 0, roi::RefineLeftRect(p), sigma_full,
                               &ws.fetch[2], levels_fetched ? &ws.fetch[0] : nullptr);
  *rfull = roi::FetchLevelInto(pair, Side::kRight, 0, roi::RefineRightRect(p, dci, rel), sigma_full,
                               &ws.fetch[3], levels_fetched ? &ws.fetch[1] : nullptr);
}

// The inlier samples as refinement pixels at full resolution (scale `s`), with their left values.
void CollectRefinePixels(const std::vector<DenseSample>& samples, const std::vector<char>& inlier,
                         int s, const LevelImage& lfull, std::vector<RefinePixel>* pix_out) {
  std::vector<RefinePixel>& pix = *pix_out;
  pix.clear();
  pix.reserve(samples.size());
  for (size_t i = 0; i < samples.size(); ++i) {
    if (!inlier[i]) continue;
    RefinePixel p;
    p.x = samples[i].x * s;
    p.y = samples[i].y * s;
    roi::Basis(samples[i].xn, samples[i].yn, p.phi);
    p.l = lfull.Row(p.y)[p.x];
    pix.push_back(p);
  }
}

// Samples the right image at x - d(x, y) with Catmull-Rom cubic interpolation, and the
// interpolant's exact derivative, so Gauss-Newton works on one consistent model. Linear
// interpolation would blur by an amount that depends on the fractional disparity (t(1-t)),
// which biases the estimate by a few hundredths of a pixel.
struct RightSampler {
  const LevelImage& rfull;
  int nb;     // basis functions of the disparity surface
  int rcols;  // rfull's columns

  // False where x - d(x, y) has no four pixels around it.
  bool operator()(const RefinePixel& p, const ParamVec& prm, double* rv, double* gv) const {
    const double* c = prm.data();
    const double d = nb == 6   ? SurfaceAt<6>(c, p.phi, nb)
                     : nb == 3 ? SurfaceAt<3>(c, p.phi, nb)
                               : SurfaceAt<0>(c, p.phi, nb);
    const double xr = p.x - d - rfull.x0;
    // floor(xr) in [1, rcols - 3], tested on xr itself (NaN fails), then truncated: the same
    // pixels as std::floor, without its libm call (x86-64's baseline has no rounding insn).
    if (!(xr >= 1.0 && xr < rcols - 2)) return false;
    const int i1 = static_cast<int>(xr);
    const double t = xr - i1;
    const float* q = rfull.img.ptr<float>(p.y - rfull.y0) + i1;
    const double p0 = q[-1], p1 = q[0], p2 = q[1], p3 = q[2];
    const double c1 = p2 - p0;
    const double c2 = 2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3;
    const double c3 = -p0 + 3.0 * p1 - 3.0 * p2 + p3;
    *rv = p1 + 0.5 * t * (c1 + t * (c2 + t * c3));
    *gv = 0.5 * (c1 + t * (2.0 * c2 + 3.0 * t * c3));
    return true;
  }
};

// The starting parameters: the dense surface `coef` (level px) at full resolution, and the
// photometric gain and offset that best map the right values onto the left ones there.
ParamVec StartingParams(const std::vector<RefinePixel>& pix, const std::vector<double>& coef,
                        int nb, int s, const RightSampler& sample_right) {
  ParamVec param(nb + 2);
  for (int a = 0; a < nb; ++a) param(a) = coef[static_cast<size_t>(a)] * s;
  param(nb) = 1.0;
  param(nb + 1) = 0.0;
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  int cnt = 0;
  for (const RefinePixel& p : pix) {
    double rv = 0.0, gv = 0.0;
    if (!sample_right(p, param, &rv, &gv)) continue;
    sx += rv;
    sy += p.l;
    sxx += rv * rv;
    sxy += rv * p.l;
    ++cnt;
  }
  if (cnt > 2) {
    const double var = sxx - sx * sx / cnt;
    if (var > 1e-6) {
      param(nb) = (sxy - sx * sy / cnt) / var;
      param(nb + 1) = (sy - param(nb) * sx) / cnt;
    }
  }
  return param;
}

// The Huber-weighted Gauss-Newton normal equations of the photometric model over the pixels.
// Each Accumulate samples the right image once for its parameters and leaves, per pixel, whether
// it was used, the right value and slope, the residual and the weight in the workspace (the
// covariance reads them after the last one).
class PhotometricNormals {
 public:
  PhotometricNormals(RoiDisparityWorkspace::Buffers& ws, const RightSampler& sample_right, int nb,
                     bool simd)
      : ws_(ws), sample_right_(sample_right), nb_(nb), simd_(simd) {
    const size_t n = ws.pix.size();
    ws.res.assign(n, 0.0);
    ws.wts.assign(n, 0.0);
    ws.used.assign(n, 0);
    ws.rvs.assign(n, 0.0);
    ws.gvs.assign(n, 0.0);
  }

  // The lower-and-upper Hessian `h` and gradient `g` at `prm`.
  void Accumulate(const ParamVec& prm, ParamMat* h, ParamVec* g) {
    RoiDisparityWorkspace::Buffers& ws = ws_;
    const int nb = nb_, np = nb + 2;
    const bool simd = simd_;
    const std::vector<RefinePixel>& pix = ws.pix;
    std::vector<double>& res = ws.res;
    std::vector<double>& wts = ws.wts;
    std::vector<char>& used = ws.used;
    std::vector<double>& rvs = ws.rvs;
    std::vector<double>& gvs = ws.gvs;
    std::vector<double>& absr = ws.abs_photo;
    absr.clear();
    absr.reserve(pix.size());
    for (size_t i = 0; i < pix.size(); ++i) {
      used[i] = sample_right_(pix[i], prm, &rvs[i], &gvs[i]);
      if (!used[i]) continue;
      res[i] = prm(nb) * rvs[i] + prm(nb + 1) - pix[i].l;
      absr.push_back(std::abs(res[i]));
    }
    // Robust photometric residual scale (grey levels).
    const double res_scale = std::max(1.4826 * Median(absr.data(), absr.size(), &ws.select), 0.05);
    const double k = 2.0 * res_scale;  // Huber
    // Sums of their own, from 0 in pixel order (Eigen's h and g may alias anything as far as the
    // compiler knows); h's rows padded to kMaxParams, the Jacobian's unused tail 0.
    alignas(16) double hl[kMaxParams * kMaxParams] = {};
    alignas(16) double gl[kMaxParams] = {};
    alignas(16) double jac[kMaxParams] = {};
    const double neg_gain = -prm(nb);
    for (size_t i = 0; i < pix.size(); ++i) {
      if (!used[i]) continue;
      const double rv = rvs[i], gv = gvs[i];
      wts[i] = HuberWeight(std::abs(res[i]), k, simd);
      const double dj = neg_gain * gv;  // -a R'(x - d): the model's slope in d
#if defined(__SSE2__)
      // Stored by pairs, as AddLowerOuter loads it: a pair loaded from two separate stores
      // waits for them to retire (no store forwarding). The same products.
      if (simd && (nb == 6 || nb == 3)) {
        const __m128d djv = _mm_set1_pd(dj);
        _mm_store_pd(jac, _mm_mul_pd(djv, _mm_loadu_pd(pix[i].phi)));
        if (nb == 6) {
          _mm_store_pd(jac + 2, _mm_mul_pd(djv, _mm_loadu_pd(pix[i].phi + 2)));
          _mm_store_pd(jac + 4, _mm_mul_pd(djv, _mm_loadu_pd(pix[i].phi + 4)));
          _mm_store_pd(jac + 6, _mm_set_pd(1.0, rv));
        } else {
          _mm_store_pd(jac + 2, _mm_set_pd(rv, dj * pix[i].phi[2]));
          _mm_store_pd(jac + 4, _mm_set_pd(0.0, 1.0));
        }
      } else
#endif
      {
        if (nb == 6) {
          ScaledBasis<6>(dj, pix[i].phi, nb, jac);
        } else if (nb == 3) {
          ScaledBasis<3>(dj, pix[i].phi, nb, jac);
        } else {
          ScaledBasis<0>(dj, pix[i].phi, nb, jac);
        }
        jac[nb] = rv;
        jac[nb + 1] = 1.0;
      }
      if (np == 8) {
        AddLowerOuter<8>(wts[i], jac, np, simd, hl);
      } else if (np == 5) {
        AddLowerOuter<5>(wts[i], jac, np, simd, hl);
      } else {
        AddLowerOuter<0>(wts[i], jac, np, simd, hl);
      }
      const double wr = wts[i] * res[i];
      STEREODIST_UNROLL
      for (int a = 0; a < kMaxParams; ++a) gl[a] += wr * jac[a];
    }
    h->resize(np, np);
    g->resize(np);
    for (int a = 0; a < np; ++a) {
      (*g)(a) = gl[a];
      for (int b = 0; b < np; ++b) (*h)(b, a) = b >= a ? hl[a * kMaxParams + b] : 0.0;
    }
    const ParamMat full = h->selfadjointView<Eigen::Lower>();
    *h = full;
  }

 private:
  RoiDisparityWorkspace::Buffers& ws_;
  const RightSampler& sample_right_;
  const int nb_;
  const bool simd_;
};

// Gauss-Newton from `dense_param` into *param (*hess and *grad: the last accumulate's); true when
// it refined, false when it ran no step or walked away from the dense estimate (`dense_scale`:
// its robust spread, level px), which has lost the match. Sets out->iterations.
bool GaussNewton(PhotometricNormals& normals, const ParamVec& dense_param, size_t n_pixels, int nb,
                 int s, double dense_scale, const RoiDisparityOptions& o, ParamVec* param,
                 ParamMat* hess, ParamVec* grad, FaceDisparity* out) {
  bool refined = false;
  for (int it = 0; it < o.refine_iterations && n_pixels >= 12; ++it) {
    normals.Accumulate(*param, hess, grad);
    ParamMat damped = *hess;
    damped.diagonal() *= 1.0 + 1e-6;
    const ParamVec step = damped.ldlt().solve(-*grad);
    if (!step.allFinite()) break;
    *param += step;
    out->iterations = it + 1;
    refined = true;
    if (std::abs((*param)(0) - dense_param(0)) > s * std::max(1.0, 3.0 * dense_scale) ||
        !((*param)(nb) > 0.2 && (*param)(nb) < 5.0)) {
      refined = false;
      break;
    }
    if (std::abs(step(0)) < 1e-4) break;
  }
  return refined;
}

// Sums over the used pixels of the left value l and the modelled one m = a R + b, for their
// normalised correlation.
struct MatchSums {
  int n = 0;
  double l = 0, m = 0, ll = 0, mm = 0, lm = 0;

  double Zncc() const {
    const double nu = static_cast<double>(n);
    const double vl = ll - l * l / nu, vr = mm - m * m / nu;
    return vl > 0 && vr > 0 ? (lm - l * m / nu) / std::sqrt(vl * vr) : 0.0;
  }
};

// Each block's weighted gradient (ws.block_grad, ws.block_used) at `param` from the last
// accumulate's samples, and the match's sums. Residuals are summed over blocks of pixels so that
// noise correlated inside a block (smoothing, JPEG 8x8 blocks, interpolation) is accounted for.
// The blocks tile the inner face from its corner; summed in row-major order, as a map keyed by
// (row, column) would.
MatchSums BlockGradients(const FaceRegionPlan& p, const ParamVec& param, int nb,
                         RoiDisparityWorkspace::Buffers& ws) {
  const int s = p.scale, np = nb + 2;
  const int block = std::max(8, 4 * s);  // full-resolution px
  const int block_cols = (p.x1 - p.x0) * s / block + 1, block_rows = (p.y1 - p.y0) * s / block + 1;
  ws.block_grad.assign(static_cast<size_t>(block_rows * block_cols), ParamVec::Zero(np));
  ws.block_used.assign(static_cast<size_t>(block_rows * block_cols), 0);
  const std::vector<RefinePixel>& pix = ws.pix;
  ParamVec jac(np);
  MatchSums sums;
  for (size_t i = 0; i < pix.size(); ++i) {
    if (!ws.used[i]) continue;
    const double rv = ws.rvs[i], gv = ws.gvs[i];  // accumulate(param, ...) just sampled them
    for (int a = 0; a < nb; ++a) jac(a) = -param(nb) * gv * pix[i].phi[a];
    jac(nb) = rv;
    jac(nb + 1) = 1.0;
    const size_t b = static_cast<size_t>(((pix[i].y - p.y0 * s) / block) * block_cols +
                                         (pix[i].x - p.x0 * s) / block);
    ws.block_used[b] = 1;
    ws.block_grad[b] += ws.wts[i] * ws.res[i] * jac;
    ++sums.n;
    const double w = param(nb) * rv + param(nb + 1);
    sums.l += pix[i].l;
    sums.m += w;
    sums.ll += pix[i].l * pix[i].l;
    sums.mm += w * w;
    sums.lm += pix[i].l * w;
  }
  return sums;
}

// The cluster-robust (block sandwich) variance of the disparity parameter from the blocks'
// gradients and the Hessian `hess`.
double BlockSandwichVariance(const ParamMat& hess, int np,
                             const RoiDisparityWorkspace::Buffers& ws) {
  ParamMat meat = ParamMat::Zero(np, np);
  int blocks_used = 0;
  for (size_t b = 0; b < ws.block_grad.size(); ++b) {
    if (!ws.block_used[b]) continue;
    meat += ws.block_grad[b] * ws.block_grad[b].transpose();
    ++blocks_used;
  }
  const double nblocks = static_cast<double>(blocks_used);
  const double correction = nblocks > 1 ? nblocks / (nblocks - 1) : 1.0;
  const ParamMat hinv = hess.ldlt().solve(ParamMat::Identity(np, np));
  const ParamMat cov = correction * hinv * meat * hinv;
  return cov(0, 0);
}

// The result from the final parameters and the disparity's noise variance `var_d`: the
// disparity and slopes at the face centre, the sigma with the centre's position uncertainty and
// the floor added, the correlation and the confidence.
void ReportRefinement(const cv::Rect2d& box, const FaceRegionPlan& p, const ParamVec& param,
                      double var_d, const MatchSums& sums, const RoiDisparityOptions& o,
                      FaceDisparity* out) {
  const int s = p.scale;
  out->noise_sigma_px = std::sqrt(std::max(var_d, 0.0));
  out->disparity_px = param(0);
  out->slope_x = param(1) / (p.hw * s);
  out->slope_y = param(2) / (p.hh * s);
  const double center_sigma = o.center_sigma_frac * box.width;
  const double sigma_center = center_sigma * std::hypot(out->slope_x, out->slope_y);
  out->sigma_px = std::sqrt(out->noise_sigma_px * out->noise_sigma_px +
                            sigma_center * sigma_center + o.sigma_floor_px * o.sigma_floor_px);
  out->zncc = sums.Zncc();
  out->confidence = std::clamp(out->zncc, 0.0, 1.0) * std::sqrt(out->valid_fraction);
  out->status = DisparityStatus::kOk;
}

}  // namespace

namespace roi {

bool Refine(const RectifiedPair& pair, const cv::Rect2d& box, const FaceRegionPlan& p,
            const LevelImage& lim, const LevelImage& rim, const std::vector<DenseSample>& samples,
            const std::vector<char>& inlier, const std::vector<double>& coef, int nb, int rel,
            double dc, double dense_scale, const RoiDisparityOptions& o, FaceDisparity* out,
            RoiDisparityWorkspace* workspace, bool levels_fetched) {
  std::unique_ptr<RoiDisparityWorkspace> temporary;
  if (workspace == nullptr)
    workspace = (temporary = std::make_unique<RoiDisparityWorkspace>()).get();
  RoiDisparityWorkspace::Buffers& ws = workspace->buffers();
  // Gauss-Newton on L = a R(x - d(x, y)) + b over the inlier pixels, at full resolution.
  const int s = p.scale, np = nb + 2;
  LevelImage lfull = lim, rfull = rim;
  FetchFullResolution(pair, p, rel, dc, o, levels_fetched, ws, &lfull, &rfull);
  CollectRefinePixels(samples, inlier, s, lfull, &ws.pix);
  const RightSampler sample_right{rfull, nb, rfull.img.cols};
  ParamVec param = StartingParams(ws.pix, coef, nb, s, sample_right);
  const ParamVec dense_param = param;
  PhotometricNormals normals(ws, sample_right, nb, UseSimd());
  ParamMat hess(np, np);
  ParamVec grad_vec(np);
  const bool refined = GaussNewton(normals, dense_param, ws.pix.size(), nb, s, dense_scale, o,
                                   &param, &hess, &grad_vec, out);
  if (!refined) param = dense_param;
  normals.Accumulate(param, &hess, &grad_vec);

  const MatchSums sums = BlockGradients(p, param, nb, ws);
  out->samples = sums.n;
  if (sums.n < 12) {
    out->status = DisparityStatus::kNoTexture;
    return false;
  }
  double var_d = BlockSandwichVariance(hess, np, ws);
  if (!refined) {
    var_d = std::max(var_d, dense_scale * dense_scale * s * s / static_cast<double>(sums.n));
  }
  ReportRefinement(box, p, param, var_d, sums, o, out);
  return true;
}

}  // namespace roi

bool RefineFaceDisparity(const RectifiedPair& pair, const cv::Rect2d& box, const FaceRegionPlan& p,
                         const LevelImage& lim, const LevelImage& rim,
                         const std::vector<DenseSample>& samples, const std::vector<char>& inlier,
                         const std::vector<double>& coef, int nb, int rel, double dc,
                         double dense_scale, const RoiDisparityOptions& o, FaceDisparity* out,
                         RoiDisparityWorkspace* workspace) {
  return roi::Refine(pair, box, p, lim, rim, samples, inlier, coef, nb, rel, dc, dense_scale, o,
                     out, workspace, false);
}

}  // namespace stereodist
