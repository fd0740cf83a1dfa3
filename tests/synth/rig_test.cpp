#include "stereodist/synth/rig.h"

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>

namespace stereodist::synth {
namespace {

TEST(SynthRig, DefaultsAreValid) {
  std::string err;
  RigSpec spec = DefaultRigSpec();
  EXPECT_TRUE(spec.IsValid(&err)) << err;
  Eigen::Vector3d r(spec.rotation_rad[0], spec.rotation_rad[1], spec.rotation_rad[2]);
  const double deg = r.norm() * 180.0 / M_PI;
  EXPECT_GT(deg, 0.3);
  EXPECT_LT(deg, 0.8);
  EXPECT_NEAR(-spec.translation_m[0], 0.060, 1e-12);
}

TEST(SynthRig, RejectsBadSpecs) {
  std::string err;
  RigSpec spec = DefaultRigSpec();
  spec.left.fx_px = 0.0;
  EXPECT_FALSE(spec.IsValid(&err));
  EXPECT_NE(err.find("left camera"), std::string::npos) << err;
  spec = DefaultRigSpec();
  spec.right.distortion[0] = -0.6;  // r_d peaks at 0.50 < the corner's 0.67: not invertible
  spec.right.distortion[1] = 0.0;
  EXPECT_FALSE(spec.IsValid(&err));
  spec = DefaultRigSpec();
  spec.translation_m[0] = 0.06;  // right camera on the left
  EXPECT_FALSE(spec.IsValid(&err));
  EXPECT_FALSE(StereoRig::Create(spec).has_value());
}

TEST(SynthRig, UndistortIsTheExactInverse) {
  const RigSpec spec = DefaultRigSpec();
  double worst = 0.0;
  for (const auto* in : {&spec.left, &spec.right}) {
    for (double y = -0.5; y <= spec.height - 0.5; y += 23.7) {
      for (double x = -0.5; x <= spec.width - 0.5; x += 31.3) {
        Eigen::Vector2d xd((x - in->cx_px) / in->fx_px, (y - in->cy_px) / in->fy_px);
        auto u = Undistort(in->distortion, xd);
        ASSERT_TRUE(u.has_value());
        worst = std::max(worst, (Distort(in->distortion, *u) - xd).norm() * in->fx_px);
      }
    }
  }
  EXPECT_LT(worst, 1e-9) << "round trip error in px";
}

// The camera model used by the ray caster agrees with OpenCV's projectPoints on the rig's
// calibration (M, D, R, T), for both cameras.
TEST(SynthRig, ProjectionMatchesOpenCv) {
  auto rig = StereoRig::Create(DefaultRigSpec());
  ASSERT_TRUE(rig.has_value()) << rig.error().message;
  const StereoCalibration& c = rig->calibration();
  cv::Mat rvec_r;
  cv::Rodrigues(c.R, rvec_r);
  std::vector<cv::Point3d> pts_left;
  std::vector<Eigen::Vector3d> pts_world;
  cv::Mat r1t;
  cv::transpose(c.R1, r1t);
  Eigen::Matrix3d world_to_left;
  cv::cv2eigen(r1t, world_to_left);
  for (double z : {0.5, 1.3, 3.0}) {
    for (double x : {-0.45, -0.2, 0.0, 0.31, 0.5}) {
      for (double y : {-0.35, 0.0, 0.38}) {
        Eigen::Vector3d w(x * z, y * z, z);
        pts_world.push_back(w);
        Eigen::Vector3d l = world_to_left * w;
        pts_left.emplace_back(l.x(), l.y(), l.z());
      }
    }
  }
  std::vector<cv::Point2d> proj[2];
  cv::projectPoints(pts_left, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), c.M1, c.D1, proj[0]);
  cv::projectPoints(pts_left, rvec_r, c.T, c.M2, c.D2, proj[1]);
  for (int cam = 0; cam < 2; ++cam) {
    for (size_t i = 0; i < pts_world.size(); ++i) {
      auto p = rig->camera(cam).Project(pts_world[i]);
      ASSERT_TRUE(p.has_value());
      EXPECT_NEAR(p->x(), proj[cam][i].x, 1e-6);
      EXPECT_NEAR(p->y(), proj[cam][i].y, 1e-6);
    }
  }
}

// World = rectified left frame: P1 projection of a world point equals undistortPoints of its
// left image projection with R1, P1.
TEST(SynthRig, WorldIsTheRectifiedLeftFrame) {
  auto rig = StereoRig::Create(DefaultRigSpec());
  ASSERT_TRUE(rig.has_value());
  const StereoCalibration& c = rig->calibration();
  for (const Eigen::Vector3d& w : {Eigen::Vector3d(0.1, -0.05, 0.7),
                                   Eigen::Vector3d(-0.4, 0.2, 1.5), Eigen::Vector3d(0, 0, 2)}) {
    auto px = rig->camera(0).Project(w);
    ASSERT_TRUE(px.has_value());
    std::vector<cv::Point2d> in{{px->x(), px->y()}}, out;
    cv::undistortPoints(
        in, out, c.M1, c.D1, c.R1, c.P1,
        cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 100, 1e-12));
    Eigen::Vector2d rect = rig->ProjectRectifiedLeft(w);
    EXPECT_NEAR(rect.x(), out[0].x, 1e-3);
    EXPECT_NEAR(rect.y(), out[0].y, 1e-3);
    // The right camera sees it on the same rectified row, shifted by f B / Z.
    auto pr = rig->camera(1).Project(w);
    ASSERT_TRUE(pr.has_value());
    std::vector<cv::Point2d> inr{{pr->x(), pr->y()}}, outr;
    cv::undistortPoints(
        inr, outr, c.M2, c.D2, c.R2, c.P2,
        cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 100, 1e-12));
    EXPECT_NEAR(outr[0].y, out[0].y, 1e-3);
    EXPECT_NEAR(out[0].x - outr[0].x, rig->rect_focal_px() * rig->baseline_m() / w.z(), 1e-3);
  }
}

}  // namespace
}  // namespace stereodist::synth
