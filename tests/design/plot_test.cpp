#include "stereodist/design/plot.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "stereodist/base/files.h"
#include "test_util.h"

namespace stereodist {
namespace {

namespace fs = std::filesystem;

DesignResult Example() {
  DesignInputs in;
  in.focal_px = 2000;
  in.baseline_m = 0.06;
  in.disparity_px = 30;
  in.max_disparity_px = 128;
  Result<DesignResult> r = ComputeDesign(in);
  EXPECT_TRUE(r);
  return *r;
}

TEST(PlotOptions, DefaultsAreValid) {
  std::string error;
  EXPECT_TRUE(PlotOptions{}.IsValid(&error)) << error;
  PlotOptions tiny;
  tiny.width_px = 10;
  EXPECT_FALSE(tiny.IsValid(&error));
}

TEST(Plot, LayoutCoversTheCurrentPointAndTheUsefulRange) {
  DesignResult r = Example();
  Result<PlotLayout> l = ComputePlotLayout(r);
  ASSERT_TRUE(l);
  EXPECT_DOUBLE_EQ(l->fb_px_m, 120.0);
  EXPECT_GE(l->x_max_m, 120.0 / kUsefulMinDisparityPx);  // to where one pixel is 10% of Z
  EXPECT_GE(l->y_max_px, 128.0);                         // the search range is visible
  EXPECT_NEAR(l->near_m * l->y_max_px, 120.0, 1e-9);     // the curve leaves through the top
  EXPECT_GE(l->err_max_m, DepthStepM(2000, 0.06, l->far_m));
  // A far current point widens the distance axis.
  DesignInputs in;
  in.focal_px = 2000;
  in.baseline_m = 0.06;
  in.distance_m = 30.0;
  Result<DesignResult> far = ComputeDesign(in);
  ASSERT_TRUE(far);
  EXPECT_GE(ComputePlotLayout(*far)->x_max_m, 30.0);
}

TEST(Plot, SvgHasLabelledAxesBandAndPoint) {
  Result<std::string> svg = RenderPlotSvg(Example());
  ASSERT_TRUE(svg) << svg.error().message;
  EXPECT_EQ(svg->rfind("<?xml", 0), 0u);
  EXPECT_NE(svg->find("</svg>"), std::string::npos);
  EXPECT_NE(svg->find("distance Z (m)"), std::string::npos);
  EXPECT_NE(svg->find("disparity d (px)"), std::string::npos);
  EXPECT_NE(svg->find("depth uncertainty (m)"), std::string::npos);
  EXPECT_NE(svg->find("<polygon"), std::string::npos);  // the bands
  EXPECT_NE(svg->find("<circle"), std::string::npos);   // the current point
  EXPECT_NE(svg->find("d = 30.00 px at Z = 4.000 m +- 0.033 m"), std::string::npos);
}

TEST(Plot, PngDecodesAndShowsThePoint) {
  Result<std::string> png = RenderPlotPng(Example());
  ASSERT_TRUE(png) << png.error().message;
  std::vector<uchar> bytes(png->begin(), png->end());
  cv::Mat img = cv::imdecode(bytes, cv::IMREAD_COLOR);
  ASSERT_FALSE(img.empty());
  EXPECT_EQ(img.cols, 900);
  EXPECT_EQ(img.rows, 720);
  // The current point is drawn in red (214, 39, 40): some pixels must be that colour.
  int red = 0, dark = 0;
  for (int y = 0; y < img.rows; ++y) {
    for (int x = 0; x < img.cols; ++x) {
      cv::Vec3b p = img.at<cv::Vec3b>(y, x);
      red += p[2] > 180 && p[1] < 80 && p[0] < 80;
      dark += p[0] < 60 && p[1] < 60 && p[2] < 60;
    }
  }
  EXPECT_GT(red, 50);
  EXPECT_GT(dark, 500);  // axes and labels
}

TEST(Plot, WriteRefusesToOverwriteAndChecksTheExtension) {
  fs::path dir = testing::TempDir("plot_test");
  DesignResult r = Example();
  ASSERT_TRUE(WritePlot(dir / "a.svg", r, false));
  ASSERT_TRUE(WritePlot(dir / "a.PNG", r, false));
  Status again = WritePlot(dir / "a.svg", r, false);
  ASSERT_FALSE(again);
  EXPECT_EQ(again.error().code, ErrorCode::kInvalidArgument);
  EXPECT_TRUE(WritePlot(dir / "a.svg", r, true));
  Status bad_ext = WritePlot(dir / "a.jpg", r, false);
  ASSERT_FALSE(bad_ext);
  EXPECT_NE(bad_ext.error().message.find("a.jpg"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir / "a.jpg"));
  fs::remove_all(dir);
}

TEST(Plot, NeedsABaseline) {
  DesignInputs in;
  in.focal_px = 900;
  Result<DesignResult> r = ComputeDesign(in);
  ASSERT_TRUE(r);
  Result<std::string> svg = RenderPlotSvg(*r);
  ASSERT_FALSE(svg);
  EXPECT_NE(svg.error().message.find("baseline"), std::string::npos);
}

}  // namespace
}  // namespace stereodist
