#include "stereodist/stereo/face_motion.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <vector>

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
  // Bilinear sample at level coordinates (must be Inside).
  float At(const cv::Mat& m, double x, double y) const {
    const double fx = x - x0, fy = y - y0;
    const int ix = static_cast<int>(fx), iy = static_cast<int>(fy);
    const float ax = static_cast<float>(fx - ix), ay = static_cast<float>(fy - iy);
    const float* r0 = m.ptr<float>(iy) + ix;
    const float* r1 = m.ptr<float>(iy + 1) + ix;
    return (1 - ay) * ((1 - ax) * r0[0] + ax * r0[1]) + ay * ((1 - ax) * r1[0] + ax * r1[1]);
  }
};

// Level `level` image of the level-coordinate rectangle `lroi` of `src`; parts outside the
// source replicate its border. `sigma` (level px) smooths after the reduction.
Level FetchLevel(const cv::Mat& src, int level, const cv::Rect& lroi, double sigma) {
  const int s = 1 << level;
  const int pad = 3 + (sigma > 0 ? static_cast<int>(std::ceil(3 * sigma)) : 0);
  const cv::Rect padded(lroi.x - pad, lroi.y - pad, lroi.width + 2 * pad, lroi.height + 2 * pad);
  const cv::Rect full(padded.x * s, padded.y * s, padded.width * s, padded.height * s);
  const cv::Rect inside = full & cv::Rect(0, 0, src.cols, src.rows);
  cv::Mat region;
  if (inside.area() > 0) {
    cv::copyMakeBorder(src(inside), region, inside.y - full.y,
                       full.y + full.height - inside.y - inside.height, inside.x - full.x,
                       full.x + full.width - inside.x - inside.width, cv::BORDER_REPLICATE);
  } else {
    region = cv::Mat::zeros(full.size(), src.type());
  }
  cv::Mat f;
  region.convertTo(f, CV_32F);
  for (int l = 0; l < level; ++l) cv::pyrDown(f, f);
  if (sigma > 0) cv::GaussianBlur(f, f, cv::Size(0, 0), sigma, sigma, cv::BORDER_REPLICATE);
  Level out;
  out.img = f(cv::Rect(pad, pad, lroi.width, lroi.height)).clone();
  out.x0 = lroi.x;
  out.y0 = lroi.y;
  return out;
}

cv::Rect LevelRect(double x0, double y0, double x1, double y1, int s) {
  const int a = static_cast<int>(std::floor(x0 / s)), b = static_cast<int>(std::floor(y0 / s));
  const int c = static_cast<int>(std::ceil(x1 / s)), d = static_cast<int>(std::ceil(y1 / s));
  return cv::Rect(a, b, std::max(c - a + 1, 1), std::max(d - b + 1, 1));
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<long>(mid), v.end());
  return v[mid];
}

}  // namespace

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
  if (!(inner_width_frac > 0 && inner_width_frac <= 1))
    return fail("inner_width_frac must be in (0, 1]");
  if (!(inner_height_frac > 0 && inner_height_frac <= 1))
    return fail("inner_height_frac must be in (0, 1]");
  if (!(inner_center_y_frac >= 0 && inner_center_y_frac <= 1))
    return fail("inner_center_y_frac must be in [0, 1]");
  if (max_inner_width_px < 16 || max_inner_width_px > 256)
    return fail("max_inner_width_px must be in [16, 256]");
  if (!(max_shift_frac > 0 && max_shift_frac <= 1)) return fail("max_shift_frac must be in (0, 1]");
  if (iterations < 1 || iterations > 100) return fail("iterations must be in [1, 100]");
  if (!(presmooth_sigma_px >= 0 && presmooth_sigma_px <= 5))
    return fail("presmooth_sigma_px must be in [0, 5]");
  if (!(min_zncc >= -1 && min_zncc < 1)) return fail("min_zncc must be in [-1, 1)");
  if (!(max_scale_change > 0 && max_scale_change < 1))
    return fail("max_scale_change must be in (0, 1)");
  return true;
}

FaceMotion MatchFaceBetweenFrames(const cv::Mat& prev, const cv::Mat& cur, const cv::Rect2d& box,
                                  const cv::Point2d& guess, const FaceMotionOptions& o) {
  FaceMotion out;
  out.center_px = cv::Point2d(box.x + 0.5 * box.width - 0.5, box.y + 0.5 * box.height - 0.5);
  if (prev.empty() || cur.empty() || prev.type() != CV_8UC1 || cur.type() != CV_8UC1 ||
      box.width < 8 || box.height < 8) {
    out.status = FaceMotionStatus::kNoMatch;
    return out;
  }
  const double iw = box.width * o.inner_width_frac, ih = box.height * o.inner_height_frac;
  const double icx = out.center_px.x, icy = box.y + o.inner_center_y_frac * box.height - 0.5;
  // The face must be mostly inside both images.
  const cv::Rect2d inner(icx - iw / 2, icy - ih / 2, iw, ih);
  const cv::Rect2d img(0, 0, prev.cols, prev.rows);
  const cv::Rect2d moved(inner.x + guess.x, inner.y + guess.y, iw, ih);
  if ((inner & img).area() < 0.8 * inner.area() || (moved & img).area() < 0.5 * inner.area()) {
    out.status = FaceMotionStatus::kOutsideImage;
    return out;
  }
  int level = 0;
  while (iw / (1 << level) > o.max_inner_width_px && level < 5) ++level;
  out.level = level;
  const int s = 1 << level;

  // (1) Coarse: ZNCC template matching one level down, around the guess.
  const int lc = level + 1, sc = 1 << lc;
  const double search = o.max_shift_frac * box.width;
  const cv::Rect tpl_r = LevelRect(inner.x, inner.y, inner.x + iw, inner.y + ih, sc);
  const cv::Rect win_r =
      LevelRect(inner.x + guess.x - search, inner.y + guess.y - search,
                inner.x + iw + guess.x + search, inner.y + ih + guess.y + search, sc);
  const Level tpl = FetchLevel(prev, lc, tpl_r, o.presmooth_sigma_px);
  const Level win = FetchLevel(cur, lc, win_r, o.presmooth_sigma_px);
  cv::Scalar mean, stddev;
  cv::meanStdDev(tpl.img, mean, stddev);
  if (stddev[0] < 1.5) {
    out.status = FaceMotionStatus::kNoTexture;
    return out;
  }
  cv::Mat zncc;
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

  // (2) Gauss-Newton at `level` on the whole inner patch.
  const cv::Rect p_r = LevelRect(inner.x, inner.y, inner.x + iw - 1, inner.y + ih - 1, s);
  const Level P = FetchLevel(prev, level, p_r, o.presmooth_sigma_px);
  const double reach = 0.5 * std::max(iw, ih) * o.max_scale_change + 2.0 * s;
  const cv::Rect c_r = LevelRect(inner.x + tx - reach, inner.y + ty - reach,
                                 inner.x + iw + tx + reach, inner.y + ih + ty + reach, s);
  const Level C = FetchLevel(cur, level, c_r, o.presmooth_sigma_px);
  cv::Mat gx, gy;
  cv::Sobel(C.img, gx, CV_32F, 1, 0, 3, 1.0 / 8.0);
  cv::Sobel(C.img, gy, CV_32F, 0, 1, 3, 1.0 / 8.0);
  const double cxl = out.center_px.x / s, cyl = out.center_px.y / s;
  struct Px {
    double dx, dy;  // level offsets from the centre
    float p;        // prev value
    int block;
  };
  std::vector<Px> px;
  px.reserve(static_cast<size_t>(P.img.total()));
  const int bcols = (P.img.cols + 3) / 4;
  for (int y = 0; y < P.img.rows; ++y) {
    for (int x = 0; x < P.img.cols; ++x) {
      px.push_back(
          {P.x0 + x - cxl, P.y0 + y - cyl, P.img.at<float>(y, x), (y / 4) * bcols + x / 4});
    }
  }
  const int n = static_cast<int>(px.size());
  // Parameters: t (level px, 2), log scale, gain, offset.
  Eigen::Matrix<double, 5, 1> q;
  q << tx / s, ty / s, 0.0, 1.0, 0.0;
  std::vector<double> r(n), w(n, 1.0);
  std::vector<Eigen::Matrix<double, 5, 1>> J(n);
  Eigen::Matrix<double, 5, 5> H;
  double res_scale = 1.0;
  int used = 0;
  bool converged = false;
  for (int it = 0; it < o.iterations; ++it) {
    out.iterations = it + 1;
    const double sc_ = std::exp(q(2));
    H.setZero();
    Eigen::Matrix<double, 5, 1> g = Eigen::Matrix<double, 5, 1>::Zero();
    std::vector<double> absr;
    absr.reserve(n);
    used = 0;
    for (int i = 0; i < n; ++i) {
      const double X = cxl + sc_ * px[i].dx + q(0), Y = cyl + sc_ * px[i].dy + q(1);
      if (!C.Inside(X, Y)) {
        w[i] = 0.0;
        continue;
      }
      const double I = C.At(C.img, X, Y), Ix = C.At(gx, X, Y), Iy = C.At(gy, X, Y);
      r[i] = I - (q(3) * px[i].p + q(4));
      J[i] << Ix, Iy, sc_ * (Ix * px[i].dx + Iy * px[i].dy), -px[i].p, -1.0;
      absr.push_back(std::abs(r[i]));
      ++used;
    }
    if (used < std::max(30, n / 2)) {
      out.status = FaceMotionStatus::kOutsideImage;
      return out;
    }
    res_scale = std::max(1.4826 * Median(absr), 0.3);
    const double k = 1.345 * res_scale;  // Huber
    for (int i = 0; i < n; ++i) {
      const double X = cxl + sc_ * px[i].dx + q(0), Y = cyl + sc_ * px[i].dy + q(1);
      if (!C.Inside(X, Y)) continue;
      w[i] = std::abs(r[i]) <= k ? 1.0 : k / std::abs(r[i]);
      H += w[i] * J[i] * J[i].transpose();
      g += w[i] * J[i] * r[i];
    }
    H.diagonal().array() += 1e-6;
    const Eigen::Matrix<double, 5, 1> step = -H.ldlt().solve(g);
    q += step;
    if (!(std::abs(q(2)) < std::log1p(o.max_scale_change)) ||
        std::hypot(q(0) * s - tx, q(1) * s - ty) > search + 2.0 * s) {
      out.status = FaceMotionStatus::kNoMatch;
      return out;
    }
    if (std::abs(step(0)) < 1e-4 && std::abs(step(1)) < 1e-4 && std::abs(step(2)) < 1e-5) {
      converged = true;
      break;
    }
  }
  (void)converged;  // a slow last step still gives a usable estimate; sigma says how good

  // (3) Cluster-robust covariance over 4x4 level-pixel blocks, and the final correlation.
  const int nblocks = bcols * ((P.img.rows + 3) / 4);
  std::vector<Eigen::Matrix<double, 5, 1>> gb(nblocks, Eigen::Matrix<double, 5, 1>::Zero());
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
  const Eigen::Matrix<double, 5, 5> Hinv = H.inverse();
  Eigen::Matrix<double, 5, 5> cov = Hinv * meat * Hinv;
  if (nb_used > 6) cov *= static_cast<double>(nb_used) / (nb_used - 5);
  const double vp = spp - sp * sp / m, vc = scc - sc2 * sc2 / m;
  out.zncc = vp > 0 && vc > 0 ? (spc - sp * sc2 / m) / std::sqrt(vp * vc) : 0.0;
  if (!(out.zncc >= o.min_zncc)) {
    out.status = FaceMotionStatus::kNoMatch;
    return out;
  }
  out.shift_px = cv::Point2d(q(0) * s, q(1) * s);
  out.scale = std::exp(q(2));
  out.shift_sigma_px = s * std::sqrt(std::max(0.5 * (cov(0, 0) + cov(1, 1)), 0.0));
  out.scale_sigma = out.scale * std::sqrt(std::max(cov(2, 2), 0.0));
  out.status = FaceMotionStatus::kOk;
  return out;
}

}  // namespace stereodist
