// Stage 2 of the face disparity measurement, coarse: ZNCC of the whole inner-face patch along
// the epipolar line.
#include <cfloat>
#include <cmath>
#include <memory>
#include <vector>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "roi_disparity_stages.h"
#include "stereodist/stereo/roi_disparity.h"
#include "stereodist/stereo/simd.h"

namespace stereodist {

namespace {

// cv::matchTemplate(strip, tmpl, TM_CCOEFF_NORMED) into `res` (nshift = strip.cols - tmpl.cols + 1
// values; tmpl and strip CV_32F of the same rows), with OpenCV 4.6's rules where a window or the
// template has no variance, computed directly instead of through its DFT: the strips here are a
// few template widths long, where that is several times cheaper. The products of the zero-mean
// template and the strip less its mean are summed in float along a row (small terms), the rows
// and the window sums in double: the values agree with matchTemplate's to about 1e-6.
void PatchZncc(const cv::Mat& tmpl, const cv::Mat& strip, float* res,
               RoiDisparityWorkspace::Buffers& ws) {
  const int nrow = tmpl.rows, ncol = tmpl.cols, width = strip.cols;
  const int nshift = width - ncol + 1;
  constexpr int kBlock = 16;  // shifts a pass keeps in four SSE accumulators
  const int nshift_pad = (nshift + kBlock - 1) / kBlock * kBlock;
  const double area = static_cast<double>(nrow) * ncol;
  const bool simd = UseSimd();
  double tsum = 0.0, ssum = 0.0;
  for (int y = 0; y < nrow; ++y) {
    const float* t = tmpl.ptr<float>(y);
    for (int x = 0; x < ncol; ++x) tsum += t[x];
    const float* in = strip.ptr<float>(y);
    for (int x = 0; x < width; ++x) ssum += in[x];
  }
  const double tmean = tsum / area, c = ssum / (static_cast<double>(nrow) * width);
  std::vector<float>& tz = ws.coarse_tmpl;
  tz.resize(static_cast<size_t>(nrow) * ncol);
  double tnorm2 = 0.0, tzsum = 0.0;  // tzsum: what rounding left of the zero mean
  for (int y = 0; y < nrow; ++y) {
    const float* t = tmpl.ptr<float>(y);
    float* z = &tz[static_cast<size_t>(y) * ncol];
    for (int x = 0; x < ncol; ++x) {
      z[x] = static_cast<float>(t[x] - tmean);
      tnorm2 += static_cast<double>(z[x]) * z[x];
      tzsum += z[x];
    }
  }
  const double tnorm = std::sqrt(tnorm2);
  if (tnorm < DBL_EPSILON) {  // matchTemplate's answer for a flat template
    std::fill(res, res + nshift, 1.f);
    return;
  }
  // Per shift: the products, and the window's sum and sum of squares of the strip less c.
  std::vector<double>& sums = ws.coarse_sums;
  sums.assign(static_cast<size_t>(3) * nshift_pad, 0.0);
  double* const num = sums.data();
  double* const wsum = num + nshift_pad;
  double* const wsq = wsum + nshift_pad;
  std::vector<float>& row = ws.coarse_row;
  row.assign(static_cast<size_t>(ncol + nshift_pad + 4), 0.f);  // zeros past the strip
  for (int y = 0; y < nrow; ++y) {
    const float* in = strip.ptr<float>(y);
    for (int x = 0; x < width; ++x) row[static_cast<size_t>(x)] = static_cast<float>(in[x] - c);
    double s1 = 0.0, s2 = 0.0;  // the window's sums along the row, running
    for (int x = 0; x < ncol; ++x) {
      const double v = row[static_cast<size_t>(x)];
      s1 += v;
      s2 += v * v;
    }
    for (int k = 0;; ++k) {
      wsum[k] += s1;
      wsq[k] += s2;
      if (k + 1 == nshift) break;
      const double a = row[static_cast<size_t>(k + ncol)], b = row[static_cast<size_t>(k)];
      s1 += a - b;
      s2 += a * a - b * b;
    }
    // The row's products, kBlock shifts at a time.
    const float* z = &tz[static_cast<size_t>(y) * ncol];
    for (int k0 = 0; k0 < nshift_pad; k0 += kBlock) {
      float acc[kBlock];
#if defined(__SSE2__)
      if (simd) {
        __m128 a0 = _mm_setzero_ps(), a1 = a0, a2 = a0, a3 = a0;
        const float* base = row.data() + k0;
        for (int x = 0; x < ncol; ++x) {
          const __m128 t = _mm_set1_ps(z[x]);
          const float* q = base + x;
          a0 = _mm_add_ps(a0, _mm_mul_ps(t, _mm_loadu_ps(q)));
          a1 = _mm_add_ps(a1, _mm_mul_ps(t, _mm_loadu_ps(q + 4)));
          a2 = _mm_add_ps(a2, _mm_mul_ps(t, _mm_loadu_ps(q + 8)));
          a3 = _mm_add_ps(a3, _mm_mul_ps(t, _mm_loadu_ps(q + 12)));
        }
        _mm_storeu_ps(acc, a0);
        _mm_storeu_ps(acc + 4, a1);
        _mm_storeu_ps(acc + 8, a2);
        _mm_storeu_ps(acc + 12, a3);
      } else
#else
      (void)simd;
#endif
      {
        std::fill(acc, acc + kBlock, 0.f);
        for (int x = 0; x < ncol; ++x) {
          for (int j = 0; j < kBlock; ++j) acc[j] += z[x] * row[static_cast<size_t>(k0 + x + j)];
        }
      }
      for (int j = 0; j < kBlock; ++j) num[k0 + j] += acc[j];
    }
  }
  for (int k = 0; k < nshift; ++k) {
    // sum z (s - mean of the window), with the template's rounding residue tzsum.
    const double cov = num[k] - wsum[k] / area * tzsum;
    const double diff2 = std::max(wsq[k] - wsum[k] * wsum[k] / area, 0.0);
    const double raw2 = wsq[k] + 2.0 * c * wsum[k] + area * c * c;  // sum of the window's s^2
    double t = 0.0;
    if (!(diff2 <= std::min(0.5, 10 * FLT_EPSILON * raw2))) t = std::sqrt(diff2) * tnorm;
    double r = cov;
    if (std::abs(r) < t) {
      r /= t;
    } else if (std::abs(r) < t * 1.125) {
      r = r > 0 ? 1 : -1;
    } else {
      r = 0;
    }
    res[k] = static_cast<float>(r);
  }
}

}  // namespace

bool CoarseFaceMatch(const FaceRegionPlan& p, const LevelImage& lim, const LevelImage& rim,
                     const RoiDisparityOptions& o, double* dc, FaceDisparity* out,
                     RoiDisparityWorkspace* workspace) {
  std::unique_ptr<RoiDisparityWorkspace> temporary;
  if (workspace == nullptr)
    workspace = (temporary = std::make_unique<RoiDisparityWorkspace>()).get();
  const int x0 = p.x0, y0 = p.y0, dhi_c = p.dhi_c, dlo_c = p.dlo_c;
  const int nrow = p.rows(), ncol = p.cols();
  const cv::Mat tmpl = lim.img(cv::Rect(x0 - lim.x0, y0 - lim.y0, ncol, nrow));
  const cv::Mat strip =
      rim.img(cv::Rect(x0 - dhi_c - rim.x0, y0 - rim.y0, ncol + dhi_c - dlo_c, nrow));
  cv::Mat res = workspace->buffers().coarse.Take(strip.rows - tmpl.rows + 1,
                                                 strip.cols - tmpl.cols + 1, CV_32F);
  PatchZncc(tmpl, strip, res.ptr<float>(0), workspace->buffers());
  const float* rp = res.ptr<float>(0);
  int best = -1;
  for (int k = 0; k < res.cols; ++k) {
    if (std::isfinite(rp[k]) && (best < 0 || rp[k] > rp[best])) best = k;
  }
  if (best < 0) {
    out->status = DisparityStatus::kNoTexture;
    return false;
  }
  out->coarse_zncc = rp[best];
  if (out->coarse_zncc < o.min_coarse_zncc) {
    out->status = DisparityStatus::kNoMatch;
    return false;
  }
  if (best == 0 || best == res.cols - 1) {
    out->status = DisparityStatus::kOutOfRange;
    return false;
  }
  // res(k) matches the template to right columns starting at x0 - dhi_c + k.
  *dc = dhi_c - best - roi::ParabolaPeak(rp[best - 1], rp[best], rp[best + 1]);
  return true;
}

}  // namespace stereodist
