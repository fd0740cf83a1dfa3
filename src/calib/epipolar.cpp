#include "stereodist/calib/epipolar.h"

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

namespace stereodist {

EpipolarStats ComputeEpipolarStats(const std::vector<double>& dy) {
  EpipolarStats s;
  s.points = static_cast<int>(dy.size());
  if (dy.empty()) return s;
  std::vector<double> a;
  a.reserve(dy.size());
  double sum = 0.0, sum_signed = 0.0;
  for (double v : dy) {
    a.push_back(std::abs(v));
    sum += std::abs(v);
    sum_signed += v;
  }
  std::sort(a.begin(), a.end());
  auto pct = [&](double q) {
    double pos = q * (a.size() - 1);
    size_t i = static_cast<size_t>(pos);
    double f = pos - i;
    return i + 1 < a.size() ? a[i] * (1 - f) + a[i + 1] * f : a[i];
  };
  s.mean_px = sum / a.size();
  s.mean_signed_px = sum_signed / a.size();
  s.median_px = pct(0.5);
  s.p95_px = pct(0.95);
  s.max_px = a.back();
  return s;
}

std::vector<double> RectifiedDy(const StereoCalibration& c, const std::vector<cv::Point2f>& left,
                                const std::vector<cv::Point2f>& right) {
  std::vector<double> dy;
  if (left.empty() || left.size() != right.size()) return dy;
  std::vector<cv::Point2f> l, r;
  cv::undistortPoints(left, l, c.M1, c.D1, c.R1, c.P1);
  cv::undistortPoints(right, r, c.M2, c.D2, c.R2, c.P2);
  dy.reserve(l.size());
  for (size_t i = 0; i < l.size(); ++i) dy.push_back(l[i].y - r[i].y);
  return dy;
}

void Rectifier::Init(const StereoCalibration& c) {
  cv::initUndistortRectifyMap(c.M1, c.D1, c.R1, c.P1, c.image_size, CV_16SC2, map1[0], map2[0]);
  cv::initUndistortRectifyMap(c.M2, c.D2, c.R2, c.P2, c.image_size, CV_16SC2, map1[1], map2[1]);
}

void Rectifier::Rectify(const cv::Mat& left, const cv::Mat& right, cv::Mat* lr, cv::Mat* rr) const {
  cv::remap(left, *lr, map1[0], map2[0], cv::INTER_LINEAR);
  cv::remap(right, *rr, map1[1], map2[1], cv::INTER_LINEAR);
}

std::vector<double> FeatureDy(const StereoCalibration& calib, const cv::Mat& left_gray,
                              const cv::Mat& right_gray, double max_dy_px) {
  std::vector<double> out;
  // Features on the raw images, matched, then their positions rectified point by point: no
  // interpolation of the images, and the same mapping the pipeline uses.
  cv::Ptr<cv::ORB> orb = cv::ORB::create(2000);
  std::vector<cv::KeyPoint> kl, kr;
  cv::Mat dl, dr;
  orb->detectAndCompute(left_gray, cv::noArray(), kl, dl);
  orb->detectAndCompute(right_gray, cv::noArray(), kr, dr);
  if (kl.size() < 20 || kr.size() < 20) return out;
  cv::BFMatcher matcher(cv::NORM_HAMMING, /*crossCheck=*/true);
  std::vector<cv::DMatch> matches;
  matcher.match(dl, dr, matches);
  if (matches.size() < 20) return out;
  std::vector<cv::Point2f> pl, pr;
  for (const auto& m : matches) {
    pl.push_back(kl[m.queryIdx].pt);
    pr.push_back(kr[m.trainIdx].pt);
  }
  std::vector<cv::Point2f> ul, ur;
  cv::undistortPoints(pl, ul, calib.M1, calib.D1, calib.R1, calib.P1);
  cv::undistortPoints(pr, ur, calib.M2, calib.D2, calib.R2, calib.P2);
  // Keep matches in the search band with positive disparity, then RANSAC on F in rectified
  // coordinates to drop wrong matches without assuming the rectification is right.
  std::vector<cv::Point2f> bl, br;
  for (size_t i = 0; i < ul.size(); ++i) {
    double d = ul[i].x - ur[i].x;
    if (std::abs(ul[i].y - ur[i].y) <= max_dy_px && d > 0.0) {
      bl.push_back(ul[i]);
      br.push_back(ur[i]);
    }
  }
  if (bl.size() < 15) return out;
  std::vector<uint8_t> inlier;
  cv::Mat F;
  try {
    F = cv::findFundamentalMat(bl, br, cv::FM_RANSAC, 1.0, 0.999, inlier);
  } catch (const cv::Exception&) {
    return out;
  }
  if (F.empty()) return out;
  for (size_t i = 0; i < bl.size(); ++i) {
    if (inlier[i]) out.push_back(bl[i].y - br[i].y);
  }
  if (out.size() < 15) out.clear();
  return out;
}

}  // namespace stereodist
