#include "stereodist/stereo/depth.h"

#include <gtest/gtest.h>

#include "stereo_test_util.h"

namespace stereodist {
namespace {

TEST(StereoGeometry, DepthAndDisparityAreInverse) {
  const StereoCalibration calib = testing::MakeCalibration(false);
  const StereoGeometry g = StereoGeometry::FromCalibration(calib);
  EXPECT_NEAR(g.baseline_m, 0.06, 1e-4);
  for (double z : {0.4, 0.874, 2.5}) {
    const double d = g.DisparityFromDepth(z);
    EXPECT_NEAR(g.DepthFromDisparity(d), z, 1e-12);
    EXPECT_NEAR(d, g.focal_px * g.baseline_m / z, 1e-9);  // CALIB_ZERO_DISPARITY: cx equal
  }
  EXPECT_EQ(g.DepthFromDisparity(0.0), 0.0);
  EXPECT_EQ(g.DepthFromDisparity(-3.0), 0.0);
}

TEST(StereoGeometry, DepthSigmaIsFirstOrderPropagation) {
  StereoGeometry g;
  g.focal_px = 600;
  g.focal_y_px = 600;
  g.baseline_m = 0.06;
  // Z = 1 m: d = 36 px; a 0.1 px disparity error changes Z by about Z^2 * 0.1 / 36.
  EXPECT_NEAR(g.DepthSigma(1.0, 0.1), 0.1 / 36.0, 1e-12);
  const double numeric = g.DepthFromDisparity(36.0 - 0.001) - g.DepthFromDisparity(36.0 + 0.001);
  EXPECT_NEAR(numeric / 0.002 * 0.1, g.DepthSigma(1.0, 0.1), 1e-6);
}

TEST(StereoGeometry, PointAtUsesTheRectifiedLeftCamera) {
  StereoGeometry g;
  g.focal_px = 600;
  g.focal_y_px = 610;
  g.cx_left_px = 320;
  g.cy_px = 240;
  g.baseline_m = 0.06;
  const auto p = g.PointAt(380, 179, 2.0);
  EXPECT_DOUBLE_EQ(p[0], 60.0 * 2.0 / 600.0);
  EXPECT_DOUBLE_EQ(p[1], -61.0 * 2.0 / 610.0);
  EXPECT_DOUBLE_EQ(p[2], 2.0);
}

}  // namespace
}  // namespace stereodist
