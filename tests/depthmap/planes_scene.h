// A small ray-cast stereo scene for the depthmap tests: fronto-parallel textured rectangles
// at known depths in front of a textured background, seen by an ideal rectified pair
// (identity calibration, no distortion). Gives the true depth of every left pixel.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <opencv2/core.hpp>
#include <vector>

#include "stereodist/io/calibration.h"

namespace stereodist::depthmap_test {

// One rectangle at depth z_m spanning [x0, x1] x [y0, y1] metres in the left camera frame.
struct Plane {
  double z_m;
  double x0_m, x1_m, y0_m, y1_m;
  uint32_t seed;  // texture
};

struct PlanesScene {
  cv::Size size{320, 240};
  double focal_px = 300.0;
  double baseline_m = 0.10;
  std::vector<Plane> planes;  // the background is one of them, the largest z
};

// An ideal rectified pair: M = [f 0 cx; 0 f cy; 0 0 1], no distortion, R = I,
// T = (-B, 0, 0), R1 = R2 = I, P1 = [M | 0], P2 = [M | (-f B, 0, 0)].
inline StereoCalibration IdentityCalibration(cv::Size size, double focal_px, double baseline_m) {
  StereoCalibration c;
  c.image_size = size;
  const double cx = (size.width - 1) / 2.0, cy = (size.height - 1) / 2.0;
  c.M1 = (cv::Mat_<double>(3, 3) << focal_px, 0, cx, 0, focal_px, cy, 0, 0, 1);
  c.M2 = c.M1.clone();
  c.D1 = cv::Mat::zeros(1, 5, CV_64F);
  c.D2 = cv::Mat::zeros(1, 5, CV_64F);
  c.R = cv::Mat::eye(3, 3, CV_64F);
  c.T = (cv::Mat_<double>(3, 1) << -baseline_m, 0, 0);
  c.R1 = cv::Mat::eye(3, 3, CV_64F);
  c.R2 = cv::Mat::eye(3, 3, CV_64F);
  c.P1 = (cv::Mat_<double>(3, 4) << focal_px, 0, cx, 0, 0, focal_px, cy, 0, 0, 0, 1, 0);
  c.P2 = (cv::Mat_<double>(3, 4) << focal_px, 0, cx, -focal_px * baseline_m, 0, focal_px, cy, 0, 0,
          0, 1, 0);
  c.Q = (cv::Mat_<double>(4, 4) << 1, 0, 0, -cx, 0, 1, 0, -cy, 0, 0, 0, focal_px, 0, 0,
         1.0 / baseline_m, 0);
  return c;
}

inline double Hash01(int64_t x, int64_t y, uint32_t seed) {
  uint64_t h = static_cast<uint64_t>(x) * 0x9E3779B97F4A7C15ull ^
               static_cast<uint64_t>(y) * 0xC2B2AE3D27D4EB4Full ^ (uint64_t{seed} << 32);
  h ^= h >> 33;
  h *= 0xff51afd7ed558ccdull;
  h ^= h >> 33;
  h *= 0xc4ceb9fe1a85ec53ull;
  h ^= h >> 33;
  return static_cast<double>(h >> 11) / static_cast<double>(1ull << 53);
}

// Smooth value noise, several octaves, in [0, 1]; `cell_m` is the coarsest feature size.
inline double Texture(double u_m, double v_m, uint32_t seed, double cell_m) {
  double sum = 0, weight = 0, amp = 1, cell = cell_m;
  for (int octave = 0; octave < 3; ++octave) {
    double u = u_m / cell, v = v_m / cell;
    int64_t iu = static_cast<int64_t>(std::floor(u)), iv = static_cast<int64_t>(std::floor(v));
    double fu = u - iu, fv = v - iv;
    fu = fu * fu * (3 - 2 * fu);
    fv = fv * fv * (3 - 2 * fv);
    const uint32_t s = seed + 1013u * octave;
    double a = Hash01(iu, iv, s), b = Hash01(iu + 1, iv, s);
    double c = Hash01(iu, iv + 1, s), d = Hash01(iu + 1, iv + 1, s);
    sum += amp * ((a * (1 - fu) + b * fu) * (1 - fv) + (c * (1 - fu) + d * fu) * fv);
    weight += amp;
    amp *= 0.5;
    cell *= 0.5;
  }
  return sum / weight;
}

// The nearest plane hit by the ray through pixel (px, py) of the camera at X = cam_x_m;
// returns its index or -1, and the hit point's X, Y in the left camera frame.
inline int CastRay(const PlanesScene& s, double cam_x_m, double px, double py, double* hx,
                   double* hy) {
  const double cx = (s.size.width - 1) / 2.0, cy = (s.size.height - 1) / 2.0;
  int best = -1;
  double best_z = std::numeric_limits<double>::infinity();
  for (int i = 0; i < static_cast<int>(s.planes.size()); ++i) {
    const Plane& p = s.planes[i];
    double x = cam_x_m + (px - cx) * p.z_m / s.focal_px;
    double y = (py - cy) * p.z_m / s.focal_px;
    if (x >= p.x0_m && x <= p.x1_m && y >= p.y0_m && y <= p.y1_m && p.z_m < best_z) {
      best = i;
      best_z = p.z_m;
      *hx = x;
      *hy = y;
    }
  }
  return best;
}

// Renders one view (0 left, 1 right) as 8-bit grey with 3x3 supersampling.
inline cv::Mat RenderView(const PlanesScene& s, int view) {
  const double cam_x = view == 0 ? 0.0 : s.baseline_m;
  cv::Mat img(s.size, CV_8UC1);
  for (int y = 0; y < s.size.height; ++y) {
    for (int x = 0; x < s.size.width; ++x) {
      double acc = 0;
      for (int sy = 0; sy < 3; ++sy) {
        for (int sx = 0; sx < 3; ++sx) {
          double hx = 0, hy = 0;
          int i = CastRay(s, cam_x, x + (sx - 1) / 3.0, y + (sy - 1) / 3.0, &hx, &hy);
          // Texture features of about 6 px at each plane's own depth.
          acc +=
              i < 0 ? 0.5 : Texture(hx, hy, s.planes[i].seed, 6.0 * s.planes[i].z_m / s.focal_px);
        }
      }
      img.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(20 + 215 * acc / 9.0);
    }
  }
  return img;
}

// True depth of each left pixel centre (CV_32F, +inf where no plane).
inline cv::Mat TrueDepth(const PlanesScene& s) {
  cv::Mat z(s.size, CV_32F);
  for (int y = 0; y < s.size.height; ++y) {
    for (int x = 0; x < s.size.width; ++x) {
      double hx, hy;
      int i = CastRay(s, 0.0, x, y, &hx, &hy);
      z.at<float>(y, x) =
          i < 0 ? std::numeric_limits<float>::infinity() : static_cast<float>(s.planes[i].z_m);
    }
  }
  return z;
}

// Three rectangles in front of a background, at depths whose disparities (f B = 30 px m)
// are not whole pixels: 3.1 m (9.68 px), 1.7 m (17.65 px), 1.15 m (26.09 px), 0.85 m
// (35.29 px), so that sub-pixel accuracy is tested.
inline PlanesScene DefaultPlanesScene() {
  PlanesScene s;
  s.planes = {
      {3.1, -10, 10, -10, 10, 11},  // background, fills the view
      {1.7, -0.55, 0.05, -0.35, 0.30, 12},
      {1.15, 0.02, 0.45, -0.30, 0.05, 13},
      {0.85, -0.30, -0.05, 0.02, 0.25, 14},
  };
  return s;
}

}  // namespace stereodist::depthmap_test
