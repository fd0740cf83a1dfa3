#include "stereodist/stereo/remap.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

namespace stereodist {
namespace {

// Fixed-point maps of a mildly rotated, scaled and shifted view whose points reach past every
// border of a `src_size` image by `overshoot` pixels, with every 1/32 fraction occurring.
void Maps(cv::Size dst_size, cv::Size src_size, double overshoot, uint64_t seed, cv::Mat* map1,
          cv::Mat* map2) {
  cv::RNG rng(seed);
  cv::Mat mx(dst_size, CV_32FC1), my(dst_size, CV_32FC1);
  const double angle = rng.uniform(-0.1, 0.1);
  const double sx = (src_size.width + 2 * overshoot) / dst_size.width;
  const double sy = (src_size.height + 2 * overshoot) / dst_size.height;
  for (int y = 0; y < dst_size.height; ++y) {
    for (int x = 0; x < dst_size.width; ++x) {
      const double u = x * sx - overshoot, v = y * sy - overshoot;
      mx.at<float>(y, x) =
          static_cast<float>(u + angle * (v - src_size.height / 2.0) + rng.uniform(-0.5, 0.5));
      my.at<float>(y, x) =
          static_cast<float>(v - angle * (u - src_size.width / 2.0) + rng.uniform(-0.5, 0.5));
    }
  }
  cv::convertMaps(mx, my, *map1, *map2, CV_16SC2, false);
}

cv::Mat Noise(cv::Size size, uint64_t seed) {
  cv::Mat m(size, CV_8UC1);
  cv::RNG(seed).fill(m, cv::RNG::UNIFORM, 0, 256);
  return m;
}

TEST(RemapBilinear, SameAsCvRemapInsideAndOnBothBorders) {
  for (const int border : {cv::BORDER_REPLICATE, cv::BORDER_CONSTANT}) {
    for (uint64_t seed = 1; seed <= 6; ++seed) {
      const cv::Size src_size(37 + 11 * static_cast<int>(seed), 29 + 7 * static_cast<int>(seed));
      const cv::Mat src = Noise(src_size, seed);
      cv::Mat map1, map2;
      Maps(cv::Size(53, 41), src_size, 3.0, seed, &map1, &map2);
      cv::Mat want, got;
      cv::remap(src, want, map1, map2, cv::INTER_LINEAR, border);
      RemapBilinear(src, map1, map2, border, &got);
      ASSERT_EQ(got.size(), want.size());
      ASSERT_EQ(got.type(), CV_8UC1);
      EXPECT_EQ(cv::countNonZero(got != want), 0) << "border " << border << " seed " << seed;
    }
  }
}

TEST(RemapBilinear, EveryFractionGivesOpenCvsWeights) {
  // One destination pixel per 1/32 x 1/32 fraction, on extreme grey values, where a weight off
  // by one would change a pixel; and a saturated corner (255s) where the sum must not wrap.
  const cv::Mat src = Noise(cv::Size(64, 64), 7);
  cv::Mat extreme = src.clone();
  extreme(cv::Rect(0, 0, 32, 32)).setTo(255);
  cv::Mat map1(32, 32 * 4, CV_16SC2), map2(32, 32 * 4, CV_16UC1);
  for (int fy = 0; fy < 32; ++fy) {
    for (int fx = 0; fx < 32 * 4; ++fx) {
      map1.at<cv::Vec2s>(fy, fx) =
          cv::Vec2s(static_cast<int16_t>((fx * 13) % 60), static_cast<int16_t>((fy * 7 + fx) % 60));
      map2.at<uint16_t>(fy, fx) = static_cast<uint16_t>(fy * 32 + fx % 32);
    }
  }
  for (const cv::Mat* image : {&src, static_cast<const cv::Mat*>(&extreme)}) {
    cv::Mat want, got;
    cv::remap(*image, want, map1, map2, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
    RemapBilinear(*image, map1, map2, cv::BORDER_REPLICATE, &got);
    EXPECT_EQ(cv::countNonZero(got != want), 0);
  }
}

TEST(RemapBilinear, WritesARegionInPlaceFromSubMapsAndASubImage) {
  const cv::Mat big = Noise(cv::Size(120, 90), 3);
  const cv::Mat src = big(cv::Rect(5, 4, 100, 80));  // a source with a step wider than its row
  cv::Mat map1, map2;
  Maps(cv::Size(100, 80), src.size(), 2.0, 11, &map1, &map2);
  const cv::Rect roi(17, 9, 40, 33);
  cv::Mat want;
  cv::remap(src, want, map1(roi), map2(roi), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  cv::Mat canvas(80, 100, CV_8UC1, cv::Scalar(42));
  cv::Mat region = canvas(roi);
  const uint8_t* before = region.data;
  RemapBilinear(src, map1(roi), map2(roi), cv::BORDER_REPLICATE, &region);
  EXPECT_EQ(region.data, before);  // written in place
  EXPECT_EQ(cv::countNonZero(region != want), 0);
  cv::Mat outside = canvas.clone();
  outside(roi).setTo(42);
  EXPECT_EQ(cv::countNonZero(outside != 42), 0);  // nothing outside the region touched
}

TEST(RemapBilinear, ColourImagesGoThroughCvRemap) {
  cv::Mat src(30, 40, CV_8UC3);
  cv::RNG(5).fill(src, cv::RNG::UNIFORM, 0, 256);
  cv::Mat map1, map2;
  Maps(cv::Size(40, 30), src.size(), 1.0, 5, &map1, &map2);
  cv::Mat want, got;
  cv::remap(src, want, map1, map2, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  RemapBilinear(src, map1, map2, cv::BORDER_CONSTANT, &got);
  ASSERT_EQ(got.type(), CV_8UC3);
  EXPECT_EQ(cv::norm(got, want, cv::NORM_INF), 0.0);
}

}  // namespace
}  // namespace stereodist
