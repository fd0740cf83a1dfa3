#include "stereodist/stereo/rectifier.h"

#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

namespace stereodist {

namespace {

Error Bad(const std::string& what) {
  return MakeError(ErrorCode::kInvalidArgument, "calibration is not rectifiable: " + what);
}

// Fraction of map points (float maps) that fall inside `size`.
double InsideFraction(const cv::Mat& mapx, const cv::Mat& mapy, cv::Size size) {
  size_t inside = 0;
  for (int y = 0; y < mapx.rows; ++y) {
    const float* mx = mapx.ptr<float>(y);
    const float* my = mapy.ptr<float>(y);
    for (int x = 0; x < mapx.cols; ++x) {
      if (mx[x] >= 0.f && my[x] >= 0.f && mx[x] <= size.width - 1.f && my[x] <= size.height - 1.f) {
        ++inside;
      }
    }
  }
  return static_cast<double>(inside) / static_cast<double>(mapx.total());
}

}  // namespace

Result<Rectifier> Rectifier::Create(const StereoCalibration& calib) {
  if (calib.image_size.width <= 0 || calib.image_size.height <= 0) return Bad("no image size");
  const cv::Mat* mats[] = {&calib.M1, &calib.D1, &calib.M2, &calib.D2,
                           &calib.R1, &calib.R2, &calib.P1, &calib.P2};
  for (const cv::Mat* m : mats) {
    if (m->empty() || m->depth() != CV_64F) return Bad("a matrix is missing");
  }
  if (calib.P1.rows != 3 || calib.P1.cols != 4 || calib.P2.rows != 3 || calib.P2.cols != 4) {
    return Bad("P1/P2 must be 3x4");
  }
  const StereoGeometry g = StereoGeometry::FromCalibration(calib);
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

  Rectifier r;
  r.image_size_ = calib.image_size;
  r.geometry_ = g;
  const cv::Mat* M[2] = {&calib.M1, &calib.M2};
  const cv::Mat* D[2] = {&calib.D1, &calib.D2};
  const cv::Mat* Rr[2] = {&calib.R1, &calib.R2};
  const cv::Mat* P[2] = {&calib.P1, &calib.P2};
  const char* names[2] = {"left", "right"};
  for (int s = 0; s < 2; ++s) {
    cv::Mat mapx, mapy;
    try {
      cv::initUndistortRectifyMap(*M[s], *D[s], *Rr[s], *P[s], calib.image_size, CV_32FC1, mapx,
                                  mapy);
      r.valid_fraction_[s] = InsideFraction(mapx, mapy, calib.image_size);
      cv::convertMaps(mapx, mapy, r.map1_[s], r.map2_[s], CV_16SC2, false);
    } catch (const cv::Exception& e) {
      return Bad(std::string("cannot compute the ") + names[s] + " maps: " + e.err);
    }
    // A rectification that looks mostly outside the source (a wrong R, a swapped or
    // degenerate calibration) is useless for measuring.
    if (r.valid_fraction_[s] < 0.5) {
      return Bad(std::string("the ") + names[s] + " rectified image sees only " +
                 std::to_string(static_cast<int>(100 * r.valid_fraction_[s])) +
                 "% of the camera image");
    }
  }
  return r;
}

void Rectifier::Rectify(Side side, const cv::Mat& raw, cv::Mat* rectified) const {
  const int s = static_cast<int>(side);
  cv::remap(raw, *rectified, map1_[s], map2_[s], cv::INTER_LINEAR, cv::BORDER_REPLICATE);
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
  cv::Mat part;
  cv::remap(raw, part, map1_[s](inside), map2_[s](inside), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  if (inside == roi) {
    part.copyTo(*out);
    return;
  }
  const int top = inside.y - roi.y, left = inside.x - roi.x;
  cv::copyMakeBorder(part, *out, top, roi.height - inside.height - top, left,
                     roi.width - inside.width - left, cv::BORDER_REPLICATE);
}

}  // namespace stereodist

namespace stereodist {

RectifiedPair::RectifiedPair(const Rectifier* rectifier, const cv::Mat& raw_left,
                             const cv::Mat& raw_right, const cv::Mat* rectified_left)
    : rectifier_(rectifier), size_(rectifier->image_size()) {
  raw_[0] = &raw_left;
  raw_[1] = &raw_right;
  rectified_[0] = rectified_left;
}

RectifiedPair::RectifiedPair(const cv::Mat& rectified_left, const cv::Mat& rectified_right)
    : size_(rectified_left.size()) {
  rectified_[0] = &rectified_left;
  rectified_[1] = &rectified_right;
}

void RectifiedPair::Region(Side side, const cv::Rect& roi, cv::Mat* out) const {
  const int s = static_cast<int>(side);
  if (rectified_[s] != nullptr && !rectified_[s]->empty()) {
    const cv::Rect image(0, 0, size_.width, size_.height);
    const cv::Rect inside = roi & image;
    if (inside == roi) {
      rectified_[s]->operator()(roi).copyTo(*out);
      return;
    }
    if (inside.area() <= 0) {
      out->create(roi.size(), rectified_[s]->type());
      out->setTo(cv::Scalar::all(0));
      return;
    }
    const int top = inside.y - roi.y, left = inside.x - roi.x;
    cv::copyMakeBorder(rectified_[s]->operator()(inside), *out, top,
                       roi.height - inside.height - top, left, roi.width - inside.width - left,
                       cv::BORDER_REPLICATE);
    return;
  }
  rectifier_->RectifyRoi(side, *raw_[s], roi, out);
}

}  // namespace stereodist
