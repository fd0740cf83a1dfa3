// Helpers shared by the stereo tests: synthetic calibrations and textured pairs with a known
// disparity.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <functional>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "stereodist/io/calibration.h"

namespace stereodist::testing {

// The bits of a double, to compare results to the last bit (also -0.0 and NaN).
inline uint64_t Bits(double x) {
  uint64_t b;
  std::memcpy(&b, &x, sizeof b);
  return b;
}

// A 640x480 pair, f = 600 px, baseline 60 mm, optionally with distortion and a small
// relative rotation, rectified with stereoRectify (alpha 0).
inline StereoCalibration MakeCalibration(bool distorted, double baseline_m = 0.06) {
  StereoCalibration c;
  c.image_size = cv::Size(640, 480);
  c.M1 = (cv::Mat_<double>(3, 3) << 600, 0, 322, 0, 600, 238, 0, 0, 1);
  c.M2 = (cv::Mat_<double>(3, 3) << 604, 0, 316, 0, 604, 243, 0, 0, 1);
  c.D1 = cv::Mat::zeros(1, 5, CV_64F);
  c.D2 = cv::Mat::zeros(1, 5, CV_64F);
  cv::Mat rvec = (cv::Mat_<double>(3, 1) << 0, 0, 0);
  if (distorted) {
    c.D1 = (cv::Mat_<double>(1, 5) << -0.08, 0.05, 0.0005, -0.0003, 0);
    c.D2 = (cv::Mat_<double>(1, 5) << -0.06, 0.03, -0.0004, 0.0002, 0);
    rvec = (cv::Mat_<double>(3, 1) << 0.004, -0.01, 0.003);
  }
  cv::Rodrigues(rvec, c.R);
  c.T = (cv::Mat_<double>(3, 1) << -baseline_m, 0.0004, 0.0002);
  cv::stereoRectify(c.M1, c.D1, c.M2, c.D2, c.image_size, c.R, c.T, c.R1, c.R2, c.P1, c.P2, c.Q,
                    cv::CALIB_ZERO_DISPARITY, 0.0, c.image_size);
  return c;
}

// Band-limited random texture (grey levels around 128).
inline cv::Mat MakeTexture(cv::Size size, uint64_t seed, double blur_sigma = 1.2) {
  cv::RNG rng(seed);
  cv::Mat noise(size, CV_32F);
  rng.fill(noise, cv::RNG::NORMAL, 0.0, 1.0);
  cv::GaussianBlur(noise, noise, cv::Size(0, 0), blur_sigma);
  cv::Scalar mean, sd;
  cv::meanStdDev(noise, mean, sd);
  cv::Mat t;
  noise.convertTo(t, CV_32F, 40.0 / sd[0], 128.0 - 40.0 * mean[0] / sd[0]);
  return t;
}

// A continuous random texture: a sum of Gaussian blobs that can be sampled exactly at any
// position, so a shifted view has no interpolation error. About one blob per 4 px^2.
class BlobTexture {
 public:
  BlobTexture(cv::Size size, uint64_t seed, double min_sigma = 1.2, double max_sigma = 3.0)
      : cols_((size.width + 200) / kCell + 1), rows_((size.height + 40) / kCell + 1) {
    cv::RNG rng(seed);
    cells_.resize(static_cast<size_t>(cols_ * rows_));
    const int n = (size.width + 200) * (size.height + 40) / 4;
    for (int i = 0; i < n; ++i) {
      Blob b{rng.uniform(-20.0, size.width + 180.0), rng.uniform(-20.0, size.height + 20.0),
             rng.uniform(min_sigma, max_sigma), rng.uniform(-22.0, 22.0)};
      cells_[Cell(b.x, b.y)].push_back(b);
    }
  }
  double At(double x, double y) const {
    const int cx = static_cast<int>(std::floor((x + 20.0) / kCell));
    const int cy = static_cast<int>(std::floor((y + 20.0) / kCell));
    double v = 128.0;
    for (int j = std::max(0, cy - 1); j <= std::min(rows_ - 1, cy + 1); ++j) {
      for (int i = std::max(0, cx - 1); i <= std::min(cols_ - 1, cx + 1); ++i) {
        for (const Blob& b : cells_[static_cast<size_t>(j * cols_ + i)]) {
          const double dx = x - b.x, dy = y - b.y;
          v += b.a * std::exp(-(dx * dx + dy * dy) / (2 * b.s * b.s));
        }
      }
    }
    return v;
  }
  // Renders texture(x + shift(x, y), y) inside `region` (grey 128 elsewhere).
  cv::Mat Render(cv::Size size, const cv::Rect& region,
                 const std::function<double(double, double)>& shift) const {
    cv::Mat out(size, CV_32F, cv::Scalar(128));
    const cv::Rect r = region & cv::Rect(0, 0, size.width, size.height);
    for (int y = r.y; y < r.y + r.height; ++y) {
      for (int x = r.x; x < r.x + r.width; ++x) {
        out.at<float>(y, x) = static_cast<float>(At(x + shift(x, y), y));
      }
    }
    return out;
  }

 private:
  static constexpr int kCell = 12;  // >= 4 sigma: blobs further than one cell are negligible
  struct Blob {
    double x, y, s, a;
  };
  size_t Cell(double x, double y) const {
    const int cx = std::clamp(static_cast<int>(std::floor((x + 20.0) / kCell)), 0, cols_ - 1);
    const int cy = std::clamp(static_cast<int>(std::floor((y + 20.0) / kCell)), 0, rows_ - 1);
    return static_cast<size_t>(cy * cols_ + cx);
  }
  int cols_, rows_;
  std::vector<std::vector<Blob>> cells_;
};

// left(x, y) = texture(x, y); right(x, y) = gain * texture(x + d(x, y), y) + offset, each with
// Gaussian noise; both CV_8U. `disparity` is a function of right-image pixel coordinates.
// Only `region` is textured (the rest is flat grey) to keep the tests fast.
inline void MakePair(const BlobTexture& texture, cv::Size size, const cv::Rect& region,
                     const std::function<double(double, double)>& disparity, double gain,
                     double offset, double noise_sigma, uint64_t seed, cv::Mat* left,
                     cv::Mat* right) {
  cv::Mat l = texture.Render(size, region, [](double, double) { return 0.0; });
  cv::Mat r = texture.Render(size, region, disparity);
  cv::RNG rng(seed);
  cv::Mat nl(size, CV_32F), nr(size, CV_32F);
  rng.fill(nl, cv::RNG::NORMAL, 0.0, noise_sigma);
  rng.fill(nr, cv::RNG::NORMAL, 0.0, noise_sigma);
  l += nl;
  r = r * gain + offset + nr;
  l.convertTo(*left, CV_8U);
  r.convertTo(*right, CV_8U);
}

// The disparity at left pixel (u, v) for a right-image disparity function: solves
// x_r + d(x_r, v) = u.
inline double LeftDisparity(const std::function<double(double, double)>& disparity, double u,
                            double v) {
  double d = disparity(u, v);
  for (int i = 0; i < 50; ++i) d = disparity(u - d, v);
  return d;
}

}  // namespace stereodist::testing
