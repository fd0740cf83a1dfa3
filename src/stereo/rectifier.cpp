#include "stereodist/stereo/rectifier.h"

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "stereodist/base/files.h"
#include "stereodist/io/rectification.h"
#include "stereodist/stereo/remap.h"

namespace stereodist {

namespace {

Error Bad(const std::string& what) {
  return MakeError(ErrorCode::kInvalidArgument, "calibration is not rectifiable: " + what);
}

// 255 where the map point (float maps) falls inside `size`.
cv::Mat InsideMask(const cv::Mat& mapx, const cv::Mat& mapy, cv::Size size) {
  constexpr float kEps = 1e-3f;
  cv::Mat mask(mapx.size(), CV_8U);
  for (int y = 0; y < mapx.rows; ++y) {
    const float* mx = mapx.ptr<float>(y);
    const float* my = mapy.ptr<float>(y);
    uint8_t* m = mask.ptr<uint8_t>(y);
    for (int x = 0; x < mapx.cols; ++x) {
      // The tolerance keeps the edge pixels of an identity map (float rounding) inside.
      const bool inside = mx[x] >= -kEps && my[x] >= -kEps && mx[x] <= size.width - 1.f + kEps &&
                          my[x] <= size.height - 1.f + kEps;
      m[x] = inside ? 255 : 0;
    }
  }
  return mask;
}

// New P1 P2 Q (kFullLeft): the focal length at which the whole left view just fits the
// image, each side centred on its own view, rows shared.
Status FullLeftView(StereoCalibration* c) {
  const cv::Size size = c->image_size;
  cv::Rect2d left, right;
  try {
    left = RectifiedBounds(c->M1, c->D1, c->R1, size);
    right = RectifiedBounds(c->M2, c->D2, c->R2, size);
  } catch (const cv::Exception& e) {
    return Bad(std::string("cannot project the image border: ") + e.err);
  }
  if (!(left.width > 0 && left.height > 0 && right.width > 0)) {
    return Bad("the left view has no extent");
  }
  const double f = std::min((size.width - 1) / left.width, (size.height - 1) / left.height);
  if (!std::isfinite(f) || f <= 0) return Bad("no focal length fits the left view");
  const double cx1 = (size.width - 1) / 2.0 - f * (left.x + left.width / 2);
  const double cy = (size.height - 1) / 2.0 - f * (left.y + left.height / 2);
  const double cx2 = (size.width - 1) / 2.0 - f * (right.x + right.width / 2);
  // The rectified baseline (x of the right camera in the rectified left frame, < 0 for a
  // right camera on the right) is a property of R1 R2 T, not of the new camera matrix.
  const double tx = c->P2.at<double>(0, 3) / c->P2.at<double>(0, 0);
  c->P1 = (cv::Mat_<double>(3, 4) << f, 0, cx1, 0, 0, f, cy, 0, 0, 0, 1, 0);
  c->P2 = (cv::Mat_<double>(3, 4) << f, 0, cx2, f * tx, 0, f, cy, 0, 0, 0, 1, 0);
  c->Q = (cv::Mat_<double>(4, 4) << 1, 0, 0, -cx1, 0, 1, 0, -cy, 0, 0, 0, f, 0, 0, -1.0 / tx,
          (cx1 - cx2) / tx);
  return OkStatus();
}

// Maps of the 1/4 scale rectification (RectifyQuarter): small pixel (u, v) is the 4x4 block of
// the rectified image centred on (4u + 1.5, 4v + 1.5); its source is the float maps' point
// there (bilinear between the four central samples), in px of the raw image averaged over
// 2x2 blocks (whose pixel i is centred on raw 2i + 0.5). Odd sizes use the actual ratios.
void QuarterMaps(const cv::Mat& mapx, const cv::Mat& mapy, cv::Mat* map1, cv::Mat* map2) {
  const cv::Size small(mapx.cols / 4, mapx.rows / 4), half(mapx.cols / 2, mapx.rows / 2);
  if (small.width < 1 || small.height < 1) return;
  const double sx = static_cast<double>(mapx.cols) / small.width;
  const double sy = static_cast<double>(mapx.rows) / small.height;
  const double hx = static_cast<double>(mapx.cols) / half.width;
  const double hy = static_cast<double>(mapx.rows) / half.height;
  cv::Mat qx(small, CV_32FC1), qy(small, CV_32FC1);
  auto sample = [](const cv::Mat& m, double x, double y) {
    const int x0 = std::clamp(static_cast<int>(std::floor(x)), 0, m.cols - 2);
    const int y0 = std::clamp(static_cast<int>(std::floor(y)), 0, m.rows - 2);
    const double tx = x - x0, ty = y - y0;
    const double a = m.at<float>(y0, x0), b = m.at<float>(y0, x0 + 1);
    const double c = m.at<float>(y0 + 1, x0), d = m.at<float>(y0 + 1, x0 + 1);
    return (a * (1 - tx) + b * tx) * (1 - ty) + (c * (1 - tx) + d * tx) * ty;
  };
  for (int v = 0; v < small.height; ++v) {
    for (int u = 0; u < small.width; ++u) {
      const double x = (u + 0.5) * sx - 0.5, y = (v + 0.5) * sy - 0.5;
      qx.at<float>(v, u) = static_cast<float>((sample(mapx, x, y) + 0.5) / hx - 0.5);
      qy.at<float>(v, u) = static_cast<float>((sample(mapy, x, y) + 0.5) / hy - 0.5);
    }
  }
  cv::convertMaps(qx, qy, *map1, *map2, CV_16SC2, false);
}

Status CheckGeometry(const StereoCalibration& calib, const StereoGeometry& g) {
  const double f2 = calib.P2.at<double>(0, 0);
  const double fy2 = calib.P2.at<double>(1, 1);
  const double cy2 = calib.P2.at<double>(1, 2);
  if (!(g.focal_px > 0) || !(g.focal_y_px > 0)) return Bad("P1 has no positive focal length");
  if (std::abs(f2 - g.focal_px) > 1e-6 * g.focal_px ||
      std::abs(fy2 - g.focal_y_px) > 1e-6 * g.focal_y_px) {
    return Bad("P1 and P2 have different focal lengths");
  }
  if (std::abs(cy2 - g.cy_px) > 0.5) {
    return Bad("P1 and P2 have different cy (rows do not correspond)");
  }
  if (std::abs(calib.P2.at<double>(1, 3)) > 1e-9 * std::abs(calib.P2.at<double>(0, 3)) + 1e-12) {
    return Bad("P2 describes a vertical rig; the cameras must be side by side");
  }
  if (!(g.baseline_m > 0)) {
    return Bad("the right camera is not to the right of the left one (P2[0][3] must be < 0)");
  }
  return OkStatus();
}

}  // namespace

bool RectifierOptions::IsValid(std::string* error) const {
  if (border_mode != cv::BORDER_REPLICATE && border_mode != cv::BORDER_CONSTANT) {
    if (error != nullptr) {
      *error = "rectifier border_mode must be BORDER_REPLICATE or BORDER_CONSTANT";
    }
    return false;
  }
  return true;
}

Result<Rectifier> Rectifier::Create(const StereoCalibration& calib) {
  return Create(calib, RectifierOptions{});
}

Result<Rectifier> Rectifier::Create(const StereoCalibration& calib,
                                    const RectifierOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) return MakeError(ErrorCode::kInvalidArgument, error);
  if (calib.image_size.width <= 0 || calib.image_size.height <= 0) return Bad("no image size");
  const cv::Mat* mats[] = {&calib.M1, &calib.D1, &calib.M2, &calib.D2,
                           &calib.R1, &calib.R2, &calib.P1, &calib.P2};
  for (const cv::Mat* m : mats) {
    if (m->empty() || m->depth() != CV_64F) return Bad("a matrix is missing");
  }
  if (calib.P1.rows != 3 || calib.P1.cols != 4 || calib.P2.rows != 3 || calib.P2.cols != 4) {
    return Bad("P1/P2 must be 3x4");
  }
  Rectifier r;
  r.options_ = options;
  r.calib_ = calib;
  r.calib_.P1 = calib.P1.clone();
  r.calib_.P2 = calib.P2.clone();
  r.calib_.Q = calib.Q.clone();
  if (options.view == RectifiedView::kFullLeft) {
    if (!(calib.P2.at<double>(0, 0) > 0)) return Bad("P2 has no positive focal length");
    if (Status s = FullLeftView(&r.calib_); !s) return s.error();
  }
  const StereoGeometry g = StereoGeometry::FromCalibration(r.calib_);
  if (options.check_geometry) {
    if (Status s = CheckGeometry(r.calib_, g); !s) return s.error();
  }

  r.image_size_ = calib.image_size;
  r.geometry_ = g;
  const cv::Mat* M[2] = {&r.calib_.M1, &r.calib_.M2};
  const cv::Mat* D[2] = {&r.calib_.D1, &r.calib_.D2};
  const cv::Mat* Rr[2] = {&r.calib_.R1, &r.calib_.R2};
  const cv::Mat* P[2] = {&r.calib_.P1, &r.calib_.P2};
  const char* names[2] = {"left", "right"};
  for (int s = 0; s < 2; ++s) {
    cv::Mat mapx, mapy;
    try {
      cv::initUndistortRectifyMap(*M[s], *D[s], *Rr[s], *P[s], calib.image_size, CV_32FC1, mapx,
                                  mapy);
      const cv::Mat valid = InsideMask(mapx, mapy, calib.image_size);
      r.valid_fraction_[s] =
          static_cast<double>(cv::countNonZero(valid)) / static_cast<double>(valid.total());
      cv::convertMaps(mapx, mapy, r.map1_[s], r.map2_[s], CV_16SC2, false);
      QuarterMaps(mapx, mapy, &r.quarter_map1_[s], &r.quarter_map2_[s]);
    } catch (const cv::Exception& e) {
      return Bad(std::string("cannot compute the ") + names[s] + " maps: " + e.err);
    }
    // A rectification that looks mostly outside the source (a wrong R, a swapped or
    // degenerate calibration) is useless for measuring.
    if (options.check_geometry && r.valid_fraction_[s] < 0.5) {
      return Bad(std::string("the ") + names[s] + " rectified image sees only " +
                 std::to_string(static_cast<int>(100 * r.valid_fraction_[s])) +
                 "% of the camera image");
    }
  }
  return r;
}

cv::Mat Rectifier::ValidMask(Side side) const {
  // Made again from the maps as Create made them (the same float maps, so the same mask):
  // the pipeline never reads it, and kept it would cost a frame's memory per side.
  const int s = static_cast<int>(side);
  const cv::Mat& M = s == 0 ? calib_.M1 : calib_.M2;
  const cv::Mat& D = s == 0 ? calib_.D1 : calib_.D2;
  const cv::Mat& R = s == 0 ? calib_.R1 : calib_.R2;
  const cv::Mat& P = s == 0 ? calib_.P1 : calib_.P2;
  cv::Mat mapx, mapy;
  cv::initUndistortRectifyMap(M, D, R, P, image_size_, CV_32FC1, mapx, mapy);
  return InsideMask(mapx, mapy, image_size_);
}

void Rectifier::RectifyPair(const cv::Mat& raw_left, const cv::Mat& raw_right, cv::Mat* left_rect,
                            cv::Mat* right_rect) const {
  Rectify(Side::kLeft, raw_left, left_rect);
  Rectify(Side::kRight, raw_right, right_rect);
}

void Rectifier::Rectify(Side side, const cv::Mat& raw, cv::Mat* rectified) const {
  const int s = static_cast<int>(side);
  RemapBilinear(raw, map1_[s], map2_[s], options_.border_mode, rectified);
}

void Rectifier::RectifyRoi(Side side, const cv::Mat& raw, const cv::Rect& roi, cv::Mat* out) const {
  const int s = static_cast<int>(side);
  const cv::Rect image(0, 0, image_size_.width, image_size_.height);
  const cv::Rect inside = roi & image;
  out->create(roi.size(), raw.type());
  if (inside.area() <= 0) {
    out->setTo(cv::Scalar::all(0));
    return;
  }
  // The maps hold absolute source coordinates, so remapping a sub-rectangle of the maps
  // rectifies exactly that part of the image.
  if (inside == roi) {  // straight into `out` (remap keeps a destination of the right size)
    RemapBilinear(raw, map1_[s](inside), map2_[s](inside), options_.border_mode, out);
    return;
  }
  cv::Mat part;
  RemapBilinear(raw, map1_[s](inside), map2_[s](inside), options_.border_mode, &part);
  const int top = inside.y - roi.y, left = inside.x - roi.x;
  cv::copyMakeBorder(part, *out, top, roi.height - inside.height - top, left,
                     roi.width - inside.width - left, cv::BORDER_REPLICATE);
}

void Rectifier::RectifyQuarter(Side side, const cv::Mat& raw, cv::Mat* small,
                               cv::Mat* scratch) const {
  const int s = static_cast<int>(side);
  // Averaging 2x2 blocks, then sampling bilinearly at the 4x4 blocks' centres, weighs about
  // the raw pixels the 4x4 block of the rectified image covers (4x4 blocks would blur twice
  // as wide).
  const cv::Size half(image_size_.width / 2, image_size_.height / 2);
  cv::resize(raw, *scratch, half, 0, 0, cv::INTER_AREA);
  RemapBilinear(*scratch, quarter_map1_[s], quarter_map2_[s], options_.border_mode, small);
}

namespace {

// Source point of one map sample (integer part in map1, 1/32 fractions in map2).
cv::Point2d MapSample(const cv::Mat& map1, const cv::Mat& map2, int x, int y) {
  const cv::Vec2s m = map1.at<cv::Vec2s>(y, x);
  const int f = map2.at<uint16_t>(y, x);
  constexpr double kTab = cv::INTER_TAB_SIZE;
  return cv::Point2d(m[0] + (f % cv::INTER_TAB_SIZE) / kTab,
                     m[1] + (f / cv::INTER_TAB_SIZE) / kTab);
}

}  // namespace

cv::Point2d Rectifier::RawFromRectified(Side side, const cv::Point2d& p) const {
  const int s = static_cast<int>(side);
  const double x = std::clamp(p.x, 0.0, image_size_.width - 1.0);
  const double y = std::clamp(p.y, 0.0, image_size_.height - 1.0);
  const int x0 = std::min(static_cast<int>(x), image_size_.width - 2);
  const int y0 = std::min(static_cast<int>(y), image_size_.height - 2);
  const double tx = x - x0, ty = y - y0;
  const cv::Point2d a = MapSample(map1_[s], map2_[s], x0, y0);
  const cv::Point2d b = MapSample(map1_[s], map2_[s], x0 + 1, y0);
  const cv::Point2d c = MapSample(map1_[s], map2_[s], x0, y0 + 1);
  const cv::Point2d d = MapSample(map1_[s], map2_[s], x0 + 1, y0 + 1);
  const cv::Point2d top = a * (1 - tx) + b * tx, bottom = c * (1 - tx) + d * tx;
  // Points outside the image extrapolate the map's local slope.
  return top * (1 - ty) + bottom * ty + cv::Point2d(p.x - x, p.y - y);
}

cv::Point2d Rectifier::RectifiedFromRaw(Side side, const cv::Point2d& p) const {
  const bool left = side == Side::kLeft;
  std::vector<cv::Point2d> in{p}, out;
  cv::undistortPoints(in, out, left ? calib_.M1 : calib_.M2, left ? calib_.D1 : calib_.D2,
                      left ? calib_.R1 : calib_.R2, left ? calib_.P1 : calib_.P2);
  return out[0];
}

namespace {

template <typename Map>
cv::Rect2d MapBox(const cv::Rect2d& b, Map map) {
  const double cx = b.x + 0.5 * b.width, cy = b.y + 0.5 * b.height;
  const double left = map(cv::Point2d(b.x, cy)).x, right = map(cv::Point2d(b.x + b.width, cy)).x;
  const double top = map(cv::Point2d(cx, b.y)).y, bottom = map(cv::Point2d(cx, b.y + b.height)).y;
  return cv::Rect2d(left, top, right - left, bottom - top);
}

}  // namespace

cv::Rect2d Rectifier::RawFromRectifiedBox(Side side, const cv::Rect2d& box) const {
  return MapBox(box, [&](const cv::Point2d& p) { return RawFromRectified(side, p); });
}

cv::Rect2d Rectifier::RectifiedFromRawBox(Side side, const cv::Rect2d& box) const {
  return MapBox(box, [&](const cv::Point2d& p) { return RectifiedFromRaw(side, p); });
}

cv::Rect Rectifier::SourceRect(Side side, const cv::Rect& roi, int margin_px) const {
  const int s = static_cast<int>(side);
  const cv::Rect r = roi & cv::Rect(0, 0, image_size_.width, image_size_.height);
  if (r.area() <= 0) return cv::Rect();
  int x0 = INT32_MAX, y0 = INT32_MAX, x1 = INT32_MIN, y1 = INT32_MIN;
  auto visit = [&](int x, int y) {
    const cv::Vec2s m = map1_[s].at<cv::Vec2s>(y, x);
    x0 = std::min<int>(x0, m[0]);
    y0 = std::min<int>(y0, m[1]);
    x1 = std::max<int>(x1, m[0] + 1);  // the bilinear neighbour
    y1 = std::max<int>(y1, m[1] + 1);
  };
  for (int x = r.x; x < r.br().x; ++x) {
    visit(x, r.y);
    visit(x, r.br().y - 1);
  }
  for (int y = r.y; y < r.br().y; ++y) {
    visit(r.x, y);
    visit(r.br().x - 1, y);
  }
  const cv::Rect src(x0 - margin_px, y0 - margin_px, x1 - x0 + 1 + 2 * margin_px,
                     y1 - y0 + 1 + 2 * margin_px);
  return src & cv::Rect(0, 0, image_size_.width, image_size_.height);
}

}  // namespace stereodist

namespace stereodist {

namespace {

// `roi` of a full-size image (may extend past it: the border is replicated) into `out`.
void CutRegion(const cv::Mat& image, const cv::Rect& roi, cv::Mat* out) {
  const cv::Rect inside = roi & cv::Rect(0, 0, image.cols, image.rows);
  if (inside == roi) {
    image(roi).copyTo(*out);
    return;
  }
  if (inside.area() <= 0) {
    out->create(roi.size(), image.type());
    out->setTo(cv::Scalar::all(0));
    return;
  }
  const int top = inside.y - roi.y, left = inside.x - roi.x;
  cv::copyMakeBorder(image(inside), *out, top, roi.height - inside.height - top, left,
                     roi.width - inside.width - left, cv::BORDER_REPLICATE);
}

}  // namespace

RectifiedPair::RectifiedPair(const Rectifier* rectifier, const cv::Mat& raw_left,
                             const cv::Mat& raw_right, const cv::Mat* rectified_left)
    : rectifier_(rectifier), size_(rectifier->image_size()) {
  raw_[0] = &raw_left;
  raw_[1] = &raw_right;
  rectified_[0] = rectified_left;
}

RectifiedPair::RectifiedPair(const Rectifier* rectifier, PartialRectification* left,
                             const cv::Mat& raw_right)
    : rectifier_(rectifier), partial_left_(left), size_(rectifier->image_size()) {
  raw_[0] = left->raw();
  raw_[1] = &raw_right;
}

RectifiedPair::RectifiedPair(const cv::Mat& rectified_left, const cv::Mat& rectified_right)
    : size_(rectified_left.size()) {
  rectified_[0] = &rectified_left;
  rectified_[1] = &rectified_right;
}

void RectifiedPair::Region(Side side, const cv::Rect& roi, cv::Mat* out) const {
  const int s = static_cast<int>(side);
  if (side == Side::kLeft && partial_left_ != nullptr) {
    partial_left_->Region(roi, out);
    return;
  }
  if (rectified_[s] != nullptr && !rectified_[s]->empty()) {
    CutRegion(*rectified_[s], roi, out);
    return;
  }
  rectifier_->RectifyRoi(side, *raw_[s], roi, out);
}

}  // namespace stereodist

namespace stereodist {

void SubtractRect(const cv::Rect& a, const cv::Rect& b, std::vector<cv::Rect>* out) {
  const cv::Rect i = a & b;
  if (i.area() <= 0) {
    out->push_back(a);
    return;
  }
  if (i.y > a.y) out->emplace_back(a.x, a.y, a.width, i.y - a.y);
  if (i.br().y < a.br().y) out->emplace_back(a.x, i.br().y, a.width, a.br().y - i.br().y);
  if (i.x > a.x) out->emplace_back(a.x, i.y, i.x - a.x, i.height);
  if (i.br().x < a.br().x) out->emplace_back(i.br().x, i.y, a.br().x - i.br().x, i.height);
}

void PartialRectification::Reset(const Rectifier* rectifier, Side side, const cv::Mat* raw) {
  rectifier_ = rectifier;
  side_ = side;
  raw_ = raw;
  buffer_.create(rectifier->image_size(), raw->type());  // reused: no allocation per frame
  rects_.clear();
  whole_ = false;
  pixels_ = 0;
  cpu_ns_ = 0;
  ++frames_;
  if (scramble_) {
    cv::RNG rng(frames_);
    rng.fill(buffer_, cv::RNG::UNIFORM, 0, 256);
  }
}

void PartialRectification::EnsureAll() {
  if (whole_) return;
  const int64_t c0 = StageCpuNs();
  rectifier_->Rectify(side_, *raw_, &buffer_);
  cpu_ns_ += StageCpuNs() - c0;
  const cv::Size size = rectifier_->image_size();
  pixels_ = static_cast<int64_t>(size.area());
  rects_.assign(1, cv::Rect(0, 0, size.width, size.height));
  whole_ = true;
}

void PartialRectification::Ensure(const cv::Rect& roi) {
  if (whole_) return;
  const cv::Size size = rectifier_->image_size();
  todo_.assign(1, roi & cv::Rect(0, 0, size.width, size.height));
  if (todo_[0].area() <= 0) return;
  for (const cv::Rect& done : rects_) {
    rest_.clear();
    for (const cv::Rect& t : todo_) SubtractRect(t, done, &rest_);
    todo_.swap(rest_);
    if (todo_.empty()) return;
  }
  const int64_t c0 = StageCpuNs();
  for (const cv::Rect& t : todo_) {
    if (t.area() <= 0) continue;
    cv::Mat dst = buffer_(t);  // written in place (same size and type: no reallocation)
    rectifier_->RectifyRoi(side_, *raw_, t, &dst);
    rects_.push_back(t);
    pixels_ += t.area();
  }
  cpu_ns_ += StageCpuNs() - c0;
}

void PartialRectification::Region(const cv::Rect& roi, cv::Mat* out) {
  Ensure(roi);
  CutRegion(buffer_, roi, out);
}

}  // namespace stereodist
