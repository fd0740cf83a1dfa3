// Stage 1 of the face disparity measurement, scale: the measuring level and the regions of a
// face, and the level images fetched for them.
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <utility>

#include "roi_disparity_stages.h"
#include "stereodist/stereo/roi_disparity.h"

namespace stereodist {

namespace {

// FetchLevel's padding (level px) around a region fetched at `level` smoothed with `sigma`.
int FetchPad(int level, double sigma) {
  return (sigma > 0 ? static_cast<int>(std::ceil(3.0 * sigma)) : 0) + (level > 0 ? 3 : 0);
}

cv::Rect Grown(const cv::Rect& r, int pad) {
  return cv::Rect(r.x - pad, r.y - pad, r.width + 2 * pad, r.height + 2 * pad);
}

}  // namespace

namespace roi {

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

LevelImage FetchLevelInto(const RectifiedPair& pair, Side side, int level, const cv::Rect& lroi,
                          double sigma, FetchBuffers* fb, const FetchBuffers* from) {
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

}  // namespace roi

using roi::RefineLeftRect;
using roi::RefineRightRect;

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
  roi::FetchBuffers fb;
  LevelImage li = roi::FetchLevelInto(pair, side, level, lroi, sigma, &fb);
  // The same part of an image of its own (the buffers go out of scope).
  cv::Size whole;
  cv::Point at;
  li.img.locateROI(whole, at);
  const cv::Mat own = cv::Mat(whole, CV_32F, const_cast<uchar*>(li.img.datastart)).clone();
  li.img = own(cv::Rect(at, li.img.size()));
  return li;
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

}  // namespace stereodist
