// The generator's geometry: a rendered point lands where the camera model projects it.
#include "stereodist/synth/render.h"

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>

#include "stereodist/synth/textures.h"

namespace stereodist::synth {
namespace {

// Intensity centroid of channel 0 in a window around `guess`.
cv::Point2d Centroid(const cv::Mat& img, cv::Point2d guess, int half) {
  double sw = 0, sx = 0, sy = 0;
  const int x0 = std::max(0, static_cast<int>(guess.x) - half);
  const int x1 = std::min(img.cols - 1, static_cast<int>(guess.x) + half);
  const int y0 = std::max(0, static_cast<int>(guess.y) - half);
  const int y1 = std::min(img.rows - 1, static_cast<int>(guess.y) + half);
  for (int y = y0; y <= y1; ++y) {
    for (int x = x0; x <= x1; ++x) {
      const double v = img.at<cv::Vec3f>(y, x)[0];
      sw += v;
      sx += v * x;
      sy += v * y;
    }
  }
  return sw > 0 ? cv::Point2d(sx / sw, sy / sw) : cv::Point2d(-1, -1);
}

// A Gaussian blob (sigma ~2 px) on a small plane at a known 3D point is rendered by each
// camera; its subpixel centroid in the distorted image must match cv::projectPoints with the
// rig's M, D, R, T within 0.1 px, including near the image corners.
TEST(SynthGeometry, RenderedPointLandsWhereTheCameraModelProjectsIt) {
  auto rig = StereoRig::Create(DefaultRigSpec());
  ASSERT_TRUE(rig.has_value()) << rig.error().message;
  const StereoCalibration& c = rig->calibration();
  const int tex_size = 128;
  const double texel_m = 0.00025;  // 32 mm plane
  auto blob = std::make_shared<MipTexture>(MakeBlobTexture(tex_size, 13.0), texel_m);
  const double half_m = tex_size * texel_m / 2;
  cv::Mat rvec_r;
  cv::Rodrigues(c.R, rvec_r);
  cv::Mat r1t;
  cv::transpose(c.R1, r1t);
  Eigen::Matrix3d left_from_world;
  cv::cv2eigen(r1t, left_from_world);

  const std::vector<cv::Point2d> targets = {{320, 240}, {22, 20},   {617, 22}, {20, 458},
                                            {618, 459}, {160, 380}, {505, 115}};
  double worst = 0.0;
  for (int cam = 0; cam < 2; ++cam) {
    Renderer renderer(rig->camera(cam));
    for (const cv::Point2d& t : targets) {
      auto ray = rig->camera(cam).RayWorld(Eigen::Vector2d(t.x, t.y));
      ASSERT_TRUE(ray.has_value());
      // The blob centre: on the pixel's ray at Z = 1 m (world), on a world-fronto-parallel plane.
      const Eigen::Vector3d o = rig->camera(cam).CentreWorld();
      const Eigen::Vector3d p = o + *ray * ((1.0 - o.z()) / ray->z());
      Scene scene;
      scene.Add(std::make_shared<TexturedPlane>(
          blob, p - half_m * (Eigen::Vector3d::UnitX() + Eigen::Vector3d::UnitY()),
          Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(), false));
      cv::Mat img = renderer.Render(scene);

      Eigen::Vector3d pl = left_from_world * p;
      std::vector<cv::Point3d> obj{{pl.x(), pl.y(), pl.z()}};
      std::vector<cv::Point2d> proj;
      if (cam == 0) {
        cv::projectPoints(obj, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), c.M1, c.D1, proj);
      } else {
        cv::projectPoints(obj, rvec_r, c.T, c.M2, c.D2, proj);
      }
      const cv::Point2d got = Centroid(img, proj[0], 12);
      const double err = cv::norm(got - proj[0]);
      worst = std::max(worst, err);
      EXPECT_LT(err, 0.1) << "camera " << cam << " target " << t << " projected " << proj[0]
                          << " rendered centroid " << got;
    }
  }
  std::printf("worst rendered-vs-projected error: %.4f px\n", worst);
}

TEST(SynthRender, DeterministicAndSensorModel) {
  auto rig = StereoRig::Create(DefaultRigSpec(160, 120, 150, 0.06));
  ASSERT_TRUE(rig.has_value());
  auto tex = std::make_shared<MipTexture>(MakeProceduralTexture(256, 192, 3), 0.01);
  Scene scene;
  scene.Add(std::make_shared<TexturedPlane>(tex, Eigen::Vector3d(-1.28, -0.96, 2.0),
                                            Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(),
                                            true));
  Renderer r(rig->camera(0));
  cv::Mat a = r.Render(scene), b = r.Render(scene);
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0);
  SensorSpec s{1.08, 4.0, 0.0};
  cv::Mat dn = ApplySensor(a, s, 7);
  cv::Mat expect;
  a.convertTo(expect, CV_8UC3, 1.08, 4.0);
  EXPECT_EQ(cv::norm(dn, expect, cv::NORM_INF), 0.0);
  s.noise_dn = 2.0;
  cv::Mat n1 = ApplySensor(a, s, 7), n2 = ApplySensor(a, s, 7), n3 = ApplySensor(a, s, 8);
  EXPECT_EQ(cv::norm(n1, n2, cv::NORM_INF), 0.0);
  EXPECT_GT(cv::norm(n1, n3, cv::NORM_INF), 0.0);
  cv::Mat diff;
  cv::Mat(n1).convertTo(diff, CV_32FC3);
  cv::Mat e32;
  expect.convertTo(e32, CV_32FC3);
  cv::Scalar mean, sd;
  cv::Mat d = diff - e32;
  cv::meanStdDev(d.reshape(1), mean, sd);
  EXPECT_NEAR(sd[0], 2.0, 0.3);  // quantisation adds ~0.29 DN in quadrature
}

}  // namespace
}  // namespace stereodist::synth
