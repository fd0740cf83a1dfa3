// Middlebury 2014 development scenes (tests/data/middlebury, quarter size): the depth map
// scored against ground truth on the non-occluded pixels (no output counts as bad), with the
// calibration given as a user would give it (M1 D1 M2 D2 R T from calib.txt), beside
// OpenCV's stereo_match sample SGBM on the same images. Also the calib.txt reader.
#include "stereodist/depthmap/middlebury.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "stereodist/depthmap/depthmap.h"
#include "stereodist/depthmap/score.h"
#include "stereodist/io/pfm.h"

namespace stereodist {
namespace {

namespace fs = std::filesystem;

const fs::path kData = fs::path(STEREODIST_SOURCE_DIR) / "tests/data/middlebury";

TEST(MiddleburyCalib, ReadsCalibTxtWithDoffs) {
  const std::string text =
      "cam0=[989.886 0 392.942; 0 989.886 243.221; 0 0 1]\n"
      "cam1=[989.886 0 412.274; 0 989.886 243.221; 0 0 1]\n"
      "doffs=19.332\nbaseline=236.922\nwidth=735\nheight=485\nndisp=75\nisint=0\nvmin=6\n"
      "vmax=69\ndyavg=0.324\ndymax=1.298\n";
  Result<MiddleburyCalib> mc = ParseMiddleburyCalib(text, "calib.txt");
  ASSERT_TRUE(mc) << mc.error().message;
  EXPECT_NEAR(mc->doffs_px, 19.332, 1e-9);
  EXPECT_EQ(mc->ndisp, 75);
  EXPECT_EQ(mc->calib.image_size, cv::Size(735, 485));
  EXPECT_NEAR(mc->calib.T.at<double>(0), -0.236922, 1e-12);
  EXPECT_EQ(mc->calib.M2.at<double>(0, 2), 412.274);
  // The full left view of this "calibration" is the images as they are, doffs kept.
  RectifierOptions ro;
  ro.view = RectifiedView::kFullLeft;
  Result<Rectifier> r = Rectifier::Create(mc->calib, ro);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_NEAR(r->geometry().cx_left_px, 392.942, 1e-6);
  EXPECT_NEAR(r->geometry().cx_right_px, 412.274, 1e-6);
  EXPECT_NEAR(r->geometry().focal_px, 989.886, 1e-6);
  // Z = baseline f / (d + doffs): 236.922 mm * 989.886 / (40 + 19.332) px.
  EXPECT_NEAR(r->geometry().DepthFromDisparity(40.0), 0.236922 * 989.886 / (40 + 19.332), 1e-6);
}

TEST(MiddleburyCalib, BadFilesNameTheKey) {
  const std::string good_cams =
      "cam0=[100 0 50; 0 100 40; 0 0 1]\ncam1=[100 0 55; 0 100 40; 0 0 1]\n";
  struct Case {
    std::string text, key;
  } cases[] = {
      {"baseline=10\nwidth=100\nheight=80\nndisp=16\n", "cam0"},
      {good_cams + "width=100\nheight=80\nndisp=16\n", "baseline"},
      {good_cams + "baseline=ten\nwidth=100\nheight=80\nndisp=16\n", "baseline"},
      {good_cams + "baseline=10\nwidth=100.5\nheight=80\nndisp=16\n", "width"},
      {good_cams + "baseline=10\nwidth=100\nheight=80\nndisp=16\ndoffs=7\n", "doffs"},
      {"cam0=[100 0 50; 0 100 40]\ncam1=[100 0 55; 0 100 40; 0 0 1]\nbaseline=10\nwidth=100\n"
       "height=80\nndisp=16\n",
       "cam0"},
      {good_cams + "baseline=10\nwidth=100\nheight=80\nndisp=16\ngarbage\n", "line 7"},
  };
  for (const Case& c : cases) {
    Result<MiddleburyCalib> mc = ParseMiddleburyCalib(c.text, "x/calib.txt");
    ASSERT_FALSE(mc) << c.text;
    EXPECT_EQ(mc.error().code, ErrorCode::kCorrupt);
    EXPECT_NE(mc.error().message.find("x/calib.txt"), std::string::npos) << mc.error().message;
    EXPECT_NE(mc.error().message.find(c.key), std::string::npos) << mc.error().message;
  }
  EXPECT_EQ(LoadMiddleburyCalib("/nonexistent/calib.txt").error().code, ErrorCode::kNotFound);
}

TEST(ScoreDisparity, CountsMissingOutputAsBad) {
  cv::Mat gt(1, 6, CV_32F, cv::Scalar(10.0f));
  gt.at<float>(0, 5) = std::numeric_limits<float>::infinity();  // unknown: not scored
  cv::Mat d = (cv::Mat_<float>(1, 6) << 10.2f, 10.7f, 11.5f, 13.0f,
               std::numeric_limits<float>::infinity(), 50.0f);
  cv::Mat mask(1, 6, CV_8U, cv::Scalar(255));
  DisparityScore s = ScoreDisparity(d, gt, mask);
  EXPECT_EQ(s.pixels, 5);
  EXPECT_DOUBLE_EQ(s.density, 4.0 / 5);
  EXPECT_DOUBLE_EQ(s.bad_0_5, 4.0 / 5);  // 0.7, 1.5, 3.0 and the missing one
  EXPECT_DOUBLE_EQ(s.bad_1, 3.0 / 5);
  EXPECT_DOUBLE_EQ(s.bad_2, 2.0 / 5);
  EXPECT_DOUBLE_EQ(s.bad_4, 1.0 / 5);
  EXPECT_NEAR(s.mean_abs_error_px, (0.2 + 0.7 + 1.5 + 3.0) / 4, 1e-6);
  EXPECT_NEAR(s.median_abs_error_px, 1.5, 1e-6);  // the upper median of 4
  mask.at<uint8_t>(0, 3) = 128;                   // occluded: not scored
  EXPECT_EQ(ScoreDisparity(d, gt, mask).pixels, 4);
  EXPECT_EQ(ScoreDisparity(d, gt, cv::Mat(1, 5, CV_8U)).pixels, 0);  // size mismatch
}

struct Scene {
  cv::Mat left, right, gt, mask;
  MiddleburyCalib calib;
};

bool LoadScene(const std::string& name, Scene* s) {
  const fs::path d = kData / name;
  Result<MiddleburyCalib> mc = LoadMiddleburyCalib(d / "calib.txt");
  Result<cv::Mat> gt = ReadPfm(d / "disp0GT.pfm");
  if (!mc || !gt) return false;
  s->calib = *mc;
  s->gt = *gt;
  s->left = cv::imread((d / "im0.png").string(), cv::IMREAD_COLOR);
  s->right = cv::imread((d / "im1.png").string(), cv::IMREAD_COLOR);
  s->mask = cv::imread((d / "mask0nocc.png").string(), cv::IMREAD_GRAYSCALE);
  return !s->left.empty() && !s->right.empty() && !s->mask.empty();
}

// Measured figures of each development scene (README table) with a small margin: a change
// that makes any of them worse fails here.
struct Expected {
  const char* scene;
  double bad_0_5, bad_1, bad_2, density, median_px;
};

class MiddleburyScene : public ::testing::TestWithParam<Expected> {};

TEST_P(MiddleburyScene, BeatsTheLimitsAndOpenCvSgbm) {
  const Expected& e = GetParam();
  Scene s;
  ASSERT_TRUE(LoadScene(e.scene, &s)) << "missing files in " << (kData / e.scene);
  Result<DepthMap> map =
      ComputeDepthMap(s.calib.calib, s.left, s.right, MiddleburyDepthMapOptions(s.calib));
  ASSERT_TRUE(map) << map.error().message;
  // Full left view of an already rectified pair: the disparity is in the input's pixels.
  ASSERT_EQ(map->disparity_px.size(), s.gt.size());
  const DisparityScore ours = ScoreDisparity(map->disparity_px, s.gt, s.mask);
  const DisparityScore sgbm = ScoreDisparity(SampleSgbmDisparity(s.left, s.right), s.gt, s.mask);
  ASSERT_GT(ours.pixels, 100000);
  constexpr double kMargin = 0.005;  // half a percentage point
  EXPECT_LE(ours.bad_0_5, e.bad_0_5 + kMargin);
  EXPECT_LE(ours.bad_1, e.bad_1 + kMargin);
  EXPECT_LE(ours.bad_2, e.bad_2 + kMargin);
  EXPECT_GE(ours.density, e.density - kMargin);
  EXPECT_LE(ours.median_abs_error_px, e.median_px + 0.005);
  // The acceptance limits, and better than the OpenCV sample on every figure.
  EXPECT_LE(ours.bad_2, 0.12);
  EXPECT_LE(ours.bad_1, 0.17);
  EXPECT_LE(ours.bad_0_5, 0.28);
  EXPECT_GE(ours.density, 0.92);
  EXPECT_LE(ours.median_abs_error_px, 0.20);
  EXPECT_LT(ours.bad_0_5, sgbm.bad_0_5);
  EXPECT_LT(ours.bad_1, sgbm.bad_1);
  EXPECT_LT(ours.bad_2, sgbm.bad_2);
  EXPECT_LT(ours.bad_4, sgbm.bad_4);
  EXPECT_GT(ours.density, sgbm.density);
  EXPECT_LT(ours.mean_abs_error_px, sgbm.mean_abs_error_px);
  EXPECT_LT(ours.median_abs_error_px, sgbm.median_abs_error_px);
  std::printf("%s\n%s\n%s\n", ScoreTableHeader().c_str(),
              ScoreTableRow(std::string(e.scene) + " stereodist", ours).c_str(),
              ScoreTableRow(std::string(e.scene) + " OpenCV sample SGBM", sgbm).c_str());
}

INSTANTIATE_TEST_SUITE_P(DevScenes, MiddleburyScene,
                         ::testing::Values(Expected{"Recycle", 0.203, 0.101, 0.069, 0.972, 0.197},
                                           Expected{"Pipes", 0.173, 0.120, 0.105, 0.946, 0.161}),
                         [](const auto& info) { return std::string(info.param.scene); });

}  // namespace
}  // namespace stereodist
