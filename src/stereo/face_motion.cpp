#include "stereodist/stereo/face_motion.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <opencv2/imgproc.hpp>
#include <utility>
#include <vector>

#include "huber_weight.h"
#include "image_buffer.h"
#include "stereodist/stereo/order_statistic.h"
#include "stereodist/stereo/simd.h"

#if defined(__SSE2__)
#include <emmintrin.h>
#endif
#if defined(__x86_64__)
#include <immintrin.h>
#endif

namespace stereodist {

namespace {

// A float image of a rectangle of level coordinates (level pixel X is centred on full
// resolution pixel X * 2^level, as pyrDown keeps the even pixels).
struct Level {
  cv::Mat img;  // CV_32F
  int x0 = 0, y0 = 0;
  bool Inside(double x, double y) const {
    return x >= x0 && y >= y0 && x <= x0 + img.cols - 1.001 && y <= y0 + img.rows - 1.001;
  }
  // Bilinear samples at level coordinates (must be Inside) of img and of its two gradients,
  // from `vxy`: the three interleaved per pixel (CV_32FC4: value, d/dx, d/dy, 0;
  // InterleaveWithGradients), so that one 4-lane interpolation does all three with the arithmetic
  // of one. `simd`: UseSimd(), read once by the caller.
  void At3(const cv::Mat& vxy, double x, double y, bool simd, float* v, float* vx,
           float* vy) const {
    const double fx = x - x0, fy = y - y0;
    const int ix = static_cast<int>(fx), iy = static_cast<int>(fy);
    const float ax = static_cast<float>(fx - ix), ay = static_cast<float>(fy - iy);
    const float* r0 = vxy.ptr<float>(iy) + 4 * ix;
    const float* r1 = vxy.ptr<float>(iy + 1) + 4 * ix;
    alignas(16) float o[4];
#if defined(__SSE2__)
    if (simd) {
      const __m128 wx0 = _mm_set1_ps(1 - ax), wx1 = _mm_set1_ps(ax);
      const __m128 top =
          _mm_add_ps(_mm_mul_ps(wx0, _mm_loadu_ps(r0)), _mm_mul_ps(wx1, _mm_loadu_ps(r0 + 4)));
      const __m128 bottom =
          _mm_add_ps(_mm_mul_ps(wx0, _mm_loadu_ps(r1)), _mm_mul_ps(wx1, _mm_loadu_ps(r1 + 4)));
      _mm_store_ps(
          o, _mm_add_ps(_mm_mul_ps(_mm_set1_ps(1 - ay), top), _mm_mul_ps(_mm_set1_ps(ay), bottom)));
    } else
#else
    (void)simd;
#endif
    {
      for (int c = 0; c < 3; ++c) {
        o[c] = (1 - ay) * ((1 - ax) * r0[c] + ax * r0[4 + c]) +
               ay * ((1 - ax) * r1[c] + ax * r1[4 + c]);
      }
    }
    *v = o[0];
    *vx = o[1];
    *vy = o[2];
  }
};

// `img` (CV_32F) and its gradients interleaved into `out` (CV_32FC4, its size)
// for Level::At3. The gradients are cv::Sobel's 3x3 ones scaled by 1/8 (reflected at the
// border) to the bit, in the same IEEE operations in the same order: across, each row's
// difference over 8 and then (above + below) + 2 x middle; down, each row's (left + right) +
// 2 x middle and then the difference of those below and above, over 8. One pass instead of two
// filters and an interleave (a sixth of the vertical match's cost: the OpenCV filters' set-up
// and border handling outweigh their arithmetic on a patch). `simd`: UseSimd().
void InterleaveWithGradients(const cv::Mat& img, bool simd, cv::Mat* out) {
  const int rows = img.rows, cols = img.cols;
  for (int y = 0; y < rows; ++y) {
    // Reflected about the border pixel (a single one is its own neighbour), as cv::Sobel does.
    const float* a = img.ptr<float>(rows == 1 ? 0 : y == 0 ? 1 : y - 1);
    const float* b = img.ptr<float>(y);
    const float* c = img.ptr<float>(rows == 1 ? 0 : y == rows - 1 ? rows - 2 : y + 1);
    float* o = out->ptr<float>(y);
    auto one = [&](int x) {
      const int l = cols == 1 ? 0 : x == 0 ? 1 : x - 1;
      const int r = cols == 1 ? 0 : x == cols - 1 ? cols - 2 : x + 1;
      const float d0 = (a[r] - a[l]) * 0.125f, d1 = (b[r] - b[l]) * 0.125f;
      const float d2 = (c[r] - c[l]) * 0.125f;
      const float s0 = (a[l] + a[r]) + a[x] * 2.0f, s2 = (c[l] + c[r]) + c[x] * 2.0f;
      o[4 * x] = b[x];
      o[4 * x + 1] = (d0 + d2) + d1 * 2.0f;
      o[4 * x + 2] = (s2 - s0) * 0.125f;
      o[4 * x + 3] = 0.0f;
    };
    one(0);
    int x = 1;
#if defined(__SSE2__)
    if (simd) {
      const __m128 eighth = _mm_set1_ps(0.125f), two = _mm_set1_ps(2.0f);
      for (; x + 4 <= cols - 1; x += 4) {
        const __m128 al = _mm_loadu_ps(a + x - 1), am = _mm_loadu_ps(a + x);
        const __m128 ar = _mm_loadu_ps(a + x + 1), bl = _mm_loadu_ps(b + x - 1);
        const __m128 bm = _mm_loadu_ps(b + x), br = _mm_loadu_ps(b + x + 1);
        const __m128 cl = _mm_loadu_ps(c + x - 1), cm = _mm_loadu_ps(c + x);
        const __m128 cr = _mm_loadu_ps(c + x + 1);
        const __m128 d0 = _mm_mul_ps(_mm_sub_ps(ar, al), eighth);
        const __m128 d1 = _mm_mul_ps(_mm_sub_ps(br, bl), eighth);
        const __m128 d2 = _mm_mul_ps(_mm_sub_ps(cr, cl), eighth);
        const __m128 s0 = _mm_add_ps(_mm_add_ps(al, ar), _mm_mul_ps(am, two));
        const __m128 s2 = _mm_add_ps(_mm_add_ps(cl, cr), _mm_mul_ps(cm, two));
        __m128 v = bm, gx = _mm_add_ps(_mm_add_ps(d0, d2), _mm_mul_ps(d1, two));
        __m128 gy = _mm_mul_ps(_mm_sub_ps(s2, s0), eighth), zero = _mm_setzero_ps();
        _MM_TRANSPOSE4_PS(v, gx, gy, zero);  // now one pixel's four values each
        _mm_storeu_ps(o + 4 * x, v);
        _mm_storeu_ps(o + 4 * x + 4, gx);
        _mm_storeu_ps(o + 4 * x + 8, gy);
        _mm_storeu_ps(o + 4 * x + 12, zero);
      }
    }
#else
    (void)simd;
#endif
    for (; x < cols; ++x) one(x);
  }
}

// Level `level` image of the level-coordinate rectangle `lroi` of `src`; parts outside the
// source replicate its border. `sigma` (level px) smooths after the reduction.
// One region of an image reduced to a level (not smoothed), from which the level images of
// rectangles inside it are cut, at that level and one further down: each image is converted
// and reduced from full resolution once per match.
struct Reduced {
  cv::Mat f;           // CV_32F, level px
  int x0 = 0, y0 = 0;  // level coordinates of f(0, 0) (even: one more pyrDown keeps the grid)
};

int PadOf(double sigma) { return 3 + (sigma > 0 ? static_cast<int>(std::ceil(3 * sigma)) : 0); }

// The level rectangle a Cut of `lroi` reads, and (`down`) what it reads one level further down,
// in level coordinates (the padding covers the smoothing and that pyrDown's border).
cv::Rect CutNeed(const cv::Rect& lroi, double sigma, bool down) {
  const int pad = PadOf(sigma);
  const cv::Rect r(lroi.x - pad, lroi.y - pad, lroi.width + 2 * pad, lroi.height + 2 * pad);
  return down ? cv::Rect(2 * r.x, 2 * r.y, 2 * r.width, 2 * r.height) : r;
}

// A Reduce's buffers: the region of the source, then its float image and reductions.
struct ReduceBuffers {
  ImageBuffer region, a, b;
};

// The kernel size GaussianBlur picks itself for a float image and `sigma`.
int GaussianSize(double sigma) { return cvRound(sigma * 8 + 1) | 1; }

// A smoothing kernel: GaussianBlur's own for `sigma` (as it makes it for a float image), kept
// (making it, in OpenCV's soft float, cost a sixth of a smoothing).
struct SmoothKernel {
  double sigma = 0.0;
  cv::Mat kernel;           // CV_32F, odd size
  std::vector<float> taps;  // the same
  bool own = false;         // SmoothFma gives sepFilter2D's bits with it (tried once)
};

// A Cut's scratch (the padded region and its smoothing), shared by every Cut of a match, and
// the kernels of the sigmas it has smoothed with.
struct CutBuffers {
  ImageBuffer copy, blur, rows;
  std::vector<SmoothKernel> kernels;
};

#if defined(__x86_64__)
// cv::sepFilter2D's smoothing of a float image with a symmetric kernel of 7 taps or more, as it
// runs on a CPU with AVX2 and FMA (its AVX2 code), to the bit: per row the taps left to right, the
// first a product and each further one fused-multiply-added; then per column the middle row's
// product, and the sums of the rows one, two, ... above and below fused-multiply-added in turn.
// `in` is a rectangle of an image that has the kernel's radius of pixels around it (read from
// it, as the filter reads them); `out` its size. Without the filter's set-up, which cost more
// than its arithmetic on a face patch (GaussianBlur was a quarter of the vertical match).
__attribute__((target("avx2,fma"))) void SmoothFma(const cv::Mat& in, const std::vector<float>& k,
                                                   ImageBuffer* rows, cv::Mat* out) {
  const int taps = static_cast<int>(k.size()), r = taps / 2, w = in.cols, h = in.rows;
  cv::Mat t = rows->Take(h + 2 * r, w, CV_32F);
  __m256 kv[64];  // the taps broadcast (GaussianSize: at most 41 for the sigmas allowed)
  for (int j = 0; j < taps; ++j) kv[j] = _mm256_set1_ps(k[j]);
  // Eight pixels at a time (rows of fewer one at a time); a row's last ones with the pixels
  // before them again, which come out the same.
  const int vec_end = w >= 8 ? w : 0;
  for (int y = 0; y < h + 2 * r; ++y) {
    const float* src =
        reinterpret_cast<const float*>(in.data + static_cast<ptrdiff_t>(y - r) *
                                                     static_cast<ptrdiff_t>(in.step[0])) -
        r;
    float* d = t.ptr<float>(y);
    for (int x0 = 0; x0 < vec_end; x0 += 8) {
      const int x = std::min(x0, w - 8);
      __m256 acc = _mm256_mul_ps(_mm256_loadu_ps(src + x), kv[0]);
      for (int j = 1; j < taps; ++j) {
        acc = _mm256_fmadd_ps(_mm256_loadu_ps(src + x + j), kv[j], acc);
      }
      _mm256_storeu_ps(d + x, acc);
    }
    for (int x = vec_end; x < w; ++x) {
      float acc = src[x] * k[0];
      for (int j = 1; j < taps; ++j) acc = std::fma(src[x + j], k[j], acc);
      d[x] = acc;
    }
  }
  for (int y = 0; y < h; ++y) {
    const float* c = t.ptr<float>(y + r);
    float* d = out->ptr<float>(y);
    for (int x0 = 0; x0 < vec_end; x0 += 8) {
      const int x = std::min(x0, w - 8);
      __m256 acc = _mm256_mul_ps(_mm256_loadu_ps(c + x), kv[r]);
      for (int j = 1; j <= r; ++j) {
        const __m256 sum =
            _mm256_add_ps(_mm256_loadu_ps(c + x + j * w), _mm256_loadu_ps(c + x - j * w));
        acc = _mm256_fmadd_ps(sum, kv[r + j], acc);
      }
      _mm256_storeu_ps(d + x, acc);
    }
    for (int x = vec_end; x < w; ++x) {
      float acc = c[x] * k[r];
      for (int j = 1; j <= r; ++j) acc = std::fma(c[x + j * w] + c[x - j * w], k[r + j], acc);
      d[x] = acc;
    }
  }
}

// Whether SmoothFma gives sepFilter2D's bits with `k` here: tried once on a noise image (OpenCV
// picks its code by the CPU and the kernel; where it is not the one SmoothFma copies, the
// results differ in the last bits of most pixels).
bool SmoothFmaIsOpenCvs(const SmoothKernel& k, ImageBuffer* rows) {
  if (!__builtin_cpu_supports("avx2") || !__builtin_cpu_supports("fma") || k.taps.size() < 7 ||
      k.taps.size() > 64) {
    return false;
  }
  const int r = static_cast<int>(k.taps.size()) / 2;
  cv::Mat noise(2 * r + 19, 2 * r + 23, CV_32F);
  cv::RNG rng(1);
  rng.fill(noise, cv::RNG::UNIFORM, 0.0, 255.0);
  const cv::Mat in = noise(cv::Rect(r, r, 23, 19));
  cv::Mat theirs(in.size(), CV_32F), mine(in.size(), CV_32F);
  cv::sepFilter2D(in, theirs, CV_32F, k.kernel, k.kernel, cv::Point(-1, -1), 0,
                  cv::BORDER_REPLICATE);
  SmoothFma(in, k.taps, rows, &mine);
  return std::memcmp(theirs.data, mine.data, theirs.total() * sizeof(float)) == 0;
}
#endif

// `in` (a rectangle of a float image with the kernel's radius of pixels around it) smoothed
// with GaussianBlur's kernel for `sigma` into `out` (its size), as GaussianBlur smooths it (a
// float image's is sepFilter2D with that kernel): by SmoothFma where that gives its bits.
void Smooth(const cv::Mat& in, double sigma, CutBuffers* cb, cv::Mat* out) {
  SmoothKernel* k = nullptr;
  for (SmoothKernel& e : cb->kernels) {
    if (e.sigma == sigma) k = &e;
  }
  if (k == nullptr) {
    SmoothKernel e;
    e.sigma = sigma;
    e.kernel = cv::getGaussianKernel(GaussianSize(sigma), sigma, CV_32F);
    e.taps.assign(e.kernel.begin<float>(), e.kernel.end<float>());
#if defined(__x86_64__)
    e.own = SmoothFmaIsOpenCvs(e, &cb->rows);
#endif
    cb->kernels.push_back(std::move(e));
    k = &cb->kernels.back();
  }
#if defined(__x86_64__)
  if (k->own && UseSimd()) {
    SmoothFma(in, k->taps, &cb->rows, out);
    return;
  }
#endif
  cv::sepFilter2D(in, *out, CV_32F, k->kernel, k->kernel, cv::Point(-1, -1), 0,
                  cv::BORDER_REPLICATE);
}

Reduced Reduce(const cv::Mat& src, int level, const cv::Rect& need, ReduceBuffers* rb) {
  const int s = 1 << level;
  Reduced out;
  out.x0 = need.x - (((need.x % 2) + 2) % 2);
  out.y0 = need.y - (((need.y % 2) + 2) % 2);
  const cv::Rect lr(out.x0, out.y0, need.x + need.width - out.x0, need.y + need.height - out.y0);
  const cv::Rect full(lr.x * s, lr.y * s, lr.width * s, lr.height * s);
  const cv::Rect inside = full & cv::Rect(0, 0, src.cols, src.rows);
  cv::Mat region = rb->region.Take(full.size(), src.type());
  if (inside.area() > 0) {
    cv::copyMakeBorder(src(inside), region, inside.y - full.y,
                       full.y + full.height - inside.y - inside.height, inside.x - full.x,
                       full.x + full.width - inside.x - inside.width, cv::BORDER_REPLICATE);
  } else {
    region.setTo(cv::Scalar::all(0));
  }
  ImageBuffer* cur = &rb->a;
  ImageBuffer* next = &rb->b;
  out.f = cur->Take(region.size(), CV_32F);
  region.convertTo(out.f, CV_32F);
  for (int l = 0; l < level; ++l) {
    cv::Mat down = next->Take((out.f.rows + 1) / 2, (out.f.cols + 1) / 2, CV_32F);
    cv::pyrDown(out.f, down);
    out.f = down;
    std::swap(cur, next);
  }
  return out;
}

Reduced Down(const Reduced& r, ImageBuffer* buf) {
  Reduced out;
  out.f = buf->Take((r.f.rows + 1) / 2, (r.f.cols + 1) / 2, CV_32F);
  cv::pyrDown(r.f, out.f);
  out.x0 = r.x0 / 2;
  out.y0 = r.y0 / 2;
  return out;
}

// The level image of `lroi` (level coordinates, with its padding inside `r`), smoothed, into
// `out_buf` (an image of its own: filters on it see its border, not its neighbours).
Level Cut(const Reduced& r, const cv::Rect& lroi, double sigma, CutBuffers* cb,
          ImageBuffer* out_buf) {
  const int pad = PadOf(sigma);
  const cv::Rect padded(lroi.x - pad - r.x0, lroi.y - pad - r.y0, lroi.width + 2 * pad,
                        lroi.height + 2 * pad);
  const cv::Rect avail = padded & cv::Rect(0, 0, r.f.cols, r.f.rows);
  Level out;
  out.img = out_buf->Take(lroi.height, lroi.width, CV_32F);
  out.x0 = lroi.x;
  out.y0 = lroi.y;
  const int ksize = GaussianSize(sigma);
  if (avail == padded && (sigma <= 0 || ksize / 2 <= pad)) {
    // Smoothed in place of `r`: the filter reads the padding around the rectangle from it, as
    // it read it from a copy of the padded region (the same values, a third of the work).
    const cv::Mat in = r.f(cv::Rect(lroi.x - r.x0, lroi.y - r.y0, lroi.width, lroi.height));
    if (sigma > 0) {
      Smooth(in, sigma, cb, &out.img);
    } else {
      in.copyTo(out.img);
    }
    return out;
  }
  cv::Mat f = cb->copy.Take(avail.size(), CV_32F);
  r.f(avail).copyTo(f);
  if (f.size() != padded.size()) {  // not expected: the caller reduced what CutNeed asked for
    cv::Mat grown;
    cv::copyMakeBorder(f, grown, 0, padded.height - f.rows, 0, padded.width - f.cols,
                       cv::BORDER_REPLICATE);
    f = grown;
  }
  if (sigma > 0) {
    cv::Mat smooth = cb->blur.Take(f.size(), CV_32F);
    cv::GaussianBlur(f, smooth, cv::Size(0, 0), sigma, sigma, cv::BORDER_REPLICATE);
    f = smooth;
  }
  f(cv::Rect(pad, pad, lroi.width, lroi.height)).copyTo(out.img);
  return out;
}

cv::Rect LevelRect(double x0, double y0, double x1, double y1, int s) {
  const int a = static_cast<int>(std::floor(x0 / s)), b = static_cast<int>(std::floor(y0 / s));
  const int c = static_cast<int>(std::ceil(x1 / s)), d = static_cast<int>(std::ceil(y1 / s));
  return cv::Rect(a, b, std::max(c - a + 1, 1), std::max(d - b + 1, 1));
}

// Where the matcher looks: the inner face, the matching levels and the level rectangles of the
// coarse template (`prev`), the coarse search window (`cur`) and the fine patch (`prev`).
struct Regions {
  double iw = 0, ih = 0;
  cv::Rect2d inner;
  int level = 0, lc = 1;
  double search = 0, reach = 0;
  cv::Rect tpl_r, win_r, p_r;
};

Regions MatchRegions(const cv::Rect2d& box, const cv::Point2d& guess, const FaceMotionOptions& o) {
  Regions g;
  g.iw = box.width * o.inner_width_frac;
  g.ih = box.height * o.inner_height_frac;
  const double icx = box.x + 0.5 * box.width - 0.5;
  const double icy = box.y + o.inner_center_y_frac * box.height - 0.5;
  g.inner = cv::Rect2d(icx - g.iw / 2, icy - g.ih / 2, g.iw, g.ih);
  g.level = o.Level(box.width, 5);
  g.lc = g.level + 1;
  const int s = 1 << g.level, sc = 1 << g.lc;
  g.search = o.max_shift_frac * box.width;
  g.reach = 0.5 * std::max(g.iw, g.ih) * o.max_scale_change + 2.0 * s;
  const cv::Rect2d& in = g.inner;
  g.tpl_r = LevelRect(in.x, in.y, in.x + g.iw, in.y + g.ih, sc);
  g.win_r = LevelRect(in.x + guess.x - g.search, in.y + guess.y - g.search,
                      in.x + g.iw + guess.x + g.search, in.y + g.ih + guess.y + g.search, sc);
  g.p_r = LevelRect(in.x, in.y, in.x + g.iw - 1, in.y + g.ih - 1, s);
  return g;
}

// The fine level rectangle of `cur` for a coarse shift (tx, ty) (full resolution px).
cv::Rect FineCurRect(const Regions& g, double tx, double ty) {
  const cv::Rect2d& in = g.inner;
  return LevelRect(in.x + tx - g.reach, in.y + ty - g.reach, in.x + g.iw + tx + g.reach,
                   in.y + g.ih + ty + g.reach, 1 << g.level);
}

// Every fine level rectangle of `cur` the coarse step can lead to: the coarse shift lies within
// the window (the peak's sub-pixel step at most half a coarse pixel).
cv::Rect FineCurBound(const Regions& g) {
  const int sc = 1 << g.lc;
  const double tx0 = (g.win_r.x - g.tpl_r.x - 0.5) * sc;
  const double ty0 = (g.win_r.y - g.tpl_r.y - 0.5) * sc;
  const double tx1 = (g.win_r.x + g.win_r.width - g.tpl_r.width - g.tpl_r.x + 0.5) * sc;
  const double ty1 = (g.win_r.y + g.win_r.height - g.tpl_r.height - g.tpl_r.y + 0.5) * sc;
  return FineCurRect(g, tx0, ty0) | FineCurRect(g, tx1, ty1);
}

using Vec5 = Eigen::Matrix<double, 5, 1>;

// A fine-stage pixel: level offsets from the centre, its `prev` value, its covariance block.
struct MatchPixel {
  double dx, dy;
  float p;
  int block;
};

}  // namespace

struct FaceMotionWorkspace::Buffers {
  ReduceBuffers prev_reduced, cur_reduced;
  ImageBuffer prev_down, cur_down;      // one level further down, for the coarse step
  CutBuffers cut;                       // shared by every Cut
  ImageBuffer tpl, win, patch, target;  // the cut level images
  ImageBuffer zncc, vxy;
  std::vector<MatchPixel> px;
  std::vector<double> r, w, absr;
  std::vector<double> select;  // the median's working memory
  std::vector<Vec5> jac, block_grad;
};

struct ReducedRegion::Data {
  ReduceBuffers buffers;
  Reduced reduced;
  int level = -1;  // none held
};

ReducedRegion::ReducedRegion() : data_(std::make_unique<Data>()) {}
ReducedRegion::~ReducedRegion() = default;
ReducedRegion::ReducedRegion(ReducedRegion&&) noexcept = default;
ReducedRegion& ReducedRegion::operator=(ReducedRegion&&) noexcept = default;

void ReducedRegion::Reduce(const cv::Mat& image, int level, const cv::Rect& full_px) {
  const cv::Rect need =
      LevelRect(full_px.x, full_px.y, full_px.br().x - 1, full_px.br().y - 1, 1 << level);
  data_->reduced = stereodist::Reduce(image, level, need, &data_->buffers);
  data_->level = level;
}

void ReducedRegion::Clear() { data_->level = -1; }

FaceMotionWorkspace::FaceMotionWorkspace() : buffers_(std::make_unique<Buffers>()) {}
FaceMotionWorkspace::~FaceMotionWorkspace() = default;
FaceMotionWorkspace::FaceMotionWorkspace(FaceMotionWorkspace&&) noexcept = default;
FaceMotionWorkspace& FaceMotionWorkspace::operator=(FaceMotionWorkspace&&) noexcept = default;

const char* FaceMotionStatusName(FaceMotionStatus status) {
  switch (status) {
    case FaceMotionStatus::kOk:
      return "ok";
    case FaceMotionStatus::kOutsideImage:
      return "outside image";
    case FaceMotionStatus::kNoTexture:
      return "not enough texture";
    case FaceMotionStatus::kNoMatch:
      return "no match";
  }
  return "?";
}

bool FaceMotionOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* what) {
    if (error) *error = what;
    return false;
  };
  if (!InnerPatchOptions::IsValid(256, error)) return false;
  if (!(max_shift_frac > 0 && max_shift_frac <= 1)) return fail("max_shift_frac must be in (0, 1]");
  if (iterations < 1 || iterations > 100) return fail("iterations must be in [1, 100]");
  if (!(min_step_px > 0 && min_step_px <= 0.1)) return fail("min_step_px must be in (0, 0.1]");
  if (pixel_stride < 1 || pixel_stride > 4) return fail("pixel_stride must be in [1, 4]");
  if (!(presmooth_sigma_px >= 0 && presmooth_sigma_px <= 5))
    return fail("presmooth_sigma_px must be in [0, 5]");
  if (!(min_zncc >= -1 && min_zncc < 1)) return fail("min_zncc must be in [-1, 1)");
  if (!(max_scale_change > 0 && max_scale_change < 1))
    return fail("max_scale_change must be in (0, 1)");
  return true;
}

namespace {

// Whether `img` has the texture a match needs: a grey-level standard deviation of 1.5 or more.
bool HasTexture(const cv::Mat& img) {
  cv::Scalar mean, stddev;
  cv::meanStdDev(img, mean, stddev);
  return !(stddev[0] < 1.5);
}

// The target `C` and its gradients, interleaved for Level::At3.
cv::Mat InterleavedTarget(const Level& C, FaceMotionWorkspace::Buffers& ws) {
  cv::Mat vxy = ws.vxy.Take(C.img.rows, C.img.cols, CV_32FC4);
  InterleaveWithGradients(C.img, UseSimd(), &vxy);
  return vxy;
}

// Columns of 4x4 level-pixel covariance blocks over the patch `P`.
int BlockCols(const Level& P) { return (P.img.cols + 3) / 4; }

// The patch's pixels in row-major order, as offsets from the face centre (cxl, cyl) (level px):
// every `stride`-th of each row, staggered from row to row.
void PatchPixels(const Level& P, double cxl, double cyl, int stride, std::vector<MatchPixel>* px) {
  px->clear();
  px->reserve(static_cast<size_t>(P.img.total()));
  const int bcols = BlockCols(P);
  for (int y = 0; y < P.img.rows; ++y) {
    for (int x = y % stride; x < P.img.cols; x += stride) {
      px->push_back(
          {P.x0 + x - cxl, P.y0 + y - cyl, P.img.at<float>(y, x), (y / 4) * bcols + x / 4});
    }
  }
}

// The fine step's Gauss-Newton state.
struct FineFit {
  Vec5 q;                         // t (level px, 2), log scale, gain, offset
  Eigen::Matrix<double, 5, 5> H;  // the last iteration's normal matrix, damped
  int used = 0;                   // pixels of the last iteration inside the target
  bool converged = false;
};

// Samples the target `C` (its interleaved values and gradients `vxy`) where the patch's pixels
// land for the parameters `q` about the centre (cxl, cyl): per pixel the residual, the
// Jacobian's first three terms and weight 1 (0 outside the target) in the workspace, and the
// inside pixels' absolute residuals in the first entries of ws.absr. Returns how many are inside.
int SampleTarget(const Level& C, const cv::Mat& vxy, double cxl, double cyl, const Vec5& q,
                 bool simd, FaceMotionWorkspace::Buffers& ws) {
  const std::vector<MatchPixel>& px = ws.px;
  std::vector<double>& r = ws.r;
  std::vector<double>& w = ws.w;
  std::vector<Vec5>& J = ws.jac;
  const int n = static_cast<int>(px.size());
  const double sc_ = std::exp(q(2));
  // Locals: the stores below could alias q as far as the compiler knows.
  const double q0 = q(0), q1 = q(1), q3 = q(3), q4 = q(4);
  std::vector<double>& absr = ws.absr;
  absr.resize(n);
  int used = 0;
  // X and Y grow with dx and dy (also as rounded), which are smallest at the patch's first
  // pixel and largest at its last: if those two are inside, every pixel is.
  const bool all_inside = C.Inside(cxl + sc_ * px[0].dx + q0, cyl + sc_ * px[0].dy + q1) &&
                          C.Inside(cxl + sc_ * px[n - 1].dx + q0, cyl + sc_ * px[n - 1].dy + q1);
  for (int i = 0; i < n; ++i) {
    const double X = cxl + sc_ * px[i].dx + q0, Y = cyl + sc_ * px[i].dy + q1;
    if (!all_inside && !C.Inside(X, Y)) {
      w[i] = 0.0;
      continue;
    }
    float I, Ix, Iy;
    C.At3(vxy, X, Y, simd, &I, &Ix, &Iy);
    r[i] = I - (q3 * px[i].p + q4);
    J[i].head<3>() << Ix, Iy, sc_ * (Ix * px[i].dx + Iy * px[i].dy);
    w[i] = 1.0;  // inside; the Huber weight below
    absr[used++] = std::abs(r[i]);
  }
  return used;
}

// The Huber-weighted normal equations (threshold `k`) over the sampled pixels into *H and *g,
// each pixel's weight into ws.w. Accumulated term by term (J(4) is -1): a 5x5 outer product per
// pixel is most of the matcher's cost.
void HuberNormalEquations(double k, bool simd, FaceMotionWorkspace::Buffers& ws,
                          Eigen::Matrix<double, 5, 5>* H, Vec5* grad) {
  const std::vector<double>& r = ws.r;
  std::vector<double>& w = ws.w;
  const std::vector<Vec5>& J = ws.jac;
  const int n = static_cast<int>(ws.px.size());
  Vec5& g = *grad;
  g = Vec5::Zero();
  double h00 = 0, h01 = 0, h02 = 0, h03 = 0, h04 = 0, h11 = 0, h12 = 0, h13 = 0, h14 = 0;
  double h22 = 0, h23 = 0, h24 = 0, h33 = 0, h34 = 0, h44 = 0;
#if defined(__SSE2__)
  if (simd) {
    // Two sums per register, each summing the same products in the same order as one at a time
    // (the results are the same to the bit): the 20 sums no longer spill out of the registers.
    __m128d a00_01 = _mm_setzero_pd(), a02_03 = _mm_setzero_pd(), a11_12 = _mm_setzero_pd();
    __m128d a13_23 = _mm_setzero_pd(), a22_33 = _mm_setzero_pd(), a04_14 = _mm_setzero_pd();
    __m128d a24_34 = _mm_setzero_pd(), g01 = _mm_setzero_pd(), g23 = _mm_setzero_pd();
    double g4 = 0;
    for (int i = 0; i < n; ++i) {
      if (w[i] <= 0) continue;
      const double wi = HuberWeight(std::abs(r[i]), k, true);
      w[i] = wi;
      const double* j = J[i].data();
      const __m128d j01 = _mm_loadu_pd(j), j23 = _mm_loadu_pd(j + 2), j12 = _mm_loadu_pd(j + 1);
      const __m128d wv = _mm_set1_pd(wi);
      const __m128d w01 = _mm_mul_pd(wv, j01), w23 = _mm_mul_pd(wv, j23);  // (w0, w1), (w2, w3)
      const __m128d w00 = _mm_unpacklo_pd(w01, w01), w11 = _mm_unpackhi_pd(w01, w01);
      const __m128d w12 = _mm_shuffle_pd(w01, w23, 1);  // (w1, w2)
      a00_01 = _mm_add_pd(a00_01, _mm_mul_pd(w00, j01));
      a02_03 = _mm_add_pd(a02_03, _mm_mul_pd(w00, j23));
      a11_12 = _mm_add_pd(a11_12, _mm_mul_pd(w11, j12));
      a13_23 = _mm_add_pd(a13_23, _mm_mul_pd(w12, _mm_unpackhi_pd(j23, j23)));
      a22_33 = _mm_add_pd(a22_33, _mm_mul_pd(w23, j23));
      a04_14 = _mm_sub_pd(a04_14, w01);
      a24_34 = _mm_sub_pd(a24_34, w23);
      h44 += wi;
      const double ri = r[i];
      const __m128d rv = _mm_set1_pd(ri);
      g01 = _mm_add_pd(g01, _mm_mul_pd(w01, rv));
      g23 = _mm_add_pd(g23, _mm_mul_pd(w23, rv));
      g4 -= wi * ri;
    }
    auto lo = [](__m128d v) { return _mm_cvtsd_f64(v); };
    auto hi = [](__m128d v) { return _mm_cvtsd_f64(_mm_unpackhi_pd(v, v)); };
    h00 = lo(a00_01), h01 = hi(a00_01), h02 = lo(a02_03), h03 = hi(a02_03);
    h11 = lo(a11_12), h12 = hi(a11_12), h13 = lo(a13_23), h23 = hi(a13_23);
    h22 = lo(a22_33), h33 = hi(a22_33), h04 = lo(a04_14), h14 = hi(a04_14);
    h24 = lo(a24_34), h34 = hi(a24_34);
    g << lo(g01), hi(g01), lo(g23), hi(g23), g4;
  } else
#endif
    for (int i = 0; i < n; ++i) {
      if (w[i] <= 0) continue;
      const double wi = HuberWeight(std::abs(r[i]), k, false);
      w[i] = wi;
      const double j0 = J[i](0), j1 = J[i](1), j2 = J[i](2), j3 = J[i](3);
      const double w0 = wi * j0, w1 = wi * j1, w2 = wi * j2, w3 = wi * j3;
      h00 += w0 * j0;
      h01 += w0 * j1;
      h02 += w0 * j2;
      h03 += w0 * j3;
      h04 -= w0;
      h11 += w1 * j1;
      h12 += w1 * j2;
      h13 += w1 * j3;
      h14 -= w1;
      h22 += w2 * j2;
      h23 += w2 * j3;
      h24 -= w2;
      h33 += w3 * j3;
      h34 -= w3;
      h44 += wi;
      const double ri = r[i];
      g(0) += w0 * ri;
      g(1) += w1 * ri;
      g(2) += w2 * ri;
      g(3) += w3 * ri;
      g(4) -= wi * ri;
    }
  *H << h00, h01, h02, h03, h04, h01, h11, h12, h13, h14, h02, h12, h22, h23, h24, h03, h13, h23,
      h33, h34, h04, h14, h24, h34, h44;
}

// Gauss-Newton of the patch's pixels (ws.px) on the target from the shift (tx, ty) (full
// resolution px) into *fit, at most o.iterations steps. False (out->status set) when too much
// of the patch left the target or the match ran past the scale change or the search allowed.
// Sets out->iterations.
bool FineGaussNewton(const Regions& g, const Level& C, const cv::Mat& vxy, double cxl, double cyl,
                     double tx, double ty, const FaceMotionOptions& o,
                     FaceMotionWorkspace::Buffers& ws, FineFit* fit, FaceMotion* out) {
  const int s = 1 << g.level;
  const int n = static_cast<int>(ws.px.size());
  Vec5& q = fit->q;
  q << tx / s, ty / s, 0.0, 1.0, 0.0;
  ws.r.assign(n, 0.0);
  ws.w.assign(n, 1.0);
  // The gain's and offset's terms are the same every iteration; those of t and the scale are
  // set before they are read.
  ws.jac.resize(n);
  for (int i = 0; i < n; ++i) ws.jac[i].tail<2>() << -ws.px[i].p, -1.0;
  const bool simd = UseSimd();
  for (int it = 0; it < o.iterations; ++it) {
    out->iterations = it + 1;
    fit->used = SampleTarget(C, vxy, cxl, cyl, q, simd, ws);
    if (fit->used < std::max(30, n / 2)) {
      out->status = FaceMotionStatus::kOutsideImage;
      return false;
    }
    const double res_scale =
        std::max(1.4826 * Median(ws.absr.data(), static_cast<size_t>(fit->used), &ws.select), 0.3);
    const double k = 1.345 * res_scale;  // Huber
    Vec5 grad;
    HuberNormalEquations(k, simd, ws, &fit->H, &grad);
    fit->H.diagonal().array() += 1e-6;
    const Vec5 step = -fit->H.ldlt().solve(grad);
    q += step;
    if (!(std::abs(q(2)) < std::log1p(o.max_scale_change)) ||
        std::hypot(q(0) * s - tx, q(1) * s - ty) > g.search + 2.0 * s) {
      out->status = FaceMotionStatus::kNoMatch;
      return false;
    }
    if (std::abs(step(0)) < o.min_step_px && std::abs(step(1)) < o.min_step_px &&
        std::abs(step(2)) < o.min_step_px / 10) {
      fit->converged = true;
      break;
    }
  }
  return true;
}

// (3) Cluster-robust covariance over 4x4 level-pixel blocks of the patch `P` and the final
// correlation, into *out: the shift, scale and their sigmas, or kNoMatch below o.min_zncc.
void FineCovariance(const Level& P, const FineFit& fit, int s, const FaceMotionOptions& o,
                    FaceMotionWorkspace::Buffers& ws, FaceMotion* out) {
  const std::vector<MatchPixel>& px = ws.px;
  const std::vector<double>& r = ws.r;
  const std::vector<double>& w = ws.w;
  const std::vector<Vec5>& J = ws.jac;
  const Vec5& q = fit.q;
  const int n = static_cast<int>(px.size());
  const int nblocks = BlockCols(P) * ((P.img.rows + 3) / 4);
  std::vector<Vec5>& gb = ws.block_grad;
  gb.assign(nblocks, Vec5::Zero());
  double sp = 0, sc2 = 0, spp = 0, scc = 0, spc = 0;
  int m = 0;
  for (int i = 0; i < n; ++i) {
    if (w[i] <= 0) continue;
    gb[px[i].block] += w[i] * J[i] * r[i];
    const double I = r[i] + q(3) * px[i].p + q(4);
    sp += px[i].p;
    sc2 += I;
    spp += px[i].p * px[i].p;
    scc += I * I;
    spc += px[i].p * I;
    ++m;
  }
  Eigen::Matrix<double, 5, 5> meat = Eigen::Matrix<double, 5, 5>::Zero();
  int nb_used = 0;
  for (const auto& b : gb) {
    if (b.isZero()) continue;
    meat += b * b.transpose();
    ++nb_used;
  }
  const Eigen::Matrix<double, 5, 5> Hinv = fit.H.inverse();
  Eigen::Matrix<double, 5, 5> cov = Hinv * meat * Hinv;
  if (nb_used > 6) cov *= static_cast<double>(nb_used) / (nb_used - 5);
  const double vp = spp - sp * sp / m, vc = scc - sc2 * sc2 / m;
  out->zncc = vp > 0 && vc > 0 ? (spc - sp * sc2 / m) / std::sqrt(vp * vc) : 0.0;
  if (!(out->zncc >= o.min_zncc)) {
    out->status = FaceMotionStatus::kNoMatch;
    return;
  }
  out->shift_px = cv::Point2d(q(0) * s, q(1) * s);
  out->scale = std::exp(q(2));
  out->shift_sigma_px = s * std::sqrt(std::max(0.5 * (cov(0, 0) + cov(1, 1)), 0.0));
  out->scale_sigma = out->scale * std::sqrt(std::max(cov(2, 2), 0.0));
  out->status = FaceMotionStatus::kOk;
}

// Steps (2) and (3) from the shift (tx, ty) (full resolution px) on the reductions of `prev`
// and `cur`, into *out (its centre and level set). `strict`: a match that did not converge, or
// that left part of the patch outside the region of `cur` it read, is no match.
void Refine(const Regions& g, const Reduced& prev_r, const Reduced& cur_r, double tx, double ty,
            const FaceMotionOptions& o, bool strict, FaceMotionWorkspace::Buffers& ws,
            FaceMotion* result) {
  FaceMotion& out = *result;
  const int s = 1 << g.level;
  const double sigma = o.presmooth_sigma_px;
  // (2) Gauss-Newton at `level` on the whole inner patch.
  const Level P = Cut(prev_r, g.p_r, sigma, &ws.cut, &ws.patch);
  // The search's texture check was on its template; this one on the patch.
  if (strict && !HasTexture(P.img)) {
    out.status = FaceMotionStatus::kNoTexture;
    return;
  }
  const Level C = Cut(cur_r, FineCurRect(g, tx, ty), sigma, &ws.cut, &ws.target);
  const cv::Mat vxy = InterleavedTarget(C, ws);
  const double cxl = out.center_px.x / s, cyl = out.center_px.y / s;
  PatchPixels(P, cxl, cyl, o.pixel_stride, &ws.px);
  FineFit fit;
  if (!FineGaussNewton(g, C, vxy, cxl, cyl, tx, ty, o, ws, &fit, &out)) return;
  // A slow last step still gives a usable estimate (sigma says how good), but not where the
  // search was skipped: there the caller searches instead.
  if (strict && (!fit.converged || fit.used < static_cast<int>(ws.px.size()))) {
    out.status = FaceMotionStatus::kNoMatch;
    return;
  }
  FineCovariance(P, fit, s, o, ws, &out);
}

// The full resolution pixels a Reduce at `level` of the level rectangle `need` reads.
cv::Rect FullOf(const cv::Rect& need, int level) {
  const int s = 1 << level;
  const cv::Rect even(need.x - (((need.x % 2) + 2) % 2), need.y - (((need.y % 2) + 2) % 2), 0, 0);
  return cv::Rect(even.x * s, even.y * s, (need.x + need.width - even.x) * s,
                  (need.y + need.height - even.y) * s);
}

// The checks both matchers start with, and the centre and level of *out: false (its status
// set) if there is nothing to match.
bool CanMatch(const cv::Mat& prev, const cv::Mat& cur, const cv::Rect2d& box, const Regions& g,
              const cv::Point2d& guess, FaceMotion* out) {
  out->center_px = cv::Point2d(box.x + 0.5 * box.width - 0.5, box.y + 0.5 * box.height - 0.5);
  if (prev.empty() || cur.empty() || prev.type() != CV_8UC1 || cur.type() != CV_8UC1 ||
      box.width < 8 || box.height < 8) {
    out->status = FaceMotionStatus::kNoMatch;
    return false;
  }
  // The face must be mostly inside both images.
  const cv::Rect2d& inner = g.inner;
  const cv::Rect2d img(0, 0, prev.cols, prev.rows);
  const cv::Rect2d moved(inner.x + guess.x, inner.y + guess.y, g.iw, g.ih);
  if ((inner & img).area() < 0.8 * inner.area() || (moved & img).area() < 0.5 * inner.area()) {
    out->status = FaceMotionStatus::kOutsideImage;
    return false;
  }
  out->level = g.level;
  return true;
}

// The level `level` image of the level rectangle `need` of `img`: cut from `shared` (a
// ReducedRegion of `img`) where that holds it, else reduced into `rb`. Shared only where the
// cuts read no pixel within 2 of `need`'s border (the smoothing's reach inside the padding),
// which a reduction of that rectangle alone has from its border: elsewhere they are the same.
Reduced ReduceOrShare(const cv::Mat& img, int level, const cv::Rect& need, double sigma,
                      const ReducedRegion* shared, ReduceBuffers* rb) {
  if (shared != nullptr && shared->data().level == level &&
      PadOf(sigma) - (sigma > 0 ? GaussianSize(sigma) / 2 : 0) >= 2) {
    const Reduced& r = shared->data().reduced;
    if ((need & cv::Rect(r.x0, r.y0, r.f.cols, r.f.rows)) == need) return r;
  }
  return Reduce(img, level, need, rb);
}

}  // namespace

FaceMotion MatchFaceBetweenFrames(const cv::Mat& prev, const cv::Mat& cur, const cv::Rect2d& box,
                                  const cv::Point2d& guess, const FaceMotionOptions& o,
                                  FaceMotionWorkspace* workspace) {
  FaceMotion out;
  const Regions g = MatchRegions(box, guess, o);
  if (!CanMatch(prev, cur, box, g, guess, &out)) return out;
  const int level = g.level;
  std::unique_ptr<FaceMotionWorkspace> temporary;
  if (workspace == nullptr) workspace = (temporary = std::make_unique<FaceMotionWorkspace>()).get();
  FaceMotionWorkspace::Buffers& ws = workspace->buffers();

  // (1) Coarse: ZNCC template matching one level down, around the guess.
  const int lc = g.lc, sc = 1 << lc;
  const double sigma = o.presmooth_sigma_px;
  const Reduced prev_r = Reduce(
      prev, level, CutNeed(g.p_r, sigma, false) | CutNeed(g.tpl_r, sigma, true), &ws.prev_reduced);
  const Level tpl = Cut(Down(prev_r, &ws.prev_down), g.tpl_r, sigma, &ws.cut, &ws.tpl);
  const Reduced cur_r =
      Reduce(cur, level, CutNeed(FineCurBound(g), sigma, false) | CutNeed(g.win_r, sigma, true),
             &ws.cur_reduced);
  const Level win = Cut(Down(cur_r, &ws.cur_down), g.win_r, sigma, &ws.cut, &ws.win);
  if (!HasTexture(tpl.img)) {
    out.status = FaceMotionStatus::kNoTexture;
    return out;
  }
  cv::Mat zncc =
      ws.zncc.Take(win.img.rows - tpl.img.rows + 1, win.img.cols - tpl.img.cols + 1, CV_32F);
  cv::matchTemplate(win.img, tpl.img, zncc, cv::TM_CCOEFF_NORMED);
  double peak = 0;
  cv::Point at;
  cv::minMaxLoc(zncc, nullptr, &peak, nullptr, &at);
  if (!(peak >= o.min_zncc)) {
    out.status = FaceMotionStatus::kNoMatch;
    out.zncc = peak;
    return out;
  }
  auto sub = [&](int x, int y, bool horizontal) {
    const int w = zncc.cols, h = zncc.rows;
    if (horizontal ? (x <= 0 || x >= w - 1) : (y <= 0 || y >= h - 1)) return 0.0;
    const float a = horizontal ? zncc.at<float>(y, x - 1) : zncc.at<float>(y - 1, x);
    const float b = zncc.at<float>(y, x);
    const float c = horizontal ? zncc.at<float>(y, x + 1) : zncc.at<float>(y + 1, x);
    const double den = a - 2.0 * b + c;
    return den < 0 ? std::clamp(0.5 * (a - c) / den, -0.5, 0.5) : 0.0;
  };
  // Shift in full resolution px from the template's position in the window.
  double tx = ((win.x0 + at.x + sub(at.x, at.y, true)) - tpl.x0) * sc;
  double ty = ((win.y0 + at.y + sub(at.x, at.y, false)) - tpl.y0) * sc;
  Refine(g, prev_r, cur_r, tx, ty, o, false, ws, &out);
  return out;
}

FaceMotion RefineFaceMotion(const cv::Mat& prev, const cv::Mat& cur, const cv::Rect2d& box,
                            const cv::Point2d& guess, const FaceMotionOptions& o,
                            FaceMotionWorkspace* workspace, const ReducedRegion* prev_reduced,
                            const ReducedRegion* cur_reduced) {
  FaceMotion out;
  const Regions g = MatchRegions(box, guess, o);
  if (!CanMatch(prev, cur, box, g, guess, &out)) return out;
  std::unique_ptr<FaceMotionWorkspace> temporary;
  if (workspace == nullptr) workspace = (temporary = std::make_unique<FaceMotionWorkspace>()).get();
  FaceMotionWorkspace::Buffers& ws = workspace->buffers();
  const double sigma = o.presmooth_sigma_px;
  // Only what the fine step reads: the patch, and the target around the guess.
  const Reduced prev_r = ReduceOrShare(prev, g.level, CutNeed(g.p_r, sigma, false), sigma,
                                       prev_reduced, &ws.prev_reduced);
  const Reduced cur_r =
      ReduceOrShare(cur, g.level, CutNeed(FineCurRect(g, guess.x, guess.y), sigma, false), sigma,
                    cur_reduced, &ws.cur_reduced);
  Refine(g, prev_r, cur_r, guess.x, guess.y, o, true, ws, &out);
  return out;
}

FaceMatchFootprint MatchFootprint(const cv::Rect2d& box, const cv::Point2d& guess,
                                  const FaceMotionOptions& o) {
  const Regions g = MatchRegions(box, guess, o);
  const double sigma = o.presmooth_sigma_px;
  FaceMatchFootprint f;
  f.prev = FullOf(CutNeed(g.p_r, sigma, false) | CutNeed(g.tpl_r, sigma, true), g.level);
  f.cur = FullOf(CutNeed(FineCurBound(g), sigma, false) | CutNeed(g.win_r, sigma, true), g.level);
  return f;
}

FaceMatchFootprint RefineFootprint(const cv::Rect2d& box, const cv::Point2d& guess,
                                   const FaceMotionOptions& o) {
  const Regions g = MatchRegions(box, guess, o);
  const double sigma = o.presmooth_sigma_px;
  FaceMatchFootprint f;
  f.prev = FullOf(CutNeed(g.p_r, sigma, false), g.level);
  f.cur = FullOf(CutNeed(FineCurRect(g, guess.x, guess.y), sigma, false), g.level);
  return f;
}

}  // namespace stereodist
