#include "stereodist/calib/stereo_calibrator.h"

#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>

#include "board_render.h"
#include "stereodist/calib/chessboard_detector.h"
#include "stereodist/calib/collect.h"
#include "stereodist/calib/epipolar.h"
#include "stereodist/calib/report.h"

namespace stereodist {
namespace {

BoardSpec Board96() {
  BoardSpec b;
  b.square_mm = 25;
  return b;
}

// OpenCV's real sample pairs, detected with the offline detector.
std::vector<CalibrationView> OpenCvSampleViews(cv::Size* size) {
  const char* ids[] = {"01", "02", "03", "04", "05", "06", "07",
                       "08", "09", "11", "12", "13", "14"};
  std::vector<CalibrationView> views;
  for (const char* id : ids) {
    CalibrationView v;
    v.label = id;
    v.pair_id = views.size();
    for (int c = 0; c < 2; ++c) {
      cv::Mat g = cv::imread(std::string(STEREODIST_TEST_DATA_DIR) + "/opencv-stereo-calib/" +
                                 (c ? "right" : "left") + id + ".jpg",
                             cv::IMREAD_GRAYSCALE);
      *size = g.size();
      ChessboardDetection d = DetectChessboard(g, Board96(), OfflineDetectorOptions());
      if (!d.found) return {};
      (c ? v.right : v.left) = d.corners;
      (c ? v.right_image : v.left_image) = g;  // as `calibrate` passes them
    }
    views.push_back(v);
  }
  return views;
}

TEST(StereoCalibrator, DefaultsAreValid) {
  std::string why;
  EXPECT_TRUE(CalibratorOptions().IsValid(&why)) << why;
  CalibratorOptions o;
  o.sigma_disparity_px = 0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("sigma_disparity_px"), std::string::npos);
}

// Acceptance: all 13 real pairs used, stereo RMS <= 0.45 px (OpenCV's own sample, with its
// fixed-model flags, reports 0.63), rectified mean |dy| <= 0.15 px.
TEST(StereoCalibrator, OpenCvSamplePairsMeetTheAcceptanceBounds) {
  cv::Size size;
  auto views = OpenCvSampleViews(&size);
  ASSERT_EQ(views.size(), 13u);
  auto out = CalibrateStereo(views, Board96(), size, CalibratorOptions());
  ASSERT_TRUE(out) << out.error().message;
  const CalibrationReport& r = out->report;
  EXPECT_EQ(r.views_used, 13);
  EXPECT_LE(r.stereo_rms_px, 0.45);
  EXPECT_LE(r.epipolar_mean_px, 0.15);
  EXPECT_GT(r.epipolar_p95_px, r.epipolar_mean_px);
  for (const ViewError& v : r.views) EXPECT_FALSE(v.outlier) << v.label;
  // The report's numbers are those of the calibration.
  EXPECT_NEAR(r.baseline_mm, out->calibration.BaselineM() * 1e3, 1e-9);
  EXPECT_NEAR(r.rect_focal_px, out->calibration.FocalPx(), 1e-9);
  // sigma_Z = Z^2 sigma_d / (f B)
  ASSERT_EQ(r.uncertainty.size(), 3u);
  EXPECT_NEAR(r.uncertainty[1].sigma_mm,
              1.0 * 0.25 / (r.rect_focal_px * r.baseline_mm * 1e-3) * 1e3, 1e-9);
  EXPECT_NEAR(r.uncertainty[2].sigma_mm, 4 * r.uncertainty[1].sigma_mm, 1e-9);
  EXPECT_EQ(CalibrationVerdict(r), "good");
  std::string text = FormatCalibrationReport(r);
  EXPECT_NE(text.find("13 of 13 pairs used"), std::string::npos) << text;
  EXPECT_EQ(CalibrationReportToJson(r)["views_used"], 13);
}

// An ideal rendered rig (no distortion) with noise and JPEG: the truth is recovered.
// The rendered rig: the right camera's intrinsics a little off the left's, turned and shifted.
testing::RenderRig TestRig() {
  testing::RenderRig rig;
  rig.right.K = cv::Matx33d(606, 0, 322.3, 0, 605, 236.8, 0, 0, 1);
  cv::Rodrigues(cv::Vec3d(0.004, -0.008, 0.003), rig.R);
  rig.T = cv::Vec3d(-0.060, 0.0004, -0.0006);
  return rig;
}

// View `index` of the board at `pose`, as a webcam sees it (blur, noise, JPEG), not detected yet.
CalibrationView RenderedView(const BoardSpec& b, const testing::RenderRig& rig,
                             const testing::BoardPose& pose, size_t index) {
  testing::RenderStyle s;
  s.blur_sigma_px = 0.8;
  s.noise_sigma = 2.0;
  s.jpeg_quality = 90;
  s.seed = static_cast<uint32_t>(index + 1);
  CalibrationView v;
  v.pair_id = index;
  v.label = "view " + std::to_string(index);
  v.left_image = testing::RenderBoard(b, rig.left, pose, s);
  s.seed += 100;
  v.right_image = testing::RenderBoard(b, rig.right, rig.RightPose(pose), s);
  return v;
}

// The tolerances of the acceptance criteria: focal length and baseline within 0.1 %, principal
// point within 1 px.
void ExpectTheRig(const StereoCalibration& c, const testing::RenderRig& rig) {
  const cv::Matx33d* K[2] = {&rig.left.K, &rig.right.K};
  const cv::Mat* M[2] = {&c.M1, &c.M2};
  for (int i = 0; i < 2; ++i) {
    EXPECT_NEAR(M[i]->at<double>(0, 0), (*K[i])(0, 0), 1e-3 * (*K[i])(0, 0)) << i;
    EXPECT_NEAR(M[i]->at<double>(1, 1), (*K[i])(1, 1), 1e-3 * (*K[i])(1, 1)) << i;
    EXPECT_NEAR(M[i]->at<double>(0, 2), (*K[i])(0, 2), 1.0) << i;
    EXPECT_NEAR(M[i]->at<double>(1, 2), (*K[i])(1, 2), 1.0) << i;
  }
  EXPECT_NEAR(cv::norm(c.T), cv::norm(rig.T), 1e-3 * cv::norm(rig.T));
}

TEST(StereoCalibrator, RecoversARenderedRig) {
  const BoardSpec b = Board96();
  const testing::RenderRig rig = TestRig();
  std::vector<CalibrationView> views;
  for (const auto& pose : testing::RandomStereoPoses(b, rig, 20, 5)) {
    CalibrationView v = RenderedView(b, rig, pose, views.size());
    auto l = DetectChessboard(v.left_image, b, DetectorOptions());
    auto r = DetectChessboard(v.right_image, b, DetectorOptions());
    ASSERT_TRUE(l.found && r.found) << v.label;
    v.left = l.corners;
    v.right = r.corners;
    views.push_back(v);
  }
  auto out = CalibrateStereo(views, b, rig.left.size, CalibratorOptions());
  ASSERT_TRUE(out) << out.error().message;
  const StereoCalibration& c = out->calibration;
  ExpectTheRig(c, rig);
  EXPECT_LT(out->report.stereo_rms_px, 0.1);
  EXPECT_LT(out->report.epipolar_mean_px, 0.05);
  EXPECT_EQ(out->report.fronto_parallel_views, 40);  // every view refined once more
}

// Renders `n` views of `b` on the rig of RecoversARenderedRig, detects and pairs them as
// `calibrate` does, calibrates, and checks the truth with the same tolerances.
void CalibratesARenderedRig(const BoardSpec& b, int n, double min_visible, int turn_every) {
  const testing::RenderRig rig = TestRig();
  std::vector<CalibrationView> views;
  int partial = 0, turned = 0;
  for (const auto& pose : testing::RandomStereoPoses(b, rig, n, 7, min_visible, turn_every)) {
    CalibrationView v = RenderedView(b, rig, pose, views.size());
    auto l = DetectChessboard(v.left_image, b, DetectorOptions());
    auto r = DetectChessboard(v.right_image, b, DetectorOptions());
    ASSERT_TRUE(l.found && r.found) << v.label << ": " << l.failure << " / " << r.failure;
    ASSERT_TRUE(PairDetections(b, &l, &r, nullptr)) << v.label;
    partial += !l.ids.empty() && static_cast<int>(l.ids.size()) < b.CornerCount();
    // Turned views of an ambiguous board: the detector numbers them from the other end.
    turned += turn_every > 0 &&
              cv::norm(l.corners[0] - testing::ProjectCorners(b, rig.left, pose)[0]) > 1;
    v.left = l.corners;
    v.right = r.corners;
    v.ids = l.ids;
    views.push_back(v);
  }
  if (min_visible < 1.0) {
    EXPECT_GE(partial, n / 3) << "too few views with part of the board out";
  }
  if (turn_every > 0) {
    EXPECT_GE(turned, n / turn_every / 2) << "too few views numbered turned";
  }
  auto out = CalibrateStereo(views, b, rig.left.size, CalibratorOptions());
  ASSERT_TRUE(out) << out.error().message;
  const StereoCalibration& c = out->calibration;
  ExpectTheRig(c, rig);
  const cv::Mat* M[2] = {&c.M1, &c.M2};
  std::printf(
      "%s: %d views (%d partial, %d numbered turned), fx %.3f / %.3f (truth 600 / 606), "
      "baseline %.4f mm (truth %.4f), stereo RMS %.4f px, %d dropped\n",
      b.Name().c_str(), n, partial, turned, M[0]->at<double>(0, 0), M[1]->at<double>(0, 0),
      cv::norm(c.T) * 1e3, cv::norm(rig.T) * 1e3, out->report.stereo_rms_px,
      static_cast<int>(out->report.dropped.size()));
  EXPECT_LT(out->report.stereo_rms_px, 0.1);
  EXPECT_LT(out->report.epipolar_mean_px, 0.05);
  EXPECT_TRUE(out->report.dropped.empty());
}

TEST(StereoCalibrator, RecoversARenderedRigWithAnOddByOddBoard) {
  auto b = ParseBoardSize("9x7");
  b->square_mm = 25;
  CalibratesARenderedRig(*b, 20, 1.0, 0);
}

// Every third view turned by 180 degrees: the 9x7 board looks the same, its corners are
// numbered from the other end in both views, and the calibration is as good.
TEST(StereoCalibrator, RecoversARenderedRigWithAnOddByOddBoardTurnedOver) {
  auto b = ParseBoardSize("9x7");
  b->square_mm = 25;
  CalibratesARenderedRig(*b, 20, 1.0, 3);
}

// A ChArUco board with up to half of it out of view.
TEST(StereoCalibrator, RecoversARenderedRigWithAChArUcoBoardPartlyOutOfView) {
  auto b = ParseBoardSize("charuco:12x9");
  b->square_mm = 25;
  b->marker_mm = 17.5;
  CalibratesARenderedRig(*b, 20, 0.5, 0);
}

TEST(StereoCalibrator, FlagsAndDropsAnOutlierView) {
  cv::Size size;
  auto views = OpenCvSampleViews(&size);
  ASSERT_EQ(views.size(), 13u);
  // A view whose right corners are off by 2-3 px (as if that camera's frame were late).
  for (size_t i = 0; i < views[4].right.size(); ++i) {
    views[4].right[i] += cv::Point2f(2.5f * std::sin(i * 0.7f), 2.0f);
  }
  views[4].label = "bad";
  CalibratorOptions keep;
  keep.reject_outliers = false;
  auto flagged = CalibrateStereo(views, Board96(), size, keep);
  ASSERT_TRUE(flagged) << flagged.error().message;
  int outliers = 0;
  for (const ViewError& v : flagged->report.views) {
    if (v.outlier) {
      ++outliers;
      EXPECT_EQ(v.label, "bad");
    }
  }
  EXPECT_EQ(outliers, 1);
  EXPECT_EQ(flagged->report.views_used, 13);
  bool warned = false;
  for (const auto& w : flagged->report.warnings) warned |= w.find("bad") != std::string::npos;
  EXPECT_TRUE(warned);

  // Dropping them is the default; the report says which and why.
  auto dropped = CalibrateStereo(views, Board96(), size, CalibratorOptions());
  ASSERT_TRUE(dropped) << dropped.error().message;
  EXPECT_EQ(dropped->report.views_used, 12);
  ASSERT_EQ(dropped->report.dropped.size(), 1u);
  EXPECT_EQ(dropped->report.dropped[0].rfind("bad (", 0), 0u) << dropped->report.dropped[0];
  EXPECT_NE(dropped->report.dropped[0].find("px limit"), std::string::npos)
      << dropped->report.dropped[0];
  EXPECT_LE(dropped->report.stereo_rms_px, 0.45);
  EXPECT_LT(dropped->report.stereo_rms_px, flagged->report.stereo_rms_px);
}

TEST(StereoCalibrator, RejectsTooFewViewsAndWrongCornerCounts) {
  cv::Size size;
  auto views = OpenCvSampleViews(&size);
  ASSERT_FALSE(views.empty());
  std::vector<CalibrationView> two(views.begin(), views.begin() + 2);
  auto r = CalibrateStereo(two, Board96(), size, CalibratorOptions());
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(r.error().message.find("need at least 3"), std::string::npos) << r.error().message;
  BoardSpec other = Board96();
  other.cols = 7;
  other.rows = 4;
  auto w = CalibrateStereo(views, other, size, CalibratorOptions());
  ASSERT_FALSE(w);
  EXPECT_NE(w.error().message.find("7x4"), std::string::npos);
  BoardSpec no_square = Board96();
  no_square.square_mm = 0;
  auto z = CalibrateStereo(views, no_square, size, CalibratorOptions());
  ASSERT_FALSE(z);
  EXPECT_NE(z.error().message.find("--square-mm"), std::string::npos);
}

TEST(StereoCalibrator, ReportPictureShowsCoverageAndRectifiedPair) {
  cv::Size size;
  auto views = OpenCvSampleViews(&size);
  auto out = CalibrateStereo(views, Board96(), size, CalibratorOptions());
  ASSERT_TRUE(out);
  cv::Mat l = cv::imread(std::string(STEREODIST_TEST_DATA_DIR) + "/opencv-stereo-calib/left01.jpg",
                         cv::IMREAD_GRAYSCALE);
  cv::Mat r = cv::imread(std::string(STEREODIST_TEST_DATA_DIR) + "/opencv-stereo-calib/right01.jpg",
                         cv::IMREAD_GRAYSCALE);
  cv::Mat pic = RenderCalibrationPicture(out->calibration, views, Board96(), l, r);
  EXPECT_EQ(pic.cols, 2 * size.width);
  EXPECT_EQ(pic.rows, 2 * size.height);
  EXPECT_EQ(pic.type(), CV_8UC3);
  // The guide lines are pure green rows across the bottom half.
  cv::Vec3b px = pic.at<cv::Vec3b>(size.height + 12, 5);
  EXPECT_EQ(px, cv::Vec3b(0, 220, 0));
}

TEST(Epipolar, StatsOfKnownOffsets) {
  EpipolarStats s = ComputeEpipolarStats({1.0, -1.0, 2.0, -2.0, 0.0});
  EXPECT_EQ(s.points, 5);
  EXPECT_DOUBLE_EQ(s.mean_px, 1.2);
  EXPECT_DOUBLE_EQ(s.median_px, 1.0);
  EXPECT_DOUBLE_EQ(s.max_px, 2.0);
  EXPECT_DOUBLE_EQ(s.mean_signed_px, 0.0);
  EXPECT_NEAR(s.p95_px, 2.0, 1e-12);
}

}  // namespace
}  // namespace stereodist
