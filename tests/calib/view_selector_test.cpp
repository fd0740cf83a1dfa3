#include "stereodist/calib/view_selector.h"

#include <gtest/gtest.h>

#include "board_render.h"

namespace stereodist {
namespace {

using testing::PoseLookingAt;
using testing::RenderBoard;
using testing::RenderRig;
using testing::RenderStyle;

class ViewSelectorTest : public ::testing::Test {
 protected:
  ViewSelectorTest() { board_.square_mm = 25; }
  std::pair<cv::Mat, cv::Mat> Pair(const testing::BoardPose& p, double blur = 0.8,
                                   uint32_t seed = 1) {
    RenderStyle s;
    s.blur_sigma_px = blur;
    s.noise_sigma = 1.5;
    s.seed = seed;
    cv::Mat l = RenderBoard(board_, rig_.left, p, s);
    s.seed = seed + 1000;
    cv::Mat r = RenderBoard(board_, rig_.right, rig_.RightPose(p), s);
    return {l, r};
  }
  BoardSpec board_;
  RenderRig rig_;
};

TEST_F(ViewSelectorTest, DefaultsAreValid) {
  std::string why;
  EXPECT_TRUE(ViewSelectorOptions().IsValid(&why)) << why;
}

TEST_F(ViewSelectorTest, KeepsStillSharpNewViewsOnly) {
  ViewSelector sel(board_, ViewSelectorOptions());
  auto a = PoseLookingAt(board_, rig_.left, {280, 220}, 0.6, 10, -10, 0);
  auto b = PoseLookingAt(board_, rig_.left, {380, 280}, 0.8, -25, 20, 15);
  auto [al, ar] = Pair(a);
  auto [al2, ar2] = Pair(a, 0.8, 7);  // same pose, other noise
  auto [bl, br] = Pair(b);
  auto [bl_blur, br_blur] = Pair(b, 3.5);
  cv::Mat blank(rig_.left.size, CV_8U, cv::Scalar(120));

  EXPECT_EQ(sel.Feed(al, ar, 1.0).decision, ViewDecision::kMoving);  // nothing to compare with
  ViewVerdict kept = sel.Feed(al2, ar2, 1.0);
  EXPECT_EQ(kept.decision, ViewDecision::kKept);
  EXPECT_LT(kept.motion_px, 0.2);
  EXPECT_EQ(sel.Feed(al, ar, 1.0).decision, ViewDecision::kSimilar);
  EXPECT_EQ(sel.Feed(bl, br, 1.0).decision, ViewDecision::kMoving);  // jumped from a to b
  EXPECT_EQ(sel.Feed(bl_blur, br_blur, 1.0).decision, ViewDecision::kBlurred);
  EXPECT_EQ(sel.Feed(bl, br, 40.0).decision, ViewDecision::kSkewed);
  EXPECT_EQ(sel.Feed(bl, br, 1.0).decision, ViewDecision::kKept);
  EXPECT_EQ(sel.Feed(bl, blank, 1.0).decision, ViewDecision::kLeftOnly);
  EXPECT_EQ(sel.Feed(blank, br, 1.0).decision, ViewDecision::kRightOnly);
  EXPECT_EQ(sel.Feed(blank, blank, 1.0).decision, ViewDecision::kNoBoard);

  EXPECT_EQ(sel.coverage().views(), 2);
  EXPECT_EQ(sel.pairs_seen(), 10u);
  const auto& c = sel.counts();
  EXPECT_EQ(c[static_cast<int>(ViewDecision::kKept)], 2u);
  EXPECT_EQ(c[static_cast<int>(ViewDecision::kMoving)], 2u);
  EXPECT_EQ(c[static_cast<int>(ViewDecision::kSimilar)], 1u);
  EXPECT_STREQ(ViewDecisionName(ViewDecision::kRightOnly), "right-only");
}

TEST_F(ViewSelectorTest, SlowDriftCountsAsStillButAJumpDoesNot) {
  ViewSelectorOptions o;
  o.max_motion_px = 2.0;
  ViewSelector sel(board_, o);
  auto p0 = PoseLookingAt(board_, rig_.left, {300, 240}, 0.7, 0, 0, 0);
  auto p1 = PoseLookingAt(board_, rig_.left, {301, 240}, 0.7, 0, 0, 0);  // 1 px
  auto p2 = PoseLookingAt(board_, rig_.left, {306, 240}, 0.7, 0, 0, 0);  // 5 px more
  auto [l0, r0] = Pair(p0);
  auto [l1, r1] = Pair(p1);
  auto [l2, r2] = Pair(p2);
  sel.Feed(l0, r0, 0);
  ViewVerdict v1 = sel.Feed(l1, r1, 0);
  EXPECT_EQ(v1.decision, ViewDecision::kKept);
  EXPECT_NEAR(v1.motion_px, 1.0, 0.1);
  ViewVerdict v2 = sel.Feed(l2, r2, 0);
  EXPECT_EQ(v2.decision, ViewDecision::kMoving);
  EXPECT_NEAR(v2.motion_px, 5.0, 0.2);
}

}  // namespace
}  // namespace stereodist
