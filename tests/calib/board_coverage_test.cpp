#include <gtest/gtest.h>

#include "board_render.h"
#include "stereodist/calib/board.h"
#include "stereodist/calib/coverage.h"

namespace stereodist {
namespace {

TEST(Board, ParsesColsByRows) {
  auto b = ParseBoardSize("9x6");
  ASSERT_TRUE(b) << b.error().message;
  EXPECT_EQ(b->cols, 9);
  EXPECT_EQ(b->rows, 6);
  EXPECT_EQ(b->Name(), "9x6");
  EXPECT_EQ(b->CornerCount(), 54);
  EXPECT_TRUE(ParseBoardSize("7X10"));
}

TEST(Board, RejectsMalformedSizes) {
  for (const char* s : {"", "9", "x6", "9x", "9x6x", "axb", "9 x 6", "-9x6", "2x3", "99x6"}) {
    auto b = ParseBoardSize(s);
    EXPECT_FALSE(b) << s;
    if (!b) {
      EXPECT_EQ(b.error().code, ErrorCode::kInvalidArgument);
      EXPECT_NE(b.error().message.find("--board"), std::string::npos) << b.error().message;
    }
  }
}

TEST(Board, RefusesBoardsAmbiguousUnderHalfTurn) {
  for (const char* s : {"8x6", "7x5", "6x6", "9x7"}) {
    auto b = ParseBoardSize(s);
    ASSERT_FALSE(b) << s;
    EXPECT_NE(b.error().message.find("180"), std::string::npos) << b.error().message;
  }
  EXPECT_TRUE(ParseBoardSize("8x5"));
  EXPECT_TRUE(ParseBoardSize("4x11"));
}

TEST(Board, SquareSizeMustBePositiveWhenNeeded) {
  BoardSpec b;
  std::string why;
  EXPECT_TRUE(b.IsValid(&why, false)) << why;  // the default board is valid for recording
  EXPECT_FALSE(b.IsValid(&why, true));
  EXPECT_NE(why.find("--square-mm"), std::string::npos);
  b.square_mm = -3;
  EXPECT_FALSE(b.IsValid(&why, false));
  b.square_mm = 24.5;
  EXPECT_TRUE(b.IsValid(&why, true)) << why;
}

TEST(Board, ObjectPointsAreRowMajorInMetres) {
  BoardSpec b;
  b.square_mm = 20;
  auto p = BoardObjectPoints(b);
  ASSERT_EQ(p.size(), 54u);
  EXPECT_FLOAT_EQ(p[1].x, 0.02f);
  EXPECT_FLOAT_EQ(p[9].y, 0.02f);
  EXPECT_FLOAT_EQ(p[53].x, 0.16f);
  EXPECT_FLOAT_EQ(p[53].y, 0.10f);
}

TEST(Coverage, DefaultsAreValid) {
  std::string why;
  EXPECT_TRUE(CoverageOptions().IsValid(&why)) << why;
}

TEST(Coverage, ParamsOfACentredFrontalBoard) {
  BoardSpec b;
  b.square_mm = 25;
  testing::RenderCamera cam;
  auto pose = testing::PoseLookingAt(b, cam, {319.5, 239.5}, 0.6, 0, 0, 0);
  ViewParams p = ComputeViewParams(testing::ProjectCorners(b, cam, pose), b, cam.size);
  // ROS's formula takes the image as [0, W]; the pixel-centre convention puts the centre at
  // (W - 1) / 2, a fraction of a percent off.
  EXPECT_NEAR(p.x, 0.5, 0.005);
  EXPECT_NEAR(p.y, 0.5, 0.005);
  EXPECT_NEAR(p.skew, 0.0, 1e-6);
  // 8 x 5 squares of 25 mm at 0.6 m with f = 600 px: 200 x 125 px.
  EXPECT_NEAR(p.size, std::sqrt(200.0 * 125.0 / (640 * 480)), 1e-4);
  auto tilted = testing::PoseLookingAt(b, cam, {319.5, 239.5}, 0.6, 0, 40, 0);
  EXPECT_GT(ComputeViewParams(testing::ProjectCorners(b, cam, tilted), b, cam.size).skew, 0.05);
}

TEST(Coverage, ProgressAndSufficiency) {
  CoverageOptions o;
  o.min_views = 3;
  CoverageTracker t(o);
  EXPECT_EQ(t.Progress(0), (std::array<double, 4>{0, 0, 0, 0}));
  ViewParams a{0.1, 0.1, 0.2, 0.1}, b{0.9, 0.85, 0.45, 0.6};
  EXPECT_TRUE(t.IsNew(a, a));
  t.Add(a, a);
  EXPECT_FALSE(t.IsNew(ViewParams{0.15, 0.12, 0.2, 0.1}, ViewParams{0.15, 0.12, 0.2, 0.1}));
  EXPECT_TRUE(t.IsNew(b, b));
  t.Add(b, b);
  auto p = t.Progress(0);
  EXPECT_NEAR(p[0], 1.0, 1e-9);  // 0.8 of X spread, 0.7 needed
  EXPECT_NEAR(p[1], 1.0, 1e-9);
  EXPECT_NEAR(p[2], 1.0, 1e-9);  // size counts from 0: 0.45 of 0.4 needed
  EXPECT_NEAR(p[3], 1.0, 1e-9);
  EXPECT_FALSE(t.Sufficient());  // 2 < min_views
  // The right camera only ever sees small, untilted boards: its bars stay short.
  t.Add(ViewParams{0.5, 0.5, 0.3, 0.3}, ViewParams{0.5, 0.5, 0.1, 0.0});
  EXPECT_TRUE(t.Sufficient());
  CoverageTracker u(o);
  for (int i = 0; i < 3; ++i) {
    u.Add(ViewParams{0.1 + 0.4 * i, 0.1 + 0.4 * i, 0.45, 0.6},
          ViewParams{0.1 + 0.4 * i, 0.1 + 0.4 * i, 0.1, 0.1});
  }
  EXPECT_NEAR(u.MinProgress()[2], 0.1 / 0.4, 1e-9);
  EXPECT_FALSE(u.Sufficient());
}

TEST(Coverage, BarsArePrintedAsInRos) {
  CoverageTracker t;
  t.Add(ViewParams{0.2, 0.3, 0.1, 0.0}, ViewParams{0.2, 0.3, 0.1, 0.0});
  t.Add(ViewParams{0.55, 0.3, 0.2, 0.25}, ViewParams{0.9, 0.3, 0.2, 0.25});
  auto lines = FormatCoverageBars(t, 10);
  ASSERT_EQ(lines.size(), 4u);
  EXPECT_EQ(lines[0], "X     [#####-----]  50%  (L  50% R 100%)");
  EXPECT_EQ(lines[1], "Y     [----------]   0%  (L   0% R   0%)");
  EXPECT_EQ(lines[2], "Size  [#####-----]  50%  (L  50% R  50%)");
  EXPECT_EQ(lines[3], "Skew  [#####-----]  50%  (L  50% R  50%)");
}

}  // namespace
}  // namespace stereodist
