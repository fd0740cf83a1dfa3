// FaceMotion's shared reduction (ReducedRegion): a match that cuts from one gives the bits it
// gives without it, wherever the shared region lies around what it reads.
#include "stereodist/stereo/face_motion.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "stereo_test_util.h"

namespace stereodist {
namespace {

using testing::Bits;

void ExpectSameBits(const FaceMotion& a, const FaceMotion& b) {
  EXPECT_EQ(a.status, b.status);
  EXPECT_EQ(Bits(a.shift_px.x), Bits(b.shift_px.x));
  EXPECT_EQ(Bits(a.shift_px.y), Bits(b.shift_px.y));
  EXPECT_EQ(Bits(a.scale), Bits(b.scale));
  EXPECT_EQ(Bits(a.shift_sigma_px), Bits(b.shift_sigma_px));
  EXPECT_EQ(Bits(a.scale_sigma), Bits(b.scale_sigma));
  EXPECT_EQ(Bits(a.zncc), Bits(b.zncc));
  EXPECT_EQ(a.iterations, b.iterations);
}

// Both images reduced over regions larger than the match reads by 0 to 37 px on each side (the
// region's border falls on every phase of the level's grid), for faces of several sizes (levels
// 0 to 3), one at the image's edge, and smoothings whose padding the sharing keeps (0, 0.6, 1)
// or not (2.5: not shared).
TEST(FaceMotion, SharedReductionGivesTheSameBits) {
  const cv::Mat tex32 = testing::MakeTexture(cv::Size(640, 480), 7, 2.0);
  cv::Mat prev;
  tex32.convertTo(prev, CV_8U);
  const cv::Mat m = (cv::Mat_<double>(2, 3) << 1, 0, -2.3, 0, 1, 1.7);
  cv::Mat cur;
  cv::warpAffine(prev, cur, m, prev.size(), cv::INTER_CUBIC, cv::BORDER_REPLICATE);
  ReducedRegion prev_shared, cur_shared;
  FaceMotionWorkspace ws;
  int ok = 0, compared = 0;
  for (const double sigma : {0.0, 0.6, 1.0, 2.5}) {
    FaceMotionOptions o;
    o.presmooth_sigma_px = sigma;
    for (const cv::Rect2d box : {cv::Rect2d(250, 170, 120, 130), cv::Rect2d(300, 220, 45, 50),
                                 cv::Rect2d(150, 60, 300, 320), cv::Rect2d(560, 200, 80, 90),
                                 cv::Rect2d(270, 190, 22, 24)}) {
      const cv::Point2d guess(2.0, -1.5);
      const FaceMotion alone = RefineFaceMotion(prev, cur, box, guess, o, &ws);
      const FaceMatchFootprint fp = RefineFootprint(box, guess, o);
      const int level = o.Level(box.width, 5);
      for (const int grow : {0, 5, 37}) {
        const cv::Rect more(-grow, -grow + 3, 2 * grow + 1, 2 * grow);
        prev_shared.Reduce(prev, level,
                           cv::Rect(fp.prev.tl() + more.tl(), fp.prev.size() + more.size()));
        cur_shared.Reduce(cur, level,
                          cv::Rect(fp.cur.tl() + more.tl(), fp.cur.size() + more.size()));
        ExpectSameBits(alone,
                       RefineFaceMotion(prev, cur, box, guess, o, &ws, &prev_shared, &cur_shared));
        ++compared;
      }
      // One of another level is not used.
      cur_shared.Reduce(cur, level + 1, fp.cur);
      ExpectSameBits(alone, RefineFaceMotion(prev, cur, box, guess, o, &ws, nullptr, &cur_shared));
      ok += alone.status == FaceMotionStatus::kOk;
    }
  }
  EXPECT_EQ(compared, 60);
  EXPECT_GE(ok, 12);
}

}  // namespace
}  // namespace stereodist
