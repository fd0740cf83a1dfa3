#include "stereodist/pipeline/tracker.h"

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/core.hpp>

namespace stereodist {
namespace {

TEST(TrackerOptions, DefaultsAreValid) {
  std::string err;
  EXPECT_TRUE(TrackerOptions{}.IsValid(&err)) << err;
  EXPECT_TRUE(FilterOptions{}.IsValid(&err)) << err;
}

TEST(TrackerOptions, FollowOptionsAreChecked) {
  std::string err;
  TrackerOptions o;
  o.follow_frames = 31;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("follow_frames"), std::string::npos) << err;
  o = TrackerOptions{};
  o.follow_min_zncc = 1.0;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("follow_min_zncc"), std::string::npos) << err;
}

TEST(FaceTracker, IdsAreStableAndNewFacesGetNewIds) {
  FaceTracker t(TrackerOptions{}, FilterOptions{});
  auto m = t.Update({}, {cv::Rect2d(100, 100, 50, 50)});
  ASSERT_EQ(m.size(), 1u);
  EXPECT_EQ(t.tracks()[0].id, 1);
  for (int i = 1; i <= 5; ++i) {
    const cv::Rect2d moved(100 + 4 * i, 100, 50, 50);
    std::vector<cv::Rect2d> found;
    if (i == 3) found.push_back(cv::Rect2d(400, 200, 40, 40));
    std::vector<std::optional<cv::Rect2d>> tracked(t.tracks().size());
    tracked[0] = moved;
    if (t.tracks().size() > 1) tracked[1] = cv::Rect2d(400, 200, 40, 40);
    t.Update(tracked, found);
    EXPECT_EQ(t.tracks()[0].id, 1);
    EXPECT_EQ(t.tracks()[0].box.x, moved.x);
  }
  ASSERT_EQ(t.tracks().size(), 2u);
  EXPECT_EQ(t.tracks()[1].id, 2);
  // The prediction follows the motion (4 px per frame).
  EXPECT_NEAR(t.Predict()[0].x, 124.0, 2.0);
}

TEST(FaceTracker, CoastsThenDropsALostFace) {
  TrackerOptions o;
  o.max_coast_frames = 2;
  o.max_lost_frames = 4;
  FaceTracker t(o, FilterOptions{});
  t.Update({}, {cv::Rect2d(100, 100, 50, 50)});
  for (int i = 1; i <= 6; ++i) {
    const auto measure = t.Update({std::nullopt}, {});
    if (i <= 2) {
      EXPECT_EQ(measure.size(), 1u) << "coasting frame " << i;
    } else {
      EXPECT_TRUE(measure.empty()) << "frame " << i;
    }
    for (size_t k : measure) t.MarkMeasured(k, true);
    t.Prune();
    EXPECT_EQ(t.tracks().size(), i <= 4 ? 1u : 0u) << "frame " << i;
  }
  // A face seen again later gets a new id.
  t.Update({}, {cv::Rect2d(100, 100, 50, 50)});
  EXPECT_EQ(t.tracks()[0].id, 2);
}

TEST(DepthFilter, OffGivesRawValues) {
  DepthFilter f(FilterOptions{});
  for (int i = 0; i < 5; ++i) {
    const auto [z, s] = f.Update(i * 33'000'000LL, 1.0 + 0.01 * i, 0.004);
    EXPECT_EQ(z, 1.0 + 0.01 * i);
    EXPECT_EQ(s, 0.004);
  }
}

// A steady head: the filter reduces the noise and its sigma stays honest.
TEST(DepthFilter, OnReducesNoiseOfASteadyFace) {
  FilterOptions o;
  o.enabled = true;
  o.accel_sigma_mps2 = 0.5;
  DepthFilter f(o);
  cv::RNG rng(3);
  double raw_sq = 0, filt_sq = 0, within = 0;
  const int n = 300;
  for (int i = 0; i < n; ++i) {
    const double truth = 1.2 + 0.05 * std::sin(i * 0.01);
    const double meas = truth + rng.gaussian(0.01);
    const auto [z, s] = f.Update(i * 33'333'333LL, meas, 0.01);
    if (i < 30) continue;
    raw_sq += (meas - truth) * (meas - truth);
    filt_sq += (z - truth) * (z - truth);
    within += std::abs(z - truth) <= 2 * s;
  }
  EXPECT_LT(filt_sq, 0.25 * raw_sq);
  EXPECT_GT(within / (n - 30), 0.85);
}

TEST(DepthFilter, RestartsOnAJump) {
  FilterOptions o;
  o.enabled = true;
  DepthFilter f(o);
  for (int i = 0; i < 20; ++i) f.Update(i * 33'333'333LL, 1.0, 0.005);
  const auto [z, s] = f.Update(20 * 33'333'333LL, 2.0, 0.01);
  EXPECT_EQ(z, 2.0);
  EXPECT_EQ(s, 0.01);
}

}  // namespace
}  // namespace stereodist
