// Stage 3 of the face disparity measurement, dense: per-pixel ZNCC around the coarse
// disparity, left-right checked and subpixel, and the robust surface fitted to it.
#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "roi_disparity_stages.h"
#include "stereodist/stereo/order_statistic.h"
#include "stereodist/stereo/roi_disparity.h"
#include "stereodist/stereo/simd.h"

namespace stereodist {

namespace {

using roi::BoxScratch;
using roi::kMaxBasis;
using roi::ParabolaPeak;

// Unnormalised box sums over (2r+1)^2 windows of `src` (CV_32F) into `dst` (its size, CV_32F),
// zero outside `src`; valid where the window is inside. Bit for bit what
// cv::boxFilter(src, dst, CV_32F, (2r+1)^2, centre, false, BORDER_CONSTANT) gives, computed as it
// does for float (OpenCV 4.6's RowSum and ColumnSum: row sums, then running column sums, in
// double and in the same order), without its filter engine's allocations per call.
void BoxSums(const cv::Mat& src, int r, const cv::Mat& dst, BoxScratch* scratch) {
  const int h = src.rows, w = src.cols, k = 2 * r + 1;
  const size_t ws = static_cast<size_t>(w);
  std::vector<double>& rows = scratch->rows;
  if (rows.size() < static_cast<size_t>(h + 2 * r) * ws)
    rows.resize(static_cast<size_t>(h + 2 * r) * ws);
  double* const sums = rows.data();
  std::fill(sums, sums + static_cast<size_t>(r) * ws, 0.0);
  std::fill(sums + static_cast<size_t>(h + r) * ws, sums + static_cast<size_t>(h + 2 * r) * ws,
            0.0);
  for (int y = 0; y < h; ++y) {
    const float* in = src.ptr<float>(y);
    double* d = sums + static_cast<size_t>(y + r) * ws;
    // The row padded with r zeros on each side, as OpenCV's border makes it.
    auto at = [&](int j) {
      const int x = j - r;
      return x >= 0 && x < w ? static_cast<double>(in[x]) : 0.0;
    };
    if (k == 3) {
      for (int i = 0; i < w; ++i) d[i] = at(i) + at(i + 1) + at(i + 2);
    } else if (k == 5) {
      for (int i = 0; i < w; ++i) d[i] = at(i) + at(i + 1) + at(i + 2) + at(i + 3) + at(i + 4);
    } else if (w < 2 * k) {
      double acc = 0;
      for (int i = 0; i < k; ++i) acc += at(i);
      d[0] = acc;
      for (int i = 0; i + 1 < w; ++i) {
        acc += at(i + k) - at(i);
        d[i + 1] = acc;
      }
    } else {  // the same running sum, its zero terms written out
      double acc = 0;
      for (int i = 0; i < r; ++i) acc += 0.0;
      for (int i = 0; i <= r; ++i) acc += static_cast<double>(in[i]);
      d[0] = acc;
      int i = 0;
      for (; i < r; ++i) {
        acc += static_cast<double>(in[i + r + 1]) - 0.0;
        d[i + 1] = acc;
      }
      for (; i + r + 1 < w; ++i) {
        acc += static_cast<double>(in[i + r + 1]) - static_cast<double>(in[i - r]);
        d[i + 1] = acc;
      }
      for (; i + 1 < w; ++i) {
        acc += 0.0 - static_cast<double>(in[i - r]);
        d[i + 1] = acc;
      }
    }
  }
  std::vector<double>& sum_v = scratch->sum;
  sum_v.assign(ws, 0.0);
  double* const sum = sum_v.data();
  for (int j = 0; j < k - 1; ++j) {
    const double* rj = sums + static_cast<size_t>(j) * ws;
    for (int x = 0; x < w; ++x) sum[x] += rj[x];
  }
  for (int y = 0; y < h; ++y) {
    const double* add = sums + static_cast<size_t>(y + k - 1) * ws;
    const double* sub = sums + static_cast<size_t>(y) * ws;
    float* out = const_cast<float*>(dst.ptr<float>(y));
    int x = 0;
#if defined(__SSE2__)
    // Two columns at a time: the same IEEE additions, subtractions and rounding to float.
    for (const bool simd = UseSimd(); simd && x + 2 <= w; x += 2) {
      const __m128d s0 = _mm_add_pd(_mm_loadu_pd(sum + x), _mm_loadu_pd(add + x));
      _mm_storel_pi(reinterpret_cast<__m64*>(out + x), _mm_cvtpd_ps(s0));
      _mm_storeu_pd(sum + x, _mm_sub_pd(s0, _mm_loadu_pd(sub + x)));
    }
#endif
    for (; x < w; ++x) {
      const double s0 = sum[x] + add[x];
      out[x] = static_cast<float>(s0);
      sum[x] = s0 - sub[x];
    }
  }
}

// The dense stage's cost volume for one coarse disparity: nd planes (disparities dlo..dhi, level
// px) of nrow x vcols per-pixel ZNCCs, over volume columns vx0.. of the left image (the inner
// face and 2 rel on each side, for the left-right check), with the window sums it is made of.
struct DenseVolume {
  int rel = 0;               // relief searched, level px
  int dlo = 0, dhi = 0;      // disparities of the first and last plane, level px
  int nd = 0;                // planes
  int vx0 = 0, vcols = 0;    // first volume column (level px, left image) and their count
  int rvcols = 0;            // right columns the planes read: vcols + nd - 1
  size_t plane = 0;          // floats a plane
  float n_win = 0;           // pixels a window
  LevelImage lv, rv;         // the columns of the level images the volume reads
  cv::Mat lz, rz;            // those less the level image's mean
  cv::Mat sl, sll, sr, srr;  // their windows' sums and sums of squares
  float* vol = nullptr;      // the planes
  float* lvar = nullptr;     // the left windows' variances (times n_win), nrow x vcols
  float* rvar = nullptr;     // and the right ones, nrow x rvcols from right column vx0 - dhi

  float Cost(int k, int y, int x) const {
    return vol[k * plane + static_cast<size_t>(y * vcols + x)];
  }
};

// The volume's geometry for coarse disparity `dc`, and the columns of the level images it reads.
void PlanDenseVolume(const FaceRegionPlan& p, const LevelImage& lim, const LevelImage& rim,
                     double dc, const RoiDisparityOptions& o, DenseVolume* v) {
  const int r = o.window_radius_px, ncol = p.cols();
  v->rel =
      std::min(p.rmax, std::max(o.min_relief_px, static_cast<int>(std::ceil(o.relief_frac * dc))));
  const int rel = v->rel;
  const int dci = static_cast<int>(std::lround(dc));
  v->dlo = dci - rel;
  v->nd = 2 * rel + 1;
  v->vx0 = p.x0 - 2 * rel;
  v->vcols = ncol + 4 * rel;
  v->n_win = static_cast<float>((2 * r + 1) * (2 * r + 1));
  // Only the columns the volume reads: its windows for the relief searched, far less than the
  // plan's (made for any disparity in the range). A window's box sum does not depend on the
  // columns around it that are summed too (in double the running sums of these floats are
  // exact), so this gives the same volume.
  v->dhi = v->dlo + v->nd - 1;
  v->rvcols = v->vcols + v->nd - 1;
  v->lv.img = lim.img(cv::Rect(v->vx0 - r - lim.x0, 0, v->vcols + 2 * r, lim.img.rows));
  v->lv.x0 = v->vx0 - r;
  v->lv.y0 = lim.y0;
  v->rv.img = rim.img(cv::Rect(v->vx0 - v->dhi - r - rim.x0, 0, v->rvcols + 2 * r, rim.img.rows));
  v->rv.x0 = v->vx0 - v->dhi - r;
  v->rv.y0 = rim.y0;
  v->plane = static_cast<size_t>(p.rows()) * static_cast<size_t>(v->vcols);
}

// The zero-mean images (less the means `mean_l`, `mean_r` of the whole level images) and their
// windows' sums and sums of squares.
void DenseWindowSums(double mean_l, double mean_r, int r, RoiDisparityWorkspace::Buffers& ws,
                     DenseVolume* v) {
  v->lz = ws.lz.Take(v->lv.img.size(), CV_32F);
  v->rz = ws.rz.Take(v->rv.img.size(), CV_32F);
  const cv::Mat &lz = v->lz, &rz = v->rz;
  v->lv.img.convertTo(lz, CV_32F, 1.0, -mean_l);
  v->rv.img.convertTo(rz, CV_32F, 1.0, -mean_r);
  v->sl = ws.sl.Take(lz.size(), CV_32F);
  v->sll = ws.sll.Take(lz.size(), CV_32F);
  v->sr = ws.sr.Take(rz.size(), CV_32F);
  v->srr = ws.srr.Take(rz.size(), CV_32F);
  BoxSums(lz, r, v->sl, &ws.box);
  cv::Mat sq = ws.sq.Take(lz.size(), CV_32F);
  cv::multiply(lz, lz, sq);
  BoxSums(sq, r, v->sll, &ws.box);
  BoxSums(rz, r, v->sr, &ws.box);
  sq = ws.sq.Take(rz.size(), CV_32F);
  cv::multiply(rz, rz, sq);
  BoxSums(sq, r, v->srr, &ws.box);
}

// The windows' variances, once: every plane reads the same left ones, and the right ones
// shifted (right columns vx0 - dhi on).
void DenseWindowVariances(const FaceRegionPlan& p, RoiDisparityWorkspace::Buffers& ws,
                          DenseVolume* v) {
  const int nrow = p.rows(), y0 = p.y0, vx0 = v->vx0, vcols = v->vcols, rvcols = v->rvcols;
  const int dhi = v->dhi;
  const float n_win = v->n_win;
  const LevelImage &lv = v->lv, &rv = v->rv;
  float* const lvar = v->lvar = ws.lvar.Take(nrow, vcols, CV_32F).ptr<float>();
  float* const rvar = v->rvar = ws.rvar.Take(nrow, rvcols, CV_32F).ptr<float>();
  for (int y = 0; y < nrow; ++y) {
    const int ly = y + y0 - lv.y0, ry = y + y0 - rv.y0;
    const float* psl = v->sl.ptr<float>(ly) + (vx0 - lv.x0);
    const float* psll = v->sll.ptr<float>(ly) + (vx0 - lv.x0);
    float* pl = lvar + static_cast<size_t>(y) * vcols;
    for (int x = 0; x < vcols; ++x) pl[x] = psll[x] - psl[x] * psl[x] / n_win;
    const float* psr = v->sr.ptr<float>(ry) + (vx0 - dhi - rv.x0);
    const float* psrr = v->srr.ptr<float>(ry) + (vx0 - dhi - rv.x0);
    float* pr = rvar + static_cast<size_t>(y) * rvcols;
    for (int x = 0; x < rvcols; ++x) pr[x] = psrr[x] - psr[x] * psr[x] / n_win;
  }
}

// The volume's planes: per-pixel ZNCC from the window sums, -2 where a window has less texture
// than `min_var` (variance times n_win) or where the right window leaves the level image.
void DenseCostPlanes(const FaceRegionPlan& p, int r, float min_var,
                     RoiDisparityWorkspace::Buffers& ws, DenseVolume* v) {
  [[maybe_unused]] const bool simd = UseSimd();
  const int nrow = p.rows(), y0 = p.y0, wl = p.level_width;
  const int vx0 = v->vx0, vcols = v->vcols, rvcols = v->rvcols, dhi = v->dhi;
  const float n_win = v->n_win;
  const size_t plane = v->plane;
  const LevelImage &lv = v->lv, &rv = v->rv;
  const cv::Mat &lz = v->lz, &rz = v->rz, &sl = v->sl, &sr = v->sr;
  const float* const lvar = v->lvar;
  const float* const rvar = v->rvar;
  float* const vol = v->vol = ws.vol.Take(v->nd * nrow, vcols, CV_32F).ptr<float>();
  for (int k = 0; k < v->nd; ++k) {
    const int d = v->dlo + k;
    const cv::Rect lr(vx0 - r - lv.x0, y0 - r - lv.y0, vcols + 2 * r, nrow + 2 * r);
    const cv::Rect rr(vx0 - d - r - rv.x0, y0 - r - rv.y0, vcols + 2 * r, nrow + 2 * r);
    const cv::Mat prod = ws.prod.Take(lr.size(), CV_32F);
    cv::multiply(lz(lr), rz(rr), prod);
    const cv::Mat slr = ws.slr.Take(lr.size(), CV_32F);
    BoxSums(prod, r, slr, &ws.box);
    for (int y = 0; y < nrow; ++y) {
      const int ly = y + y0 - lv.y0, ry = y + y0 - rv.y0;
      const float* pslr = slr.ptr<float>(y + r) + r;
      const float* psl = sl.ptr<float>(ly) + (vx0 - lv.x0);
      const float* psr = sr.ptr<float>(ry) + (vx0 - d - rv.x0);
      const float* pvl = lvar + static_cast<size_t>(y) * vcols;
      const float* pvr = rvar + static_cast<size_t>(y) * rvcols + (dhi - d);
      float* pc = vol + k * plane + static_cast<size_t>(y * vcols);
      int x = 0;
#if defined(__SSE2__)
      // Four columns at a time: the same IEEE float operations (division and square root are
      // correctly rounded in both), the rejected ones replaced by -2 after.
      const __m128 nw = _mm_set1_ps(n_win), mv = _mm_set1_ps(min_var), reject = _mm_set1_ps(-2.f);
      const __m128i lane = _mm_set_epi32(3, 2, 1, 0);
      const __m128i xr_lo = _mm_set1_epi32(r), xr_hi = _mm_set1_epi32(wl - 1 - r);
      for (; simd && x + 4 <= vcols; x += 4) {
        const __m128 vl = _mm_loadu_ps(pvl + x), vr = _mm_loadu_ps(pvr + x);
        const __m128 num =
            _mm_sub_ps(_mm_loadu_ps(pslr + x),
                       _mm_div_ps(_mm_mul_ps(_mm_loadu_ps(psl + x), _mm_loadu_ps(psr + x)), nw));
        const __m128 zncc = _mm_div_ps(num, _mm_sqrt_ps(_mm_mul_ps(vl, vr)));
        const __m128i xr = _mm_add_epi32(_mm_set1_epi32(vx0 + x - d), lane);
        const __m128i outside =
            _mm_or_si128(_mm_cmpgt_epi32(xr_lo, xr), _mm_cmpgt_epi32(xr, xr_hi));
        const __m128 bad = _mm_or_ps(_mm_or_ps(_mm_cmplt_ps(vl, mv), _mm_cmplt_ps(vr, mv)),
                                     _mm_castsi128_ps(outside));
        _mm_storeu_ps(pc + x, _mm_or_ps(_mm_and_ps(bad, reject), _mm_andnot_ps(bad, zncc)));
      }
#endif
      for (; x < vcols; ++x) {
        const float vl = pvl[x], vr = pvr[x];
        const int xr = vx0 + x - d;  // right column, level coordinates
        if (vl < min_var || vr < min_var || xr < r || xr > wl - 1 - r) {
          pc[x] = -2.f;
          continue;
        }
        pc[x] = (pslr[x] - psl[x] * psr[x] / n_win) / std::sqrt(vl * vr);
      }
    }
  }
}

// Row y's best plane for each inner column (the first of the highest ZNCC) into best[], and
// its ZNCC into bv[]. `simd`: UseSimd(), read once by the caller.
void RowWinners(const DenseVolume& v, int y, int ncol, [[maybe_unused]] bool simd, int* best_out,
                float* bv_out) {
  const int nd = v.nd;
  const size_t plane = v.plane;
  const float* c0 = v.vol + static_cast<size_t>(y * v.vcols + 2 * v.rel);
  int j = 0;
#if defined(__SSE2__)
  // Four columns at a time, the planes read along the row instead of one column down them:
  // the same comparisons (max_ps(v, bv) is v > bv ? v : bv), the best index selected.
  for (; simd && j + 4 <= ncol; j += 4) {
    __m128 bv = _mm_loadu_ps(c0 + j);
    __m128i best = _mm_setzero_si128();
    for (int k = 1; k < nd; ++k) {
      const __m128 c = _mm_loadu_ps(c0 + k * plane + j);
      const __m128i gt = _mm_castps_si128(_mm_cmpgt_ps(c, bv));
      bv = _mm_max_ps(c, bv);
      best = _mm_or_si128(_mm_and_si128(gt, _mm_set1_epi32(k)), _mm_andnot_si128(gt, best));
    }
    _mm_storeu_ps(bv_out + j, bv);
    _mm_storeu_si128(reinterpret_cast<__m128i*>(best_out + j), best);
  }
#endif
  for (; j < ncol; ++j) {
    int best = 0;
    float bv = c0[j];
    for (int k = 1; k < nd; ++k) {
      const float c = c0[k * plane + j];
      if (c > bv) {
        bv = c;
        best = k;
      }
    }
    best_out[j] = best;
    bv_out[j] = bv;
  }
}

// The samples of row y: each column whose best match (`best`, `bv`: RowWinners') is clear
// (ZNCC at least min_zncc, not at an end of the relief) and passes the left-right check (its
// plane and the right pixel's best differ by at most `lr_tol`), with its subpixel disparity.
void RowSamples(const FaceRegionPlan& p, const DenseVolume& v, int y, const int* row_best,
                const float* row_bv, int lr_tol, const RoiDisparityOptions& o,
                std::vector<DenseSample>* samples) {
  const int rel = v.rel, nd = v.nd, vcols = v.vcols, ncol = p.cols();
  for (int x = 2 * rel; x < 2 * rel + ncol; ++x) {
    const int best = row_best[x - 2 * rel];
    const float bv = row_bv[x - 2 * rel];
    if (bv < o.min_zncc || best == 0 || best == nd - 1) continue;
    // Right-to-left: the right pixel x - d* picks its own best disparity.
    int rbest = 0;
    float rbv = -3.f;
    for (int k = 0; k < nd; ++k) {
      const int xl = x - best + k;
      if (xl < 0 || xl >= vcols) continue;
      const float c = v.Cost(k, y, xl);
      if (c > rbv) {
        rbv = c;
        rbest = k;
      }
    }
    if (std::abs(rbest - best) > lr_tol) continue;
    const double sub = ParabolaPeak(v.Cost(best - 1, y, x), bv, v.Cost(best + 1, y, x));
    DenseSample smp;
    smp.x = v.vx0 + x;
    smp.y = p.y0 + y;
    smp.xn = (smp.x - p.ucl) / p.hw;
    smp.yn = (smp.y - p.vcl) / p.hh;
    smp.d = v.dlo + best + sub;
    samples->push_back(smp);
  }
}

}  // namespace

bool DenseFaceDisparities(const FaceRegionPlan& p, const LevelImage& lim, const LevelImage& rim,
                          double dc, const RoiDisparityOptions& o,
                          std::vector<DenseSample>* samples_out, int* rel_out, FaceDisparity* out,
                          RoiDisparityWorkspace* workspace) {
  std::unique_ptr<RoiDisparityWorkspace> temporary;
  if (workspace == nullptr)
    workspace = (temporary = std::make_unique<RoiDisparityWorkspace>()).get();
  RoiDisparityWorkspace::Buffers& ws = workspace->buffers();
  const int nrow = p.rows(), ncol = p.cols();
  const int r = o.window_radius_px;
  DenseVolume v;
  PlanDenseVolume(p, lim, rim, dc, o, &v);
  const double mean_l = cv::mean(lim.img)[0], mean_r = cv::mean(rim.img)[0];
  DenseWindowSums(mean_l, mean_r, r, ws, &v);
  const float min_var = static_cast<float>(o.min_texture_grey * o.min_texture_grey) * v.n_win;
  DenseWindowVariances(p, ws, &v);
  DenseCostPlanes(p, r, min_var, ws, &v);
  std::vector<DenseSample>& samples = *samples_out;
  samples.clear();
  samples.reserve(static_cast<size_t>(nrow * ncol));
  const int lr_tol = static_cast<int>(std::floor(o.lr_tolerance_px));
  const bool simd = UseSimd();
  // Each column's best disparity and its ZNCC, a row at a time.
  ws.row_best.resize(static_cast<size_t>(ncol));
  ws.row_bv.resize(static_cast<size_t>(ncol));
  for (int y = 0; y < nrow; ++y) {
    RowWinners(v, y, ncol, simd, ws.row_best.data(), ws.row_bv.data());
    RowSamples(p, v, y, ws.row_best.data(), ws.row_bv.data(), lr_tol, o, &samples);
  }
  out->valid_fraction = static_cast<double>(samples.size()) / static_cast<double>(nrow * ncol);
  *rel_out = v.rel;
  if (out->valid_fraction < o.min_valid_fraction || samples.size() < 12) {
    out->status = DisparityStatus::kNoTexture;
    return false;
  }
  return true;
}

namespace {

// The lower triangle of the weighted normal equations of the surface fit, and their right-hand
// side, over `n` samples with basis `phis` (kMaxBasis a sample) and weights `w`. NB is the
// number of basis functions as a constant, so that the loops unroll (3 and 6, the ones
// MeasureFaceDisparity uses), or 0: `nb` of them.
template <int NB>
void NormalEquations(const double* phis, const double* w, const std::vector<DenseSample>& samples,
                     int n, int nb, double (*lower)[kMaxBasis], double* right) {
#if defined(__SSE2__)
  if (NB > 0 && UseSimd()) {
    // Two columns of a row at a time (b = 2p, 2p + 1; the one right of the diagonal of an even
    // row is formed and dropped): the same products, each sum formed from 0 in sample order.
    constexpr int kRows = NB > 0 ? NB : 1;  // an array of 0 is not C++ (NB 0 never runs it)
    constexpr int kPairs = (kRows + 1) / 2;
    __m128d acc[kRows][kPairs], rhs[kPairs];
    for (int a = 0; a < NB; ++a) {
      for (int q = 0; q < kPairs; ++q) acc[a][q] = _mm_setzero_pd();
    }
    for (int q = 0; q < kPairs; ++q) rhs[q] = _mm_setzero_pd();
    for (int i = 0; i < n; ++i) {
      const double wi = w[i];
      if (wi <= 0.0) continue;
      const double* phi = phis + static_cast<ptrdiff_t>(i) * kMaxBasis;
      const __m128d wv = _mm_set1_pd(wi);
      const __m128d dv = _mm_set1_pd(samples[static_cast<size_t>(i)].d);
      __m128d ph[kPairs], wa[kPairs];
      STEREODIST_UNROLL
      for (int q = 0; q < kPairs; ++q) {
        ph[q] = _mm_loadu_pd(phi + 2 * q);  // kMaxBasis doubles a sample: 2q + 1 is inside
        wa[q] = _mm_mul_pd(wv, ph[q]);
        rhs[q] = _mm_add_pd(rhs[q], _mm_mul_pd(wa[q], dv));
      }
      STEREODIST_UNROLL
      for (int a = 0; a < NB; ++a) {
        const __m128d wa_a =
            (a & 1) ? _mm_unpackhi_pd(wa[a / 2], wa[a / 2]) : _mm_unpacklo_pd(wa[a / 2], wa[a / 2]);
        STEREODIST_UNROLL
        for (int q = 0; q <= a / 2; ++q) acc[a][q] = _mm_add_pd(acc[a][q], _mm_mul_pd(wa_a, ph[q]));
      }
    }
    for (int a = 0; a < NB; ++a) {
      double row[2 * kPairs], r2[2 * kPairs];
      for (int q = 0; q < kPairs; ++q) _mm_storeu_pd(row + 2 * q, acc[a][q]);
      for (int q = 0; q < kPairs; ++q) _mm_storeu_pd(r2 + 2 * q, rhs[q]);
      right[a] = r2[a];
      for (int b = 0; b <= a; ++b) lower[a][b] = row[b];
    }
    return;
  }
#endif
  const int count = NB > 0 ? NB : nb;
  // Sums of their own (the outputs may alias the inputs as far as the compiler knows), each
  // formed from 0 in sample order.
  double acc[kMaxBasis][kMaxBasis] = {};
  double rhs[kMaxBasis] = {};
  for (int i = 0; i < n; ++i) {
    const double wi = w[i];
    if (wi <= 0.0) continue;
    const double* phi = phis + static_cast<ptrdiff_t>(i) * kMaxBasis;
    const double di = samples[static_cast<size_t>(i)].d;
    STEREODIST_UNROLL
    for (int a = 0; a < count; ++a) {
      const double wa = wi * phi[a];
      rhs[a] += wa * di;
      STEREODIST_UNROLL
      for (int b = 0; b <= a; ++b) acc[a][b] += wa * phi[b];
    }
  }
  for (int a = 0; a < count; ++a) {
    right[a] = rhs[a];
    for (int b = 0; b <= a; ++b) lower[a][b] = acc[a][b];
  }
}

}  // namespace

namespace roi {

SurfaceVec RobustSurfaceFitEigen(const std::vector<DenseSample>& samples, int nb, double* scale,
                                 std::vector<char>* inlier, RoiDisparityWorkspace::Buffers& ws) {
  const int n = static_cast<int>(samples.size());
  std::vector<double>& w = ws.weights;
  w.assign(n, 1.0);
  [[maybe_unused]] const bool simd = UseSimd();
  SurfaceVec c = SurfaceVec::Zero(nb);
  double sc = 1.0;
  std::vector<double>& abs_res = ws.abs_res;
  abs_res.assign(n, 0.0);
  // Each sample's basis, once for the eight iterations.
  std::vector<double>& phis = ws.phis;
  phis.resize(static_cast<size_t>(n) * kMaxBasis);
  for (int i = 0; i < n; ++i) Basis(samples[i].xn, samples[i].yn, &phis[i * kMaxBasis]);
  for (int iter = 0; iter < 8; ++iter) {
    // The normal equations' lower triangle only: LDLT reads no other element. Each sum is
    // formed term by term in the same order as over the whole matrix, so it is the same.
    double lower[kMaxBasis][kMaxBasis] = {};
    double right[kMaxBasis] = {};
    if (nb == 6) {
      NormalEquations<6>(phis.data(), w.data(), samples, n, nb, lower, right);
    } else if (nb == 3) {
      NormalEquations<3>(phis.data(), w.data(), samples, n, nb, lower, right);
    } else {
      NormalEquations<0>(phis.data(), w.data(), samples, n, nb, lower, right);
    }
    SurfaceMat A = SurfaceMat::Zero(nb, nb);
    SurfaceVec rhs(nb);
    for (int a = 0; a < nb; ++a) {
      rhs(a) = right[a];
      for (int b = 0; b <= a; ++b) A(a, b) = lower[a][b];
    }
    A.diagonal().array() += 1e-9;
    c = A.ldlt().solve(rhs);
    double ca[kMaxBasis] = {};
    for (int a = 0; a < nb; ++a) ca[a] = c(a);
    int i = 0;
#if defined(__SSE2__)
    // Two samples at a time: the same sums of products, term by term in the same order.
    const __m128d sign = _mm_set1_pd(-0.0);
    for (; simd && i + 2 <= n; i += 2) {
      const double* phi0 = &phis[static_cast<size_t>(i) * kMaxBasis];
      const double* phi1 = phi0 + kMaxBasis;
      __m128d pred = _mm_setzero_pd();
      for (int a = 0; a < nb; ++a) {
        const __m128d ph = _mm_loadh_pd(_mm_load_sd(phi0 + a), phi1 + a);
        pred = _mm_add_pd(pred, _mm_mul_pd(_mm_set1_pd(ca[a]), ph));
      }
      const __m128d d = _mm_set_pd(samples[static_cast<size_t>(i) + 1].d, samples[i].d);
      _mm_storeu_pd(&abs_res[i], _mm_andnot_pd(sign, _mm_sub_pd(d, pred)));
    }
#endif
    for (; i < n; ++i) {
      const double* phi = &phis[i * kMaxBasis];
      double pred = 0.0;
      for (int a = 0; a < nb; ++a) pred += ca[a] * phi[a];
      abs_res[i] = std::abs(samples[i].d - pred);
    }
    // 1.4826 * MAD is the normal-consistent scale; the floor keeps a perfect fit from
    // rejecting everything.
    sc = std::max(1.4826 * Median(abs_res.data(), abs_res.size(), &ws.select), 0.02);
    const double k = 4.685 * sc;
    i = 0;
#if defined(__SSE2__)
    // Two at a time and without a branch (outliers come at random): the same quotients and
    // products, 0.0 where u >= 1 (or NaN).
    const __m128d kv = _mm_set1_pd(k), one = _mm_set1_pd(1.0);
    for (; simd && i + 2 <= n; i += 2) {
      const __m128d u = _mm_div_pd(_mm_loadu_pd(&abs_res[i]), kv);
      const __m128d t = _mm_sub_pd(one, _mm_mul_pd(u, u));
      _mm_storeu_pd(&w[i], _mm_and_pd(_mm_cmplt_pd(u, one), _mm_mul_pd(t, t)));
    }
#endif
    for (; i < n; ++i) {
      const double u = abs_res[i] / k;
      w[i] = u < 1.0 ? (1.0 - u * u) * (1.0 - u * u) : 0.0;
    }
  }
  inlier->assign(n, 0);
  for (int i = 0; i < n; ++i) (*inlier)[i] = abs_res[i] <= 3.0 * sc;
  *scale = sc;
  return c;
}

}  // namespace roi

std::vector<double> RobustSurfaceFit(const std::vector<DenseSample>& samples, int nb, double* scale,
                                     std::vector<char>* inlier) {
  RoiDisparityWorkspace ws;
  const roi::SurfaceVec c = roi::RobustSurfaceFitEigen(samples, nb, scale, inlier, ws.buffers());
  return std::vector<double>(c.data(), c.data() + c.size());
}

}  // namespace stereodist
