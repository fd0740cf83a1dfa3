#include "stereodist/stereo/roi_disparity.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "stereo_test_util.h"

namespace stereodist {
namespace {

using testing::LeftDisparity;
using testing::MakePair;

const cv::Size kSize(640, 480);

// The part of the pair that needs texture for a face in `box` with disparities up to 100 px.
cv::Rect Around(const cv::Rect2d& box) {
  return cv::Rect(static_cast<int>(box.x) - 120, static_cast<int>(box.y) - 12,
                  static_cast<int>(box.width) + 140, static_cast<int>(box.height) + 24);
}

FaceDisparity Measure(const cv::Mat& l, const cv::Mat& r, cv::Rect2d box, double dmin = 14.0,
                      double dmax = 95.0, RoiDisparityOptions o = {}) {
  RectifiedPair pair(l, r);
  return MeasureFaceDisparity(pair, box, dmin, dmax, o);
}

TEST(RoiDisparityOptions, DefaultsAreValid) {
  std::string err;
  EXPECT_TRUE(RoiDisparityOptions{}.IsValid(&err)) << err;
  RoiDisparityOptions o;
  o.window_radius_px = 0;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("window_radius_px"), std::string::npos);
}

// Subpixel estimates must not lock to integers: the error is the same small size at every
// fractional disparity, with a gain and offset difference between the cameras.
TEST(RoiDisparity, ConstantDisparityAtEveryFractionWithGainDifference) {
  const testing::BlobTexture tex(kSize, 11);
  const cv::Rect2d box(270, 190, 100, 100);
  double worst = 0.0;
  for (double d : {20.0, 20.125, 20.25, 20.5, 20.75, 20.875, 37.37}) {
    cv::Mat l, r;
    MakePair(
        tex, kSize, Around(box), [d](double, double) { return d; }, 1.15, -8.0, 1.5, 5, &l, &r);
    const FaceDisparity m = Measure(l, r, box);
    ASSERT_EQ(m.status, DisparityStatus::kOk) << d;
    EXPECT_NEAR(m.disparity_px, d, 0.03) << "true " << d;
    EXPECT_GT(m.confidence, 0.8);
    worst = std::max(worst, std::abs(m.disparity_px - d));
    std::printf("d %.3f err %+.4f sigma %.4f noise %.4f it %d zncc %.3f\n", d, m.disparity_px - d,
                m.sigma_px, m.noise_sigma_px, m.iterations, m.zncc);
  }
  std::printf("worst constant-disparity error %.4f px\n", worst);
}

TEST(RoiDisparity, SmallFarFaceAndLargeNearFace) {
  const testing::BlobTexture tex(kSize, 12);
  struct Case {
    cv::Rect2d box;
    double d;
    int level;
  };
  for (const Case& c : {Case{{300, 220, 38, 38}, 14.62, 0}, Case{{220, 120, 240, 240}, 88.3, 2}}) {
    cv::Mat l, r;
    MakePair(
        tex, kSize, Around(c.box), [&](double, double) { return c.d; }, 0.9, 5.0, 1.5, 6, &l, &r);
    const FaceDisparity m = Measure(l, r, c.box, 14.0, 95.0);
    ASSERT_EQ(m.status, DisparityStatus::kOk);
    EXPECT_EQ(m.level, c.level);
    // 0.3% of the disparity is the acceptance tolerance on depth.
    EXPECT_NEAR(m.disparity_px, c.d, 0.003 * c.d) << c.d;
  }
}

TEST(RoiDisparity, SlantedAndCurvedSurfaceGiveTheCentreDisparity) {
  const testing::BlobTexture tex(kSize, 13);
  const cv::Rect2d box(260, 170, 120, 130);
  const double uc = box.x + box.width / 2 - 0.5, vc = box.y + box.height / 2 - 0.5;
  auto slanted = [&](double x, double y) { return 30.0 + 0.04 * (x - uc) - 0.01 * (y - vc); };
  auto curved = [&](double x, double y) {
    const double dx = (x - uc) / 60.0, dy = (y - vc) / 70.0;
    return 30.0 - 2.0 * (dx * dx + 0.5 * dy * dy);
  };
  for (const auto& f : {std::function<double(double, double)>(slanted),
                        std::function<double(double, double)>(curved)}) {
    cv::Mat l, r;
    MakePair(tex, kSize, Around(box), f, 1.1, 3.0, 1.0, 7, &l, &r);
    const FaceDisparity m = Measure(l, r, box);
    ASSERT_EQ(m.status, DisparityStatus::kOk);
    const double truth = LeftDisparity(f, m.center_px.x, m.center_px.y);
    EXPECT_NEAR(m.disparity_px, truth, 0.04);
  }
}

// The box corners see background at another depth; the inner face statistic ignores it.
TEST(RoiDisparity, BackgroundInTheBoxCornersIsIgnored) {
  const testing::BlobTexture tex(kSize, 14);
  const cv::Rect2d box(250, 160, 140, 150);
  const double uc = box.x + 70, vc = box.y + 75;
  auto scene = [&](double x, double y) {
    const double ex = (x - uc) / 62.0, ey = (y - vc) / 72.0;
    return ex * ex + ey * ey < 1.0 ? 40.0 : 12.0;
  };
  cv::Mat l, r;
  MakePair(tex, kSize, Around(box), scene, 1.0, 0.0, 1.5, 8, &l, &r);
  RoiDisparityOptions o;
  o.inner_width_frac = 0.9;  // deliberately reach into the corners
  o.inner_height_frac = 0.9;
  o.inner_center_y_frac = 0.5;
  const FaceDisparity m = Measure(l, r, box, 10.0, 95.0, o);
  ASSERT_EQ(m.status, DisparityStatus::kOk);
  EXPECT_NEAR(m.disparity_px, 40.0, 0.08);
}

TEST(RoiDisparity, FaceOutsideTheDepthRangeIsReported) {
  const testing::BlobTexture tex(kSize, 15);
  cv::Mat l, r;
  const cv::Rect2d box(270, 190, 100, 100);
  MakePair(
      tex, kSize, Around(box), [](double, double) { return 30.0; }, 1.0, 0.0, 1.0, 9, &l, &r);
  // The best match inside the range is at its end, or there is no clear match at all.
  for (auto range : {std::pair(40.0, 90.0), std::pair(10.0, 25.0)}) {
    const DisparityStatus st = Measure(l, r, box, range.first, range.second).status;
    EXPECT_TRUE(st == DisparityStatus::kOutOfRange || st == DisparityStatus::kNoMatch)
        << DisparityStatusName(st);
  }
}

TEST(RoiDisparity, UntexturedRegionIsNotMeasured) {
  cv::Mat l(kSize, CV_8U, cv::Scalar(128)), r(kSize, CV_8U, cv::Scalar(128));
  const FaceDisparity m = Measure(l, r, cv::Rect2d(270, 190, 100, 100));
  EXPECT_NE(m.status, DisparityStatus::kOk);
}

TEST(RoiDisparity, FaceAtTheImageEdge) {
  const testing::BlobTexture tex(kSize, 16);
  cv::Mat l, r;
  MakePair(
      tex, kSize, cv::Rect(0, 90, 200, 120), [](double, double) { return 30.0; }, 1.0, 0.0, 1.0, 9,
      &l, &r);
  EXPECT_EQ(Measure(l, r, cv::Rect2d(-80, 100, 100, 100)).status, DisparityStatus::kOutsideImage);
  // Near the left edge the right camera cannot see the match for the nearest depths; the
  // search is clipped to what is visible and still finds the face.
  const FaceDisparity m = Measure(l, r, cv::Rect2d(25, 100, 100, 100));
  ASSERT_EQ(m.status, DisparityStatus::kOk);
  EXPECT_NEAR(m.disparity_px, 30.0, 0.05);
}

// The reported sigma is honest: about 95% of errors are within 2 sigma.
// The named stages, run one after the other as a benchmark does, give exactly what
// MeasureFaceDisparity gives; and each stage reports its own failure.
TEST(RoiDisparityStages, RunInSequenceGiveTheSameMeasurement) {
  const testing::BlobTexture tex(kSize, 21);
  const cv::Rect2d box(250, 170, 130, 130);  // measured at level 1: the refinement refetches
  cv::Mat l, r;
  MakePair(
      tex, kSize, Around(box), [](double, double) { return 41.3; }, 1.1, -4.0, 1.5, 9, &l, &r);
  const RectifiedPair pair(l, r);
  const RoiDisparityOptions o;
  const FaceDisparity whole = MeasureFaceDisparity(pair, box, 14.0, 95.0, o);
  ASSERT_EQ(whole.status, DisparityStatus::kOk);

  FaceDisparity staged;
  FaceRegionPlan plan;
  ASSERT_TRUE(PlanFaceRegion(pair.size(), box, 14.0, 95.0, o, &plan, &staged));
  EXPECT_EQ(plan.level, whole.level);
  EXPECT_EQ(plan.scale, 1 << plan.level);
  // The regions cover the inner face, the right one the whole disparity range to its left.
  EXPECT_LE(plan.left_roi.x, plan.x0);
  EXPECT_GE(plan.left_roi.br().x, plan.x1 + 1);
  EXPECT_LE(plan.right_roi.x, plan.x0 - plan.dhi_c);
  const LevelImage lim = FetchLevel(pair, Side::kLeft, plan.level, plan.left_roi, 0.7);
  const LevelImage rim = FetchLevel(pair, Side::kRight, plan.level, plan.right_roi, 0.7);
  EXPECT_EQ(lim.img.size(), plan.left_roi.size());
  double dc = 0.0;
  ASSERT_TRUE(CoarseFaceMatch(plan, lim, rim, o, &dc, &staged));
  EXPECT_NEAR(dc * plan.scale, 41.3, 1.0 * plan.scale);
  std::vector<DenseSample> samples;
  int rel = 0;
  ASSERT_TRUE(DenseFaceDisparities(plan, lim, rim, dc, o, &samples, &rel, &staged));
  EXPECT_GT(samples.size(), 100u);
  const int nb = samples.size() >= 80 && plan.hw >= 6 ? 6 : 3;
  double scale = 0.0;
  std::vector<char> inlier;
  const std::vector<double> coef = RobustSurfaceFit(samples, nb, &scale, &inlier);
  ASSERT_EQ(coef.size(), static_cast<size_t>(nb));
  EXPECT_NEAR(coef[0] * plan.scale, 41.3, 0.1);
  staged.spread_px = scale * plan.scale;
  ASSERT_TRUE(RefineFaceDisparity(pair, box, plan, lim, rim, samples, inlier, coef, nb, rel, dc,
                                  scale, o, &staged));
  EXPECT_EQ(staged.disparity_px, whole.disparity_px);
  EXPECT_EQ(staged.sigma_px, whole.sigma_px);
  EXPECT_EQ(staged.samples, whole.samples);
  EXPECT_NEAR(staged.disparity_px, 41.3, 0.03);

  // A box mostly off the image fails at the first stage.
  FaceDisparity off;
  EXPECT_FALSE(
      PlanFaceRegion(pair.size(), cv::Rect2d(600, 200, 100, 100), 14.0, 95.0, o, &plan, &off));
  EXPECT_EQ(off.status, DisparityStatus::kOutsideImage);
}

TEST(RoiDisparity, SigmaCoversTheErrors) {
  int within = 0, n = 0;
  std::vector<double> ratios;
  for (int i = 0; i < 32; ++i) {
    const testing::BlobTexture tex(kSize, 100 + i, 1.0 + 0.02 * i, 2.0 + 0.04 * i);
    const double d = 16.0 + 2.07 * i;
    const double w = 40.0 + 5.0 * i;
    const cv::Rect2d box(320 - w / 2, 240 - w / 2, w, w);
    cv::Mat l, r;
    MakePair(
        tex, kSize, Around(box), [d](double, double) { return d; }, 1.1, -4.0, 2.0 + (i % 3),
        200 + i, &l, &r);
    const FaceDisparity m = Measure(l, r, box);
    ASSERT_EQ(m.status, DisparityStatus::kOk);
    const double err = std::abs(m.disparity_px - d);
    within += err <= 2.0 * m.sigma_px;
    ratios.push_back(err / m.sigma_px);
    ++n;
  }
  std::sort(ratios.begin(), ratios.end());
  std::printf("within 2 sigma: %d/%d, median |err|/sigma %.2f, max %.2f\n", within, n,
              ratios[ratios.size() / 2], ratios.back());
  EXPECT_GE(within, n * 85 / 100);
  // Not uselessly conservative either: the median error is a sizeable part of sigma.
  EXPECT_GT(ratios[ratios.size() / 2], 0.3);
}

}  // namespace
}  // namespace stereodist
