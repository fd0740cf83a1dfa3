#include "stereodist/calib/epipolar.h"

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <random>

#include "stereodist/stereo/rectifier.h"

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

std::vector<DyMatch> MatchRectifiedFeatures(const StereoCalibration& calib,
                                            const cv::Mat& left_gray, const cv::Mat& right_gray,
                                            double max_dy_px) {
  std::vector<DyMatch> out;
  // Corners in the rectified left image tracked into the rectified right one (pyramidal
  // Lucas-Kanade, checked by tracking back): sub-pixel matches without a target.
  // Any calibration is shown as it is (this is a diagnostic), black outside the raw images.
  RectifierOptions ro;
  ro.check_geometry = false;
  ro.border_mode = cv::BORDER_CONSTANT;
  Result<Rectifier> rect = Rectifier::Create(calib, ro);
  if (!rect) return out;
  cv::Mat l, r;
  rect->RectifyPair(left_gray, right_gray, &l, &r);
  std::vector<cv::Point2f> pl;
  cv::goodFeaturesToTrack(l, pl, 600, 0.01, 8);
  if (pl.empty()) return out;
  cv::cornerSubPix(l, pl, cv::Size(4, 4), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 1e-3));
  std::vector<cv::Point2f> pr, back;
  std::vector<uint8_t> ok, ok_back;
  std::vector<float> err;
  const cv::TermCriteria crit(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 40, 1e-3);
  cv::calcOpticalFlowPyrLK(l, r, pl, pr, ok, err, cv::Size(21, 21), 4, crit);
  cv::calcOpticalFlowPyrLK(r, l, pr, back, ok_back, err, cv::Size(21, 21), 4, crit);
  for (size_t i = 0; i < pl.size(); ++i) {
    if (!ok[i] || !ok_back[i] || cv::norm(back[i] - pl[i]) > 0.3) continue;
    const double dy = pl[i].y - pr[i].y, d = pl[i].x - pr[i].x;
    if (std::abs(dy) > max_dy_px || d <= 0.0) continue;
    out.push_back({pl[i].x, pl[i].y, dy});
  }
  return out;
}

std::vector<double> ConsistentDy(const std::vector<DyMatch>& m, double inlier_px) {
  std::vector<double> out;
  if (m.size() < 15) return out;
  std::mt19937 rng(12345);
  std::uniform_int_distribution<size_t> pick(0, m.size() - 1);
  std::vector<uint8_t> best;
  size_t best_n = 0;
  for (int it = 0; it < 500; ++it) {
    cv::Matx33d A;
    cv::Vec3d b;
    for (int k = 0; k < 3; ++k) {
      const DyMatch& s = m[pick(rng)];
      A(k, 0) = 1;
      A(k, 1) = s.x;
      A(k, 2) = s.y;
      b[k] = s.dy;
    }
    cv::Vec3d f;
    if (!cv::solve(A, b, f, cv::DECOMP_LU)) continue;
    std::vector<uint8_t> in(m.size());
    size_t n = 0;
    for (size_t i = 0; i < m.size(); ++i) {
      in[i] = std::abs(f[0] + f[1] * m[i].x + f[2] * m[i].y - m[i].dy) < inlier_px;
      n += in[i];
    }
    if (n > best_n) {
      best_n = n;
      best = std::move(in);
    }
  }
  if (best_n < 15) return out;
  for (size_t i = 0; i < m.size(); ++i) {
    if (best[i]) out.push_back(m[i].dy);
  }
  return out;
}

}  // namespace stereodist
