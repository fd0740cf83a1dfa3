#include "stereodist/stereo/rectifier.h"

#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "stereo_test_util.h"
#include "stereodist/io/jpeg_decoder.h"

namespace stereodist {
namespace {

// A raw image with one bright Gaussian blob at `p` (raw pixels).
cv::Mat Blob(cv::Size size, cv::Point2d p) {
  cv::Mat img(size, CV_8U);
  for (int y = 0; y < size.height; ++y) {
    for (int x = 0; x < size.width; ++x) {
      const double r2 = (x - p.x) * (x - p.x) + (y - p.y) * (y - p.y);
      img.at<uint8_t>(y, x) =
          cv::saturate_cast<uint8_t>(20 + 220 * std::exp(-r2 / (2 * 2.0 * 2.0)));
    }
  }
  return img;
}

cv::Point2d Centroid(const cv::Mat& img) {
  cv::Mat f;
  img.convertTo(f, CV_64F);
  f -= 20.0;
  cv::threshold(f, f, 0, 0, cv::THRESH_TOZERO);
  const cv::Moments m = cv::moments(f);
  return {m.m10 / m.m00, m.m01 / m.m00};
}

TEST(Rectifier, ProjectsAPointToTheSameRowWithTheRightDisparity) {
  const StereoCalibration calib = testing::MakeCalibration(true);
  auto rect = Rectifier::Create(calib);
  ASSERT_TRUE(rect.has_value()) << rect.error().message;
  const StereoGeometry& g = rect->geometry();
  for (const cv::Point3d& x : {cv::Point3d(0.05, -0.03, 0.9), cv::Point3d(-0.2, 0.1, 1.6)}) {
    std::vector<cv::Point2d> pl, pr;
    cv::projectPoints(std::vector<cv::Point3d>{x}, cv::Mat::zeros(3, 1, CV_64F),
                      cv::Mat::zeros(3, 1, CV_64F), calib.M1, calib.D1, pl);
    cv::Mat rvec;
    cv::Rodrigues(calib.R, rvec);
    cv::projectPoints(std::vector<cv::Point3d>{x}, rvec, calib.T, calib.M2, calib.D2, pr);
    cv::Mat rl, rr;
    rect->Rectify(Side::kLeft, Blob(calib.image_size, pl[0]), &rl);
    rect->Rectify(Side::kRight, Blob(calib.image_size, pr[0]), &rr);
    const cv::Point2d cl = Centroid(rl), cr = Centroid(rr);
    // The point in the rectified left frame: R1 * X.
    cv::Mat xr = calib.R1 * (cv::Mat_<double>(3, 1) << x.x, x.y, x.z);
    const double z = xr.at<double>(2);
    EXPECT_NEAR(cl.x, g.focal_px * xr.at<double>(0) / z + g.cx_left_px, 0.05);
    EXPECT_NEAR(cl.y, g.focal_y_px * xr.at<double>(1) / z + g.cy_px, 0.05);
    EXPECT_NEAR(cl.y, cr.y, 0.05) << "rows must correspond after rectification";
    EXPECT_NEAR(g.DepthFromDisparity(cl.x - cr.x), z, z * 0.002);
  }
}

TEST(Rectifier, RoiMatchesTheWholeFrame) {
  const StereoCalibration calib = testing::MakeCalibration(true);
  auto rect = Rectifier::Create(calib);
  ASSERT_TRUE(rect.has_value());
  cv::Mat raw;
  testing::MakeTexture(calib.image_size, 3).convertTo(raw, CV_8U);
  cv::Mat full, roi, edge;
  rect->Rectify(Side::kRight, raw, &full);
  const cv::Rect r(100, 50, 120, 90);
  rect->RectifyRoi(Side::kRight, raw, r, &roi);
  EXPECT_EQ(cv::norm(full(r), roi, cv::NORM_INF), 0.0);
  // A region past the image edge replicates the border.
  rect->RectifyRoi(Side::kRight, raw, cv::Rect(-10, -5, 40, 30), &edge);
  ASSERT_EQ(edge.size(), cv::Size(40, 30));
  EXPECT_EQ(cv::norm(edge(cv::Rect(10, 5, 30, 25)), full(cv::Rect(0, 0, 30, 25)), cv::NORM_INF),
            0.0);
  EXPECT_EQ(edge.at<uint8_t>(0, 0), full.at<uint8_t>(0, 0));
  // RectifiedPair hands out the same regions from raw frames or a rectified left frame.
  RectifiedPair a(&*rect, raw, raw), b(&*rect, raw, raw, &full);
  cv::Mat ra, rb;
  a.Region(Side::kRight, r, &ra);
  b.Region(Side::kRight, r, &rb);
  EXPECT_EQ(cv::norm(ra, roi, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(rb, roi, cv::NORM_INF), 0.0);
}

// The pipeline rectifies the left view region by region: every region, of any size or place, in
// either view, with either border mode and either rectified view (kFullLeft has pixels whose
// source is outside the raw frame), is the whole-frame rectification bit for bit, also when
// written in place into a larger image.
TEST(Rectifier, RoiIsTheWholeFrameBitForBitAnywhere) {
  const StereoCalibration calib = testing::MakeCalibration(true);
  cv::Mat raw;
  testing::MakeTexture(calib.image_size, 5, 0.6).convertTo(raw, CV_8U);
  cv::RNG rng(17);
  const cv::Size size = calib.image_size;
  int compared = 0;
  for (RectifiedView v : {RectifiedView::kAsCalibrated, RectifiedView::kFullLeft}) {
    for (int border : {cv::BORDER_REPLICATE, cv::BORDER_CONSTANT}) {
      RectifierOptions o;
      o.view = v;
      o.border_mode = border;
      auto rect = Rectifier::Create(calib, o);
      ASSERT_TRUE(rect.has_value()) << rect.error().message;
      for (Side side : {Side::kLeft, Side::kRight}) {
        cv::Mat full;
        rect->Rectify(side, raw, &full);
        std::vector<cv::Rect> rois = {cv::Rect(0, 0, size.width, size.height), cv::Rect(0, 0, 1, 1),
                                      cv::Rect(size.width - 1, size.height - 1, 1, 1),
                                      cv::Rect(0, 200, size.width, 7),
                                      cv::Rect(313, 0, 3, size.height)};
        for (int i = 0; i < 40; ++i) {
          const int x = rng.uniform(0, size.width - 1), y = rng.uniform(0, size.height - 1);
          // Height drawn first (x86-64's order of these arguments; a call's is the compiler's).
          const int h = rng.uniform(1, size.height - y + 1);
          rois.emplace_back(x, y, rng.uniform(1, size.width - x + 1), h);
        }
        for (const cv::Rect& r : rois) {
          SCOPED_TRACE(::testing::Message() << "side " << static_cast<int>(side) << " roi " << r);
          cv::Mat out;
          rect->RectifyRoi(side, raw, r, &out);
          ASSERT_EQ(cv::norm(out, full(r), cv::NORM_INF), 0.0);
          cv::Mat canvas(size, CV_8U, cv::Scalar(7));
          cv::Mat dst = canvas(r);
          rect->RectifyRoi(side, raw, r, &dst);
          ASSERT_EQ(dst.data, canvas(r).data) << "written in place";
          ASSERT_EQ(cv::norm(canvas(r), full(r), cv::NORM_INF), 0.0);
          ++compared;
        }
      }
    }
  }
  EXPECT_EQ(compared, 2 * 2 * 2 * 45);
}

// Regions ensured in any order, overlapping, partly outside the image: the buffer holds the
// whole-frame rectification in every rectified rectangle, the rectangles are disjoint (each
// pixel rectified once), and Region() is RectifiedPair's region of the whole frame.
TEST(PartialRectification, EnsuredRegionsAreTheWholeFrameAndRectifiedOnce) {
  const StereoCalibration calib = testing::MakeCalibration(true);
  auto rect = Rectifier::Create(calib);
  ASSERT_TRUE(rect.has_value());
  const cv::Size size = calib.image_size;
  cv::RNG rng(3);
  PartialRectification part;
  part.set_scramble(true);
  for (int frame = 0; frame < 3; ++frame) {
    cv::Mat raw, full;
    testing::MakeTexture(size, 20 + frame, 0.8).convertTo(raw, CV_8U);
    rect->Rectify(Side::kLeft, raw, &full);
    const RectifiedPair whole(full, full);
    part.Reset(&*rect, Side::kLeft, &raw);
    EXPECT_TRUE(part.rects().empty());
    cv::Mat covered = cv::Mat::zeros(size, CV_8U);
    for (int i = 0; i < 30; ++i) {
      // Drawn last to first (x86-64's order of these arguments; a call's is the compiler's).
      const int h = rng.uniform(1, 160), w = rng.uniform(1, 200);
      const int y = rng.uniform(-50, size.height);
      const cv::Rect r(rng.uniform(-50, size.width), y, w, h);
      cv::Mat a, b;
      part.Region(r, &a);
      whole.Region(Side::kLeft, r, &b);
      ASSERT_EQ(a.size(), r.size());
      ASSERT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0) << "frame " << frame << " roi " << r;
      covered(r & cv::Rect(0, 0, size.width, size.height)).setTo(255);
    }
    int64_t area = 0;
    cv::Mat count = cv::Mat::zeros(size, CV_8U);
    for (const cv::Rect& r : part.rects()) {
      ASSERT_EQ(r & cv::Rect(0, 0, size.width, size.height), r);
      ASSERT_EQ(cv::norm(part.image()(r), full(r), cv::NORM_INF), 0.0);
      count(r) += 1;
      area += r.area();
    }
    double most = 0;
    cv::minMaxLoc(count, nullptr, &most);
    EXPECT_EQ(most, 1.0) << "rectangles overlap";
    EXPECT_EQ(area, part.pixels_rectified());
    EXPECT_EQ(area, cv::countNonZero(covered)) << "exactly what was asked for";
    EXPECT_LT(area, size.area());
    EXPECT_GT(cv::norm(part.image(), full, cv::NORM_INF), 0.0) << "the rest is scrambled";
    part.EnsureAll();
    EXPECT_TRUE(part.whole());
    EXPECT_EQ(cv::norm(part.image(), full, cv::NORM_INF), 0.0);
  }
}

// The 1/4 scale view of the motion search is close to the INTER_AREA of the whole rectified
// frame: it averages before resampling instead of after, which differs where the image has
// detail finer than the blocks (this texture: grey levels with a standard deviation of 38,
// blurred by 4 px; with 1.2 px the mean difference is 4.4).
TEST(Rectifier, QuarterIsCloseToTheAreaAverageOfTheRectifiedFrame) {
  const StereoCalibration calib = testing::MakeCalibration(true);
  auto rect = Rectifier::Create(calib);
  ASSERT_TRUE(rect.has_value());
  cv::Mat raw;
  testing::MakeTexture(calib.image_size, 9, 4.0).convertTo(raw, CV_8U);
  for (Side side : {Side::kLeft, Side::kRight}) {
    cv::Mat full, area, quarter, scratch;
    rect->Rectify(side, raw, &full);
    cv::resize(full, area, cv::Size(160, 120), 0, 0, cv::INTER_AREA);
    rect->RectifyQuarter(side, raw, &quarter, &scratch);
    ASSERT_EQ(quarter.size(), cv::Size(160, 120));
    cv::Mat diff;
    cv::absdiff(area, quarter, diff);
    // Away from the image border (where replicated pixels enter either average differently).
    const cv::Mat inner = diff(cv::Rect(4, 4, 152, 112));
    EXPECT_LT(cv::mean(inner)[0], 1.0) << "side " << static_cast<int>(side);
    double worst = 0;
    cv::minMaxLoc(inner, nullptr, &worst);
    EXPECT_LE(worst, 6.0) << "side " << static_cast<int>(side);
  }
}

TEST(Rectifier, RejectsAVerticalRig) {
  StereoCalibration calib = testing::MakeCalibration(false);
  calib.T = (cv::Mat_<double>(3, 1) << 0.0005, -0.06, 0.0);
  cv::stereoRectify(calib.M1, calib.D1, calib.M2, calib.D2, calib.image_size, calib.R, calib.T,
                    calib.R1, calib.R2, calib.P1, calib.P2, calib.Q, cv::CALIB_ZERO_DISPARITY, 0.0);
  auto rect = Rectifier::Create(calib);
  ASSERT_FALSE(rect.has_value());
  EXPECT_EQ(rect.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(rect.error().message.find("vertical"), std::string::npos) << rect.error().message;
}

TEST(Rectifier, RejectsSwappedCameras) {
  const StereoCalibration calib = testing::MakeCalibration(false, -0.06);
  auto rect = Rectifier::Create(calib);
  ASSERT_FALSE(rect.has_value());
  EXPECT_NE(rect.error().message.find("right camera"), std::string::npos) << rect.error().message;
}

TEST(Rectifier, RejectsARectificationThatLooksOutsideTheImage) {
  StereoCalibration calib = testing::MakeCalibration(false);
  // A rectifying rotation of 60 degrees about y points the virtual camera away from the image.
  cv::Mat rvec = (cv::Mat_<double>(3, 1) << 0, 1.05, 0);
  cv::Rodrigues(rvec, calib.R1);
  calib.R2 = calib.R1.clone();
  auto rect = Rectifier::Create(calib);
  ASSERT_FALSE(rect.has_value());
  EXPECT_NE(rect.error().message.find("% of the camera image"), std::string::npos)
      << rect.error().message;
}

TEST(Rectifier, RejectsDifferentRectifiedFocalLengths) {
  StereoCalibration calib = testing::MakeCalibration(false);
  calib.P2.at<double>(0, 0) *= 1.01;
  auto rect = Rectifier::Create(calib);
  ASSERT_FALSE(rect.has_value());
  EXPECT_NE(rect.error().message.find("focal"), std::string::npos) << rect.error().message;
}

// The rectified left position of raw left pixel `p`.
cv::Point2d RectifiedLeft(const StereoCalibration& c, cv::Point2d p) {
  std::vector<cv::Point2d> in{p}, out;
  cv::undistortPoints(in, out, c.M1, c.D1, c.R1, c.P1);
  return out[0];
}

TEST(Rectifier, FullLeftViewKeepsEveryLeftPixel) {
  const StereoCalibration calib = testing::MakeCalibration(true);
  RectifierOptions o;
  o.view = RectifiedView::kFullLeft;
  auto full = Rectifier::Create(calib, o);
  ASSERT_TRUE(full.has_value()) << full.error().message;
  auto cropped = Rectifier::Create(calib);
  ASSERT_TRUE(cropped.has_value());
  const cv::Size sz = calib.image_size;
  std::vector<cv::Point2d> border;
  for (int x = 0; x < sz.width; x += 4) {
    border.emplace_back(x, 0);
    border.emplace_back(x, sz.height - 1);
  }
  for (int y = 0; y < sz.height; y += 4) {
    border.emplace_back(0, y);
    border.emplace_back(sz.width - 1, y);
  }
  auto outside = [&sz](cv::Point2d p) {
    return p.x < -0.5 || p.y < -0.5 || p.x > sz.width - 0.5 || p.y > sz.height - 0.5;
  };
  int lost_full = 0, lost_cropped = 0;
  const size_t n = border.size();
  for (const cv::Point2d& p : border) {
    lost_full += outside(RectifiedLeft(full->calibration(), p));
    lost_cropped += outside(RectifiedLeft(cropped->calibration(), p));
  }
  EXPECT_EQ(lost_full, 0) << "of " << n << " border pixels";
  EXPECT_GT(lost_cropped, 0) << "the alpha-0 rectification crops (what kFullLeft avoids)";
  // The left view fills the image in one direction at least: no needless shrinking.
  const double fraction = full->ValidFraction(Side::kLeft);
  EXPECT_GT(fraction, 0.80);
  EXPECT_LT(fraction, 1.0);
  EXPECT_EQ(cv::countNonZero(full->ValidMask(Side::kLeft)),
            static_cast<int>(std::lround(fraction * sz.area())));
}

TEST(Rectifier, FullLeftViewMeasuresTheRightDisparity) {
  const StereoCalibration calib = testing::MakeCalibration(true);
  RectifierOptions o;
  o.view = RectifiedView::kFullLeft;
  auto rect = Rectifier::Create(calib, o);
  ASSERT_TRUE(rect.has_value()) << rect.error().message;
  const StereoGeometry& g = rect->geometry();
  const StereoCalibration& rc = rect->calibration();
  EXPECT_EQ(g.focal_px, rc.P1.at<double>(0, 0));
  for (const cv::Point3d& x : {cv::Point3d(0.05, -0.03, 0.9), cv::Point3d(-0.2, 0.1, 1.6)}) {
    std::vector<cv::Point2d> pl, pr;
    cv::projectPoints(std::vector<cv::Point3d>{x}, cv::Mat::zeros(3, 1, CV_64F),
                      cv::Mat::zeros(3, 1, CV_64F), calib.M1, calib.D1, pl);
    cv::Mat rvec;
    cv::Rodrigues(calib.R, rvec);
    cv::projectPoints(std::vector<cv::Point3d>{x}, rvec, calib.T, calib.M2, calib.D2, pr);
    cv::Mat rl, rr;
    rect->RectifyPair(Blob(calib.image_size, pl[0]), Blob(calib.image_size, pr[0]), &rl, &rr);
    const cv::Point2d cl = Centroid(rl), cr = Centroid(rr);
    cv::Mat xr = calib.R1 * (cv::Mat_<double>(3, 1) << x.x, x.y, x.z);
    const double z = xr.at<double>(2);
    EXPECT_NEAR(cl.y, cr.y, 0.05) << "rows must correspond after rectification";
    EXPECT_NEAR(g.DepthFromDisparity(cl.x - cr.x), z, z * 0.002);
    // Q maps the rectified pixel and disparity to the point, as cv::reprojectImageTo3D does.
    cv::Mat h = rc.Q * (cv::Mat_<double>(4, 1) << cl.x, cl.y, cl.x - cr.x, 1.0);
    EXPECT_NEAR(h.at<double>(2) / h.at<double>(3), z, z * 0.002);
  }
}

TEST(Rectifier, FullLeftViewOfARectifiedPairIsTheIdentity) {
  // What a Middlebury scene gives: rectified images, principal points that differ in x
  // (doffs), no distortion, R identity. stereoRectify would move cx of one camera (zero
  // disparity) and zoom; the full left view keeps both images as they are.
  StereoCalibration c;
  c.image_size = cv::Size(240, 160);
  c.M1 = (cv::Mat_<double>(3, 3) << 300, 0, 110.5, 0, 300, 80.25, 0, 0, 1);
  c.M2 = (cv::Mat_<double>(3, 3) << 300, 0, 131.0, 0, 300, 80.25, 0, 0, 1);
  c.D1 = cv::Mat::zeros(1, 5, CV_64F);
  c.D2 = cv::Mat::zeros(1, 5, CV_64F);
  c.R = cv::Mat::eye(3, 3, CV_64F);
  c.T = (cv::Mat_<double>(3, 1) << -0.2, 0, 0);
  ASSERT_TRUE(ComputeRectification(&c));
  RectifierOptions o;
  o.view = RectifiedView::kFullLeft;
  auto rect = Rectifier::Create(c, o);
  ASSERT_TRUE(rect.has_value()) << rect.error().message;
  cv::Mat raw_l, raw_r, l, r;
  testing::MakeTexture(c.image_size, 5).convertTo(raw_l, CV_8U);
  testing::MakeTexture(c.image_size, 6).convertTo(raw_r, CV_8U);
  rect->RectifyPair(raw_l, raw_r, &l, &r);
  EXPECT_EQ(cv::norm(l, raw_l, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(r, raw_r, cv::NORM_INF), 0.0);
  EXPECT_NEAR(rect->geometry().cx_left_px - rect->geometry().cx_right_px, 110.5 - 131.0, 1e-9);
  EXPECT_NEAR(rect->geometry().focal_px, 300.0, 1e-9);
  EXPECT_NEAR(rect->geometry().baseline_m, 0.2, 1e-12);
  EXPECT_EQ(rect->ValidFraction(Side::kLeft), 1.0);
}

TEST(Rectifier, DiagnosticsRectifyAnyCalibration) {
  const StereoCalibration calib = testing::MakeCalibration(false, -0.06);
  RectifierOptions o;
  o.check_geometry = false;
  o.border_mode = cv::BORDER_CONSTANT;
  auto rect = Rectifier::Create(calib, o);
  ASSERT_TRUE(rect.has_value()) << rect.error().message;
  o.border_mode = cv::BORDER_WRAP;
  std::string error;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_FALSE(Rectifier::Create(calib, o).has_value());
}

// Boxes go through the rectification both ways (a face found on the raw frame is measured in
// rectified px), and SourceRect names every raw pixel a rectified region reads: remapping the
// region from a raw frame that holds only those pixels gives the same result.
TEST(Rectifier, BoxesMapBothWaysAndSourceRectCoversTheRegion) {
  const StereoCalibration calib = testing::MakeCalibration(true);
  auto rect = Rectifier::Create(calib);
  ASSERT_TRUE(rect.has_value());
  for (Side side : {Side::kLeft, Side::kRight}) {
    for (const cv::Point2d p :
         {cv::Point2d(320, 240), cv::Point2d(40, 30), cv::Point2d(600, 450)}) {
      const cv::Point2d raw = rect->RawFromRectified(side, p);
      const cv::Point2d back = rect->RectifiedFromRaw(side, raw);
      EXPECT_NEAR(back.x, p.x, 0.05) << p;
      EXPECT_NEAR(back.y, p.y, 0.05) << p;
    }
    const cv::Rect2d box(200, 150, 96, 110);
    const cv::Rect2d raw_box = rect->RawFromRectifiedBox(side, box);
    const cv::Rect2d again = rect->RectifiedFromRawBox(side, raw_box);
    EXPECT_NEAR(again.x, box.x, 0.1);
    EXPECT_NEAR(again.y, box.y, 0.1);
    EXPECT_NEAR(again.width, box.width, 0.1);
    EXPECT_NEAR(again.height, box.height, 0.1);

    cv::Mat raw;
    testing::MakeTexture(calib.image_size, 5).convertTo(raw, CV_8U);
    const cv::Rect roi(180, 140, 140, 120);
    const cv::Rect src = rect->SourceRect(side, roi, 0);
    ASSERT_GT(src.area(), 0);
    EXPECT_LT(src.area(), static_cast<int>(raw.total() / 4)) << "reads only its neighbourhood";
    cv::Mat only = cv::Mat::zeros(raw.size(), raw.type());
    raw(src).copyTo(only(src));
    cv::Mat a, b;
    rect->RectifyRoi(side, raw, roi, &a);
    rect->RectifyRoi(side, only, roi, &b);
    EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0);
    // One row fewer at the top changes the result: the rectangle is tight.
    cv::Mat less = only.clone();
    less.row(src.y).setTo(0);
    cv::Mat c;
    rect->RectifyRoi(side, less, roi, &c);
    EXPECT_GT(cv::norm(a, c, cv::NORM_INF), 0.0);
    EXPECT_TRUE(rect->SourceRect(side, cv::Rect(-100, -100, 50, 50), 2).empty());
  }
}

// Decoding only what a face region's rectification reads: the rows and columns
// SourceRect names, decoded from the MJPEG bytes (4:2:0, as webcams send) into their place in
// a frame that holds nothing else, rectify to exactly the pixels the full decode gives.
TEST(Rectifier, RegionsFromAPartialJpegDecodeAreBitIdentical) {
  const StereoCalibration calib = testing::MakeCalibration(true);
  auto rect = Rectifier::Create(calib);
  ASSERT_TRUE(rect.has_value());
  cv::Mat planes[3];
  for (int i = 0; i < 3; ++i) {
    testing::MakeTexture(calib.image_size, 11 + i).convertTo(planes[i], CV_8U);
  }
  cv::Mat bgr;
  cv::merge(planes, 3, bgr);
  std::vector<uint8_t> jpeg;
  ASSERT_TRUE(cv::imencode(".jpg", bgr, jpeg, {cv::IMWRITE_JPEG_QUALITY, 80}));
  JpegDecoder dec;
  cv::Mat full;
  ASSERT_TRUE(dec.DecodeGray(jpeg, &full));
  for (Side side : {Side::kLeft, Side::kRight}) {
    for (const cv::Rect roi : {cv::Rect(180, 140, 140, 120), cv::Rect(0, 0, 100, 90),
                               cv::Rect(500, 380, 140, 100), cv::Rect(37, 201, 301, 77)}) {
      SCOPED_TRACE(::testing::Message() << "side " << static_cast<int>(side) << " roi " << roi);
      const cv::Rect src = rect->SourceRect(side, roi, 1);
      ASSERT_GT(src.area(), 0);
      cv::Mat canvas(full.size(), CV_8UC1, cv::Scalar(0));
      cv::Mat view = canvas(src);
      const Status s =
          dec.DecodeGrayRows(jpeg, src.y, src.y + src.height, &view, src.x, src.x + src.width);
      ASSERT_TRUE(s) << s.error().message;
      EXPECT_EQ(cv::norm(canvas(src), full(src), cv::NORM_INF), 0.0);
      cv::Mat a, b;
      rect->RectifyRoi(side, full, roi, &a);
      rect->RectifyRoi(side, canvas, roi, &b);
      EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0);
    }
  }
}

}  // namespace
}  // namespace stereodist
