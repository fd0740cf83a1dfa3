#include "stereodist/depthmap/depthmap.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "depthmap/planes_scene.h"

namespace stereodist {
namespace {

using depthmap_test::DefaultPlanesScene;
using depthmap_test::IdentityCalibration;
using depthmap_test::PlanesScene;

// Accuracy of a depth map against the truth, over pixels with a finite true depth.
struct Score {
  double median_rel_error = 0;  // median |Z - Z_true| / Z_true over valid pixels
  double valid_fraction = 0;    // valid pixels / pixels with a finite true depth
  double bad_fraction = 0;      // valid pixels off by more than 5%
};

Score ScoreDepth(const cv::Mat& depth, const cv::Mat& truth, const cv::Mat& mask = cv::Mat()) {
  std::vector<double> errs;
  int considered = 0, bad = 0;
  for (int y = 0; y < truth.rows; ++y) {
    for (int x = 0; x < truth.cols; ++x) {
      float t = truth.at<float>(y, x);
      if (!std::isfinite(t) || (!mask.empty() && !mask.at<uint8_t>(y, x))) continue;
      ++considered;
      float z = depth.at<float>(y, x);
      if (!std::isfinite(z)) continue;
      double e = std::abs(z - t) / t;
      errs.push_back(e);
      bad += e > 0.05;
    }
  }
  Score s;
  if (errs.empty()) return s;
  std::nth_element(errs.begin(), errs.begin() + errs.size() / 2, errs.end());
  s.median_rel_error = errs[errs.size() / 2];
  s.valid_fraction = static_cast<double>(errs.size()) / considered;
  s.bad_fraction = static_cast<double>(bad) / errs.size();
  return s;
}

// Pixels a stereo pair can measure: the true match lies inside the right image.
cv::Mat VisibleInRight(const cv::Mat& truth, double fb) {
  cv::Mat m = cv::Mat::zeros(truth.size(), CV_8U);
  for (int y = 0; y < truth.rows; ++y) {
    for (int x = 0; x < truth.cols; ++x) {
      float t = truth.at<float>(y, x);
      if (std::isfinite(t) && x - fb / t >= 0) m.at<uint8_t>(y, x) = 1;
    }
  }
  return m;
}

TEST(DepthMapOptions, DefaultsAreValid) {
  std::string error;
  EXPECT_TRUE(DepthMapOptions{}.IsValid(&error)) << error;
}

TEST(DepthMapOptions, BadValuesNameTheFlag) {
  auto check = [](DepthMapOptions o, const char* flag) {
    std::string error;
    EXPECT_FALSE(o.IsValid(&error)) << flag;
    EXPECT_NE(error.find(flag), std::string::npos) << error;
  };
  DepthMapOptions o;
  o.block_size_px = 4;
  check(o, "--block-size");
  o = {};
  o.num_disparities = 40;
  check(o, "--num-disparities");
  o = {};
  o.min_depth_m = 0;
  check(o, "--min-depth-m");
  o = {};
  o.max_depth_m = 0.2;  // below min_depth_m
  check(o, "--max-depth-m");
  o = {};
  o.mode = "fast";
  check(o, "--sgbm-mode");
  EXPECT_FALSE(ParseWlsMode("maybe"));
  EXPECT_EQ(*ParseWlsMode("auto"), WlsMode::kAuto);
}

TEST(DisparityRange, FollowsTheDepthRange) {
  // f B = 300 * 0.1 = 30 px m: 0.5 m is 60 px, 3 m is 10 px.
  StereoCalibration c = IdentityCalibration({320, 240}, 300, 0.1);
  DepthMapOptions o;
  o.min_depth_m = 0.5;
  o.max_depth_m = 3.0;
  Result<DisparityRange> r = ChooseDisparityRange(c, o);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->min_disparity_px, 10);
  EXPECT_EQ(r->num_disparities % 16, 0);
  EXPECT_GE(r->min_disparity_px + r->num_disparities - 1, 60);
  EXPECT_LT(r->num_disparities, 51 + 16);
  EXPECT_TRUE(r->note.empty());
  // No far limit: from disparity 0.
  o.max_depth_m = 0;
  r = ChooseDisparityRange(c, o);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->min_disparity_px, 0);
  // A principal point offset between the rectified cameras shifts the range.
  StereoCalibration shifted = c;
  shifted.P2.at<double>(0, 2) -= 5.0;  // cx1 - cx2 = 5 px
  o.max_depth_m = 3.0;
  r = ChooseDisparityRange(shifted, o);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->min_disparity_px, 15);
}

TEST(DisparityRange, ExplicitRangeWinsAndIsChecked) {
  StereoCalibration c = IdentityCalibration({320, 240}, 300, 0.1);
  DepthMapOptions o;
  o.num_disparities = 64;
  o.min_disparity_px = 4;
  Result<DisparityRange> r = ChooseDisparityRange(c, o);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->min_disparity_px, 4);
  EXPECT_EQ(r->num_disparities, 64);
  o.num_disparities = 320;
  r = ChooseDisparityRange(c, o);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("--num-disparities"), std::string::npos);
  // A too-near default depth is clamped with a note instead.
  DepthMapOptions near;
  near.min_depth_m = 0.05;  // 600 px
  r = ChooseDisparityRange(c, near);
  ASSERT_TRUE(r);
  EXPECT_LE(r->num_disparities, 160);
  EXPECT_FALSE(r->note.empty());
}

TEST(DisparityToDepth, InvertsFocalTimesBaseline) {
  cv::Mat d = (cv::Mat_<float>(1, 4) << 30.0f, 15.0f, std::numeric_limits<float>::infinity(), 2.0f);
  cv::Mat z = DisparityToDepth(d, 300, 0.1, 2.0);
  EXPECT_FLOAT_EQ(z.at<float>(0, 0), 30.0f / 28.0f);
  EXPECT_FLOAT_EQ(z.at<float>(0, 1), 30.0f / 13.0f);
  EXPECT_FALSE(std::isfinite(z.at<float>(0, 2)));
  EXPECT_FALSE(std::isfinite(z.at<float>(0, 3)));  // at doffs: infinitely far
}

TEST(DepthMap, ConstantDisparityWarp) {
  // A texture seen at a known constant disparity of 12.5 px: the right view is the left one
  // shifted by 12.5 px (sub-pixel, by remapping), identity calibration.
  PlanesScene s;
  s.planes = {{2.4, -100, 100, -100, 100, 7}};  // 300 * 0.1 / 2.4 = 12.5 px everywhere
  cv::Mat left = depthmap_test::RenderView(s, 0);
  cv::Mat right = depthmap_test::RenderView(s, 1);
  StereoCalibration c = IdentityCalibration(s.size, s.focal_px, s.baseline_m);
  DepthMapOptions o;
  o.min_depth_m = 1.0;
  o.max_depth_m = 6.0;
  Result<DepthMap> m = ComputeDepthMap(c, left, right, o);
  ASSERT_TRUE(m) << m.error().message;
  std::vector<float> d;
  for (int y = 0; y < m->disparity_px.rows; ++y) {
    for (int x = 0; x < m->disparity_px.cols; ++x) {
      if (std::isfinite(m->disparity_px.at<float>(y, x)))
        d.push_back(m->disparity_px.at<float>(y, x));
    }
  }
  ASSERT_FALSE(d.empty());
  std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
  const double median = d[d.size() / 2];
  const double valid = static_cast<double>(d.size()) / m->disparity_px.total();
  std::printf("constant warp: median disparity %.3f px (truth 12.5), valid %.1f%%, %.0f ms\n",
              median, 100 * valid, m->total_ms);
  EXPECT_NEAR(median, 12.5, 0.1);  // 0.8% of the disparity
  // Columns 0..12 have no match in the right image; nearly all others should be valid.
  EXPECT_GT(valid, 0.90);
  EXPECT_NEAR(m->depth_m.at<float>(120, 160), 2.4, 2.4 * 0.01);
}

TEST(DepthMap, SubpixelRefinementRemovesPixelLocking) {
  // A plane at 12.4 px of disparity, the right camera 10% brighter with an offset of 6 DN.
  PlanesScene s;
  s.planes = {{30.0 / 12.4, -100, 100, -100, 100, 9}};
  cv::Mat left = depthmap_test::RenderView(s, 0);
  cv::Mat right;
  depthmap_test::RenderView(s, 1).convertTo(right, CV_8U, 1.1, 6.0);
  StereoCalibration c = IdentityCalibration(s.size, s.focal_px, s.baseline_m);
  auto median_error = [&](bool refine) {
    DepthMapOptions o;
    o.min_depth_m = 1.0;
    o.max_depth_m = 6.0;
    o.wls = WlsMode::kOff;
    o.subpixel = refine ? SubpixelMethod::kGaussNewton : SubpixelMethod::kOff;
    Result<DepthMap> m = ComputeDepthMap(c, left, right, o);
    EXPECT_TRUE(m);
    std::vector<float> e;
    for (auto it = m->disparity_px.begin<float>(); it != m->disparity_px.end<float>(); ++it) {
      if (std::isfinite(*it)) e.push_back(*it - 12.4f);
    }
    std::nth_element(e.begin(), e.begin() + e.size() / 2, e.end());
    return e.empty() ? 99.0 : e[e.size() / 2];
  };
  const double raw = median_error(false), refined = median_error(true);
  std::printf("12.4 px plane: median disparity error %.3f px from SGBM, %.3f px refined\n", raw,
              refined);
  EXPECT_LT(std::abs(refined), 0.03);  // 0.25% of the disparity
}

TEST(RefineSubpixel, KeepsPixelsWithoutTexture) {
  cv::Mat flat(40, 60, CV_8UC1, cv::Scalar(90));
  cv::Mat d(40, 60, CV_32F, cv::Scalar(5.3f));
  EXPECT_EQ(RefineSubpixel(flat, flat, 7, &d), 0.0);
  EXPECT_EQ(cv::countNonZero(d != 5.3f), 0);
}

TEST(DepthMap, PlanesSceneIsAccurateAndDense) {
  PlanesScene s = DefaultPlanesScene();
  cv::Mat left = depthmap_test::RenderView(s, 0);
  cv::Mat right = depthmap_test::RenderView(s, 1);
  cv::Mat truth = depthmap_test::TrueDepth(s);
  StereoCalibration c = IdentityCalibration(s.size, s.focal_px, s.baseline_m);
  cv::Mat visible = VisibleInRight(truth, s.focal_px * s.baseline_m);
  for (WlsMode wls : {WlsMode::kOff, WlsMode::kAuto}) {
    DepthMapOptions o;
    o.min_depth_m = 0.6;
    o.max_depth_m = 4.0;
    o.wls = wls;
    // The rendered pair is ideal (exact rows, no noise), where SGBM's pixel locking shows
    // (2 % median error) and the refinement removes it; on real images (Middlebury) it
    // costs accuracy, so it is not the default.
    o.subpixel = SubpixelMethod::kGaussNewton;
    Result<DepthMap> m = ComputeDepthMap(c, left, right, o);
    ASSERT_TRUE(m) << m.error().message;
    Score all = ScoreDepth(m->depth_m, truth);
    Score vis = ScoreDepth(m->depth_m, truth, visible);
    std::printf(
        "planes (WLS %s, applied %d): median error %.3f%%, valid %.1f%% of all, %.1f%% of "
        "visible, %.2f%% of valid off by > 5%%, %.0f ms\n",
        WlsModeName(wls), m->wls_applied, 100 * all.median_rel_error, 100 * all.valid_fraction,
        100 * vis.valid_fraction, 100 * vis.bad_fraction, m->total_ms);
    EXPECT_LT(all.median_rel_error, 0.01);
    EXPECT_GE(vis.valid_fraction, 0.90);
    EXPECT_LT(vis.bad_fraction, 0.03);  // gross errors stay at the occlusion edges
  }
}

TEST(DepthMap, SizeMismatchIsBadInput) {
  StereoCalibration c = IdentityCalibration({320, 240}, 300, 0.1);
  cv::Mat a(240, 320, CV_8UC3, cv::Scalar::all(100)), b(200, 320, CV_8UC3, cv::Scalar::all(100));
  Result<DepthMap> m = ComputeDepthMap(c, a, b, DepthMapOptions{});
  ASSERT_FALSE(m);
  EXPECT_EQ(m.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(m.error().message.find("right image"), std::string::npos) << m.error().message;
}

TEST(DepthMap, FlatImageGivesNoConfidentDepth) {
  // No texture: nothing to match, so almost nothing may be reported valid.
  StereoCalibration c = IdentityCalibration({320, 240}, 300, 0.1);
  cv::Mat flat(240, 320, CV_8UC3, cv::Scalar::all(128));
  Result<DepthMap> m = ComputeDepthMap(c, flat, flat, DepthMapOptions{});
  ASSERT_TRUE(m) << m.error().message;
  EXPECT_LT(m->valid_fraction, 0.05);
}

}  // namespace
}  // namespace stereodist
