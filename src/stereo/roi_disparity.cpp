#include "stereodist/stereo/roi_disparity.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cfloat>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <utility>
#include <vector>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "huber_weight.h"
#include "image_buffer.h"
#include "stereodist/stereo/order_statistic.h"
#include "stereodist/stereo/simd.h"

namespace stereodist {

namespace {

// Scratch of BoxSums: the rows' sums (r zero rows above and below) and the running column sums.
struct BoxScratch {
  std::vector<double> rows, sum;
};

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

// Vertex of the parabola through (-1, a), (0, b), (1, c); 0 if not a maximum.
double ParabolaPeak(double a, double b, double c) {
  const double denom = a - 2.0 * b + c;
  if (denom >= 0.0) return 0.0;
  return std::clamp(0.5 * (a - c) / denom, -0.5, 0.5);
}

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

}  // namespace

struct RoiDisparityWorkspace::Buffers {
  FetchBuffers fetch[4];  // left and right at the plan's level, then at full resolution
  ImageBuffer coarse;     // whole-patch ZNCC along the epipolar line
  std::vector<float> coarse_tmpl, coarse_row;  // its zero-mean template, a strip row
  std::vector<double> coarse_sums;             // its window sums (three per shift)
  ImageBuffer lz, rz, sq, sl, sll, sr, srr, prod, slr, vol, lvar, rvar;  // dense stage
  std::vector<int> row_best;  // dense stage: a row's best disparities
  std::vector<float> row_bv;  // and their ZNCC
  BoxScratch box;
  std::vector<DenseSample> samples;
  std::vector<char> inlier;
  std::vector<double> coef, weights, abs_res;  // surface fit
  std::vector<double> abs_photo;               // refinement: the absolute photometric residuals
  std::vector<double> select;                  // the medians' working memory
  std::vector<double> phis;                    // surface fit: each sample's basis
  std::vector<RefinePixel> pix;
  std::vector<double> res, wts;
  std::vector<double> rvs, gvs;  // refinement: the right image and its slope at each pixel
  std::vector<char> used, block_used;
  std::vector<ParamVec> block_grad;
};

RoiDisparityWorkspace::RoiDisparityWorkspace() : buffers_(std::make_unique<Buffers>()) {}
RoiDisparityWorkspace::~RoiDisparityWorkspace() = default;
RoiDisparityWorkspace::RoiDisparityWorkspace(RoiDisparityWorkspace&&) noexcept = default;
RoiDisparityWorkspace& RoiDisparityWorkspace::operator=(RoiDisparityWorkspace&&) noexcept = default;

namespace {

// Basis of the disparity surface: 1, x, y, x^2, xy, y^2.
inline void Basis(double xn, double yn, double* phi) {
  phi[0] = 1.0;
  phi[1] = xn;
  phi[2] = yn;
  phi[3] = xn * xn;
  phi[4] = xn * yn;
  phi[5] = yn * yn;
}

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

// Tukey-IRLS fit of the surface to dense disparities. Returns the coefficients; `scale` gets
// the robust residual scale, `inlier` the final inlier flags.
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

}  // namespace

const char* DisparityStatusName(DisparityStatus status) {
  switch (status) {
    case DisparityStatus::kOk:
      return "ok";
    case DisparityStatus::kOutsideImage:
      return "outside image";
    case DisparityStatus::kOutOfRange:
      return "out of depth range";
    case DisparityStatus::kNoMatch:
      return "no match";
    case DisparityStatus::kNoTexture:
      return "not enough texture";
  }
  return "?";
}

bool RoiDisparityOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* what) {
    if (error) *error = what;
    return false;
  };
  if (!InnerPatchOptions::IsValid(0, error)) return false;
  if (!(center_y_frac >= 0 && center_y_frac <= 1)) return fail("center_y_frac must be in [0, 1]");
  if (window_radius_px < 1 || window_radius_px > 10)
    return fail("window_radius_px must be in [1, 10]");
  if (!(min_coarse_zncc >= -1 && min_coarse_zncc < 1))
    return fail("min_coarse_zncc must be in [-1, 1)");
  if (!(min_zncc >= -1 && min_zncc < 1)) return fail("min_zncc must be in [-1, 1)");
  if (!(min_texture_grey >= 0)) return fail("min_texture_grey must be >= 0");
  if (!(lr_tolerance_px >= 0)) return fail("lr_tolerance_px must be >= 0");
  if (!(relief_frac >= 0 && relief_frac < 1)) return fail("relief_frac must be in [0, 1)");
  if (min_relief_px < 1) return fail("min_relief_px must be >= 1");
  if (!(presmooth_sigma_px >= 0 && presmooth_sigma_px <= 5))
    return fail("presmooth_sigma_px must be in [0, 5]");
  if (refine_iterations < 0 || refine_iterations > 100)
    return fail("refine_iterations must be in [0, 100]");
  if (!(min_valid_fraction >= 0 && min_valid_fraction <= 1))
    return fail("min_valid_fraction must be in [0, 1]");
  if (!(sigma_floor_px >= 0)) return fail("sigma_floor_px must be >= 0");
  if (!(center_sigma_frac >= 0)) return fail("center_sigma_frac must be >= 0");
  return true;
}

namespace {

// FetchLevel's padding (level px) around a region fetched at `level` smoothed with `sigma`.
int FetchPad(int level, double sigma) {
  return (sigma > 0 ? static_cast<int>(std::ceil(3.0 * sigma)) : 0) + (level > 0 ? 3 : 0);
}

// The refinement's full-resolution regions (before FetchLevel's padding) for coarse disparity
// `dci` and relief `rel` (level px).
cv::Rect RefineLeftRect(const FaceRegionPlan& p) {
  const int s = p.scale, m = 2;
  return cv::Rect(p.x0 * s - m, p.y0 * s - m, (p.x1 - p.x0) * s + 1 + 2 * m,
                  (p.y1 - p.y0) * s + 1 + 2 * m);
}
cv::Rect RefineRightRect(const FaceRegionPlan& p, int dci, int rel) {
  const int s = p.scale, m = 2;
  const int rxa = p.x0 * s - (dci + rel + 2) * s - 4, rxb = p.x1 * s - (dci - rel - 2) * s + 4;
  return cv::Rect(rxa, p.y0 * s - m, rxb - rxa + 1, (p.y1 - p.y0) * s + 1 + 2 * m);
}

cv::Rect Grown(const cv::Rect& r, int pad) {
  return cv::Rect(r.x - pad, r.y - pad, r.width + 2 * pad, r.height + 2 * pad);
}

// FetchLevel into `fb`: the image is a part of fb's memory, valid until fb is used again. With
// `from` (an earlier fetch of the same side and pair) the rectified pixels are cut from its grey
// region when that holds them: Region gives every pixel the same value whatever rectangle it is
// asked for (the image border replicated), so this rectifies nothing twice and changes no bit.
LevelImage FetchLevelInto(const RectifiedPair& pair, Side side, int level, const cv::Rect& lroi,
                          double sigma, FetchBuffers* fb, const FetchBuffers* from = nullptr) {
  const int s = 1 << level;
  const int pad = FetchPad(level, sigma);
  const cv::Rect padded(lroi.x - pad, lroi.y - pad, lroi.width + 2 * pad, lroi.height + 2 * pad);
  const cv::Rect full(padded.x * s, padded.y * s, padded.width * s, padded.height * s);
  cv::Mat img;
  if (from != nullptr && !from->grey.empty() && (from->grey_rect & full) == full) {
    img = from->grey(cv::Rect(full.tl() - from->grey_rect.tl(), full.size()));
    fb->grey = cv::Mat();
  } else {
    img = fb->region.Take(full.size(), CV_8UC1);  // colour frames get their own
    pair.Region(side, full, &img);
    if (img.channels() == 3) cv::cvtColor(img, img, cv::COLOR_BGR2GRAY);
    fb->grey = img;
    fb->grey_rect = full;
  }
  ImageBuffer* cur = &fb->a;
  ImageBuffer* next = &fb->b;
  cv::Mat f = cur->Take(img.size(), CV_32F);
  img.convertTo(f, CV_32F);
  for (int l = 0; l < level; ++l) {
    cv::Mat down = next->Take((f.rows + 1) / 2, (f.cols + 1) / 2, CV_32F);
    cv::pyrDown(f, down);
    f = down;
    std::swap(cur, next);
  }
  if (sigma > 0) {
    cv::Mat smooth = next->Take(f.size(), CV_32F);
    cv::GaussianBlur(f, smooth, cv::Size(0, 0), sigma, sigma, cv::BORDER_REPLICATE);
    f = smooth;
  }
  LevelImage li;
  li.img = f(cv::Rect(pad, pad, lroi.width, lroi.height));
  li.x0 = lroi.x;
  li.y0 = lroi.y;
  return li;
}

}  // namespace

cv::Rect MeasuredRegion(const FaceRegionPlan& p, Side side, const RoiDisparityOptions& o) {
  const int s = p.scale;
  const cv::Rect level = Grown(side == Side::kLeft ? p.left_roi : p.right_roi,
                               FetchPad(p.level, o.presmooth_sigma_px));
  cv::Rect need(level.x * s, level.y * s, level.width * s, level.height * s);
  if (s > 1) {
    const int pad_full = FetchPad(0, o.presmooth_sigma_px * s);
    if (side == Side::kLeft) {
      need |= Grown(RefineLeftRect(p), pad_full);
    } else {
      // The coarse disparity lies inside [dlo_c, dhi_c] (CoarseFaceMatch rejects a peak at
      // either end), the relief is at most rmax.
      need |= Grown(RefineRightRect(p, p.dhi_c, p.rmax), pad_full) |
              Grown(RefineRightRect(p, p.dlo_c, p.rmax), pad_full);
    }
  }
  return need;
}

LevelImage FetchLevel(const RectifiedPair& pair, Side side, int level, const cv::Rect& lroi,
                      double sigma) {
  FetchBuffers fb;
  LevelImage li = FetchLevelInto(pair, side, level, lroi, sigma, &fb);
  // The same part of an image of its own (the buffers go out of scope).
  cv::Size whole;
  cv::Point at;
  li.img.locateROI(whole, at);
  const cv::Mat own = cv::Mat(whole, CV_32F, const_cast<uchar*>(li.img.datastart)).clone();
  li.img = own(cv::Rect(at, li.img.size()));
  return li;
}

std::vector<double> RobustSurfaceFit(const std::vector<DenseSample>& samples, int nb, double* scale,
                                     std::vector<char>* inlier) {
  RoiDisparityWorkspace ws;
  const SurfaceVec c = RobustSurfaceFitEigen(samples, nb, scale, inlier, ws.buffers());
  return std::vector<double>(c.data(), c.data() + c.size());
}

bool PlanFaceRegion(cv::Size size, const cv::Rect2d& box, double min_disparity_px,
                    double max_disparity_px, const RoiDisparityOptions& o, FaceRegionPlan* plan,
                    FaceDisparity* out) {
  FaceRegionPlan& p = *plan;
  const double iw = box.width * o.inner_width_frac;
  const double ih = box.height * o.inner_height_frac;
  const int level = o.Level(box.width, 4);
  const int s = 1 << level;
  p.level = level;
  p.scale = s;
  out->level = level;
  // Level pixel X is centred on full-resolution pixel X s (pyrDown).
  auto to_level = [s](double u) { return u / s; };
  const int wl = size.width / s, hl = size.height / s;
  p.level_width = wl;
  p.level_height = hl;
  const int r = o.window_radius_px;

  // Pixel centres are at integer coordinates; a box [x, x + w) has its centre at x + w/2 - 0.5.
  p.center_px =
      cv::Point2d(box.x + 0.5 * box.width - 0.5, box.y + o.center_y_frac * box.height - 0.5);
  out->center_px = p.center_px;
  p.ucl = to_level(p.center_px.x);
  p.vcl = to_level(p.center_px.y);
  const double vil = to_level(box.y + o.inner_center_y_frac * box.height - 0.5);
  p.hw = std::max(0.5 * iw / s, 1.0);
  p.hh = std::max(0.5 * ih / s, 1.0);
  int x0 = static_cast<int>(std::lround(p.ucl - p.hw));
  int x1 = static_cast<int>(std::lround(p.ucl + p.hw));
  int y0 = static_cast<int>(std::lround(vil - p.hh));
  int y1 = static_cast<int>(std::lround(vil + p.hh));
  const int area0 = (x1 - x0 + 1) * (y1 - y0 + 1);
  x0 = std::max(x0, r + 1);
  x1 = std::min(x1, wl - 2 - r);
  y0 = std::max(y0, r + 1);
  y1 = std::min(y1, hl - 2 - r);
  if (x1 - x0 < 2 * r + 2 || y1 - y0 < 2 * r + 2 || 2 * (x1 - x0 + 1) * (y1 - y0 + 1) < area0) {
    out->status = DisparityStatus::kOutsideImage;
    return false;
  }
  // The whole-patch match must stay inside the right image.
  const int dlo_c = std::max(static_cast<int>(std::floor(min_disparity_px / s)), x1 - (wl - 1));
  const int dhi_c = std::min(static_cast<int>(std::ceil(max_disparity_px / s)), x0);
  if (dhi_c - dlo_c < 2) {
    out->status = DisparityStatus::kOutsideImage;
    return false;
  }
  const int rmax = std::max(o.min_relief_px, static_cast<int>(std::ceil(o.relief_frac * dhi_c)));
  const int ext = 2 * rmax + r + 1;  // columns beyond the inner face for the left-right check
  p.x0 = x0;
  p.x1 = x1;
  p.y0 = y0;
  p.y1 = y1;
  p.dlo_c = dlo_c;
  p.dhi_c = dhi_c;
  p.rmax = rmax;
  p.left_roi = cv::Rect(x0 - ext, y0 - r, (x1 - x0 + 1) + 2 * ext, (y1 - y0 + 1) + 2 * r);
  const int rx0 = x0 - ext - dhi_c - rmax - 2, rx1 = x1 + ext - dlo_c + rmax + 2;
  p.right_roi = cv::Rect(rx0, y0 - r, rx1 - rx0 + 1, (y1 - y0 + 1) + 2 * r);
  return true;
}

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
  *dc = dhi_c - best - ParabolaPeak(rp[best - 1], rp[best], rp[best + 1]);
  return true;
}

namespace {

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
  *lfull = FetchLevelInto(pair, Side::kLeft, 0, RefineLeftRect(p), sigma_full, &ws.fetch[2],
                          levels_fetched ? &ws.fetch[0] : nullptr);
  *rfull = FetchLevelInto(pair, Side::kRight, 0, RefineRightRect(p, dci, rel), sigma_full,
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
    Basis(samples[i].xn, samples[i].yn, p.phi);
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

// RefineFaceDisparity; `levels_fetched`: lim and rim were fetched into the workspace's
// fetch[0] and fetch[1] (by MeasureFaceDisparity, for this pair), whose rectified regions the
// full-resolution fetches then cut from.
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

}  // namespace

bool RefineFaceDisparity(const RectifiedPair& pair, const cv::Rect2d& box, const FaceRegionPlan& p,
                         const LevelImage& lim, const LevelImage& rim,
                         const std::vector<DenseSample>& samples, const std::vector<char>& inlier,
                         const std::vector<double>& coef, int nb, int rel, double dc,
                         double dense_scale, const RoiDisparityOptions& o, FaceDisparity* out,
                         RoiDisparityWorkspace* workspace) {
  return Refine(pair, box, p, lim, rim, samples, inlier, coef, nb, rel, dc, dense_scale, o, out,
                workspace, false);
}

FaceDisparity MeasureFaceDisparity(const RectifiedPair& pair, const cv::Rect2d& box,
                                   double min_disparity_px, double max_disparity_px,
                                   const RoiDisparityOptions& o, RoiDisparityWorkspace* workspace) {
  FaceDisparity out;
  FaceRegionPlan plan;
  if (!PlanFaceRegion(pair.size(), box, min_disparity_px, max_disparity_px, o, &plan, &out)) {
    return out;
  }
  std::unique_ptr<RoiDisparityWorkspace> temporary;
  if (workspace == nullptr)
    workspace = (temporary = std::make_unique<RoiDisparityWorkspace>()).get();
  RoiDisparityWorkspace::Buffers& ws = workspace->buffers();
  const LevelImage lim = FetchLevelInto(pair, Side::kLeft, plan.level, plan.left_roi,
                                        o.presmooth_sigma_px, &ws.fetch[0]);
  const LevelImage rim = FetchLevelInto(pair, Side::kRight, plan.level, plan.right_roi,
                                        o.presmooth_sigma_px, &ws.fetch[1]);
  double dc = 0.0;
  if (!CoarseFaceMatch(plan, lim, rim, o, &dc, &out, workspace)) return out;
  std::vector<DenseSample>& samples = ws.samples;
  int rel = 0;
  if (!DenseFaceDisparities(plan, lim, rim, dc, o, &samples, &rel, &out, workspace)) return out;
  const int nb = samples.size() >= 80 && plan.hw >= 6 ? 6 : 3;
  double dense_scale = 0.0;
  const SurfaceVec c = RobustSurfaceFitEigen(samples, nb, &dense_scale, &ws.inlier, ws);
  ws.coef.assign(c.data(), c.data() + c.size());
  out.spread_px = dense_scale * plan.scale;
  Refine(pair, box, plan, lim, rim, samples, ws.inlier, ws.coef, nb, rel, dc, dense_scale, o, &out,
         workspace, true);
  return out;
}

}  // namespace stereodist
