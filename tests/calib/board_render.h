// Test helper: renders chessboard views through ideal pinhole cameras (no distortion) with
// known poses, anti-aliased (4x supersampling), with optional blur, noise and JPEG. The
// corner truth is the projection of BoardObjectPoints.
#pragma once

#include <cmath>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <vector>

#include "stereodist/calib/board.h"

namespace stereodist::testing {

struct RenderCamera {
  cv::Matx33d K{600, 0, 319.5, 0, 600, 239.5, 0, 0, 1};
  cv::Size size{640, 480};
};

// Board pose in a camera: X_cam = R * X_board + t, metres.
struct BoardPose {
  cv::Matx33d R = cv::Matx33d::eye();
  cv::Vec3d t{0, 0, 0.6};
};

struct RenderStyle {
  double blur_sigma_px = 0.0;  // extra Gaussian blur after rendering
  double noise_sigma = 0.0;    // gray levels
  int jpeg_quality = 0;        // 0 = no JPEG round trip
  uint32_t seed = 1;
  int dark = 40, light = 215, background = 120;
};

// The chessboard texture: `ppsq` px per square, one white border square around the grid,
// the square outside corner 0 dark (so the cell between corners 0, 1, cols, cols+1 is dark).
// A ChArUco board is OpenCV's drawing of it, in the same layout.
inline cv::Mat BoardTexture(const BoardSpec& b, int ppsq, int light, int dark) {
  const int nx = b.cols + 1 + 2, ny = b.rows + 1 + 2;
  if (b.IsCharuco()) {
    auto cb = cv::aruco::CharucoBoard::create(
        b.cols + 1, b.rows + 1, 1.0f, static_cast<float>(b.marker_mm / b.square_mm),
        cv::aruco::getPredefinedDictionary(ArucoDictionaryId(b.dictionary)));
    cv::Mat drawn;
    cb->draw(cv::Size(nx * ppsq, ny * ppsq), drawn, ppsq, 1);
    cv::Mat t(drawn.size(), CV_8U, cv::Scalar(light));
    t.setTo(cv::Scalar(dark), drawn < 128);
    return t;
  }
  cv::Mat t(ny * ppsq, nx * ppsq, CV_8U, cv::Scalar(light));
  for (int j = 0; j < b.rows + 1; ++j) {
    for (int i = 0; i < b.cols + 1; ++i) {
      if ((i + j) % 2 == 0) {
        t(cv::Rect((i + 1) * ppsq, (j + 1) * ppsq, ppsq, ppsq)).setTo(cv::Scalar(dark));
      }
    }
  }
  return t;
}

inline std::vector<cv::Point2f> ProjectCorners(const BoardSpec& b, const RenderCamera& cam,
                                               const BoardPose& pose) {
  std::vector<cv::Point2f> out;
  for (const cv::Point3f& p : BoardObjectPoints(b)) {
    cv::Vec3d X = pose.R * cv::Vec3d(p.x, p.y, p.z) + pose.t;
    cv::Vec3d x = cam.K * X;
    out.emplace_back(static_cast<float>(x[0] / x[2]), static_cast<float>(x[1] / x[2]));
  }
  return out;
}

inline cv::Mat RenderBoard(const BoardSpec& b, const RenderCamera& cam, const BoardPose& pose,
                           const RenderStyle& style = {}) {
  constexpr int kPpsq = 64, kSs = 4;
  static thread_local cv::Mat texture;
  static thread_local int tex_key = -1;
  const int key = b.cols * 1000 + b.rows + style.dark * 7 + style.light * 13 +
                  (b.IsCharuco() ? 100000 + static_cast<int>(100 * b.marker_mm / b.square_mm) : 0);
  if (tex_key != key) {
    texture = BoardTexture(b, kPpsq, style.light, style.dark);
    tex_key = key;
  }
  const double s = b.square_mm * 1e-3;
  // texture px centre i <-> board metres ((i + 0.5) / ppsq - 2) * s (grid starts after one
  // border square, corner 0 one square further in).
  cv::Matx33d A(s / kPpsq, 0, (0.5 / kPpsq - 2.0) * s, 0, s / kPpsq, (0.5 / kPpsq - 2.0) * s, 0, 0,
                1);
  cv::Matx33d Rt(pose.R(0, 0), pose.R(0, 1), pose.t[0], pose.R(1, 0), pose.R(1, 1), pose.t[1],
                 pose.R(2, 0), pose.R(2, 1), pose.t[2]);
  // Full-res pixel x <-> supersampled pixel X = kSs * (x + 0.5) - 0.5.
  cv::Matx33d S(kSs, 0, 0.5 * kSs - 0.5, 0, kSs, 0.5 * kSs - 0.5, 0, 0, 1);
  cv::Matx33d H = S * cam.K * Rt * A;
  cv::Mat big;
  cv::warpPerspective(texture, big, cv::Mat(H), cam.size * kSs, cv::INTER_LINEAR,
                      cv::BORDER_CONSTANT, cv::Scalar(style.background));
  cv::Mat img;
  cv::resize(big, img, cam.size, 0, 0, cv::INTER_AREA);
  if (style.blur_sigma_px > 0) cv::GaussianBlur(img, img, cv::Size(0, 0), style.blur_sigma_px);
  if (style.noise_sigma > 0) {
    cv::Mat n(img.size(), CV_32F);
    cv::RNG rng(style.seed);
    rng.fill(n, cv::RNG::NORMAL, 0, style.noise_sigma);
    cv::Mat f;
    img.convertTo(f, CV_32F);
    f += n;
    f.convertTo(img, CV_8U);
  }
  if (style.jpeg_quality > 0) {
    std::vector<uint8_t> buf;
    cv::imencode(".jpg", img, buf, {cv::IMWRITE_JPEG_QUALITY, style.jpeg_quality});
    img = cv::imdecode(buf, cv::IMREAD_GRAYSCALE);
  }
  return img;
}

// A pose with the board's centre at depth `z_m` seen at left pixel `centre_px`, turned by
// Euler angles (degrees) about x, y, z.
inline BoardPose PoseLookingAt(const BoardSpec& b, const RenderCamera& cam, cv::Point2d centre_px,
                               double z_m, double rx_deg, double ry_deg, double rz_deg) {
  cv::Vec3d rv;
  cv::Matx33d Rx, Ry, Rz;
  cv::Rodrigues(cv::Vec3d(rx_deg * CV_PI / 180, 0, 0), Rx);
  cv::Rodrigues(cv::Vec3d(0, ry_deg * CV_PI / 180, 0), Ry);
  cv::Rodrigues(cv::Vec3d(0, 0, rz_deg * CV_PI / 180), Rz);
  BoardPose p;
  p.R = Rz * Ry * Rx;
  const double s = b.square_mm * 1e-3;
  cv::Vec3d centre_board((b.cols - 1) * s / 2, (b.rows - 1) * s / 2, 0);
  cv::Vec3d ray((centre_px.x - cam.K(0, 2)) / cam.K(0, 0),
                (centre_px.y - cam.K(1, 2)) / cam.K(1, 1), 1.0);
  p.t = ray * z_m - p.R * centre_board;
  return p;
}

// A stereo rig of two ideal cameras: X_right = R * X_left + T.
struct RenderRig {
  RenderCamera left, right;
  cv::Matx33d R = cv::Matx33d::eye();
  cv::Vec3d T{-0.06, 0, 0};
  BoardPose RightPose(const BoardPose& l) const { return {R * l.R, R * l.t + T}; }
};

inline bool InImage(const std::vector<cv::Point2f>& pts, cv::Size size, float margin) {
  for (const auto& p : pts) {
    if (p.x < margin || p.y < margin || p.x > size.width - 1 - margin ||
        p.y > size.height - 1 - margin) {
      return false;
    }
  }
  return true;
}

// Share of `pts` inside the image (`margin` px from its edges).
inline double InImageFraction(const std::vector<cv::Point2f>& pts, cv::Size size, float margin) {
  int n = 0;
  for (const auto& p : pts) {
    n += p.x >= margin && p.y >= margin && p.x <= size.width - 1 - margin &&
         p.y <= size.height - 1 - margin;
  }
  return pts.empty() ? 0.0 : static_cast<double>(n) / pts.size();
}

// `n` random board poses fully visible in both cameras, spread over position, depth and tilt;
// with `min_visible` < 1, only that share of the corners need be in each view (part of the
// board may be out of view; the centre then ranges over the whole image). `turn_every` > 0
// turns every such view by 180 degrees in the board's plane.
inline std::vector<BoardPose> RandomStereoPoses(const BoardSpec& b, const RenderRig& rig, int n,
                                                uint32_t seed, double min_visible = 1.0,
                                                int turn_every = 0) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u01(0, 1);
  std::vector<BoardPose> poses;
  const double inset = min_visible < 1.0 ? 0.0 : 60.0;
  while (static_cast<int>(poses.size()) < n) {
    // One draw per statement, in the order x86-64's GCC drew them as call arguments (last to
    // first; arm64's GCC goes first to last): the same poses on every platform.
    const double v = u01(rng), u = u01(rng);
    const cv::Point2d c(inset + u * (rig.left.size.width - 2 * inset),
                        inset + v * (rig.left.size.height - 2 * inset));
    const double z = 0.35 + u01(rng) * 0.6;
    const bool turn = turn_every > 0 && static_cast<int>(poses.size()) % turn_every == 0;
    const double rz = u01(rng), ry = u01(rng), rx = u01(rng);
    BoardPose p = PoseLookingAt(b, rig.left, c, z, (rx - 0.5) * 60, (ry - 0.5) * 60,
                                (rz - 0.5) * 40 + (turn ? 180 : 0));
    const auto l = ProjectCorners(b, rig.left, p);
    const auto r = ProjectCorners(b, rig.right, rig.RightPose(p));
    const bool ok = min_visible < 1.0
                        ? InImageFraction(l, rig.left.size, 15) >= min_visible &&
                              InImageFraction(r, rig.right.size, 15) >= min_visible
                        : InImage(l, rig.left.size, 15) && InImage(r, rig.right.size, 15);
    if (ok) poses.push_back(p);
  }
  return poses;
}

}  // namespace stereodist::testing
