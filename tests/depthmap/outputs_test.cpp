#include "stereodist/depthmap/outputs.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <opencv2/imgcodecs.hpp>

#include "depthmap/planes_scene.h"
#include "stereodist/base/files.h"
#include "stereodist/io/pfm.h"
#include "test_util.h"

namespace stereodist {
namespace {

namespace fs = std::filesystem;
constexpr float kInf = std::numeric_limits<float>::infinity();

cv::Mat Ramp(int w, int h) {
  cv::Mat m(h, w, CV_32F);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) m.at<float>(y, x) = 0.5f + x + 100.0f * y;
  }
  return m;
}

TEST(Pfm, RoundTripKeepsValuesAndInfinity) {
  cv::Mat m = Ramp(7, 5);
  m.at<float>(2, 3) = kInf;
  Result<std::string> bytes = EncodePfm(m);
  ASSERT_TRUE(bytes);
  EXPECT_EQ(bytes->rfind("Pf\n7 5\n-1.0\n", 0), 0u);  // little-endian: negative scale
  EXPECT_EQ(bytes->size(), std::string("Pf\n7 5\n-1.0\n").size() + 7 * 5 * 4);
  Result<cv::Mat> back = DecodePfm(*bytes, "test");
  ASSERT_TRUE(back) << back.error().message;
  ASSERT_EQ(back->type(), CV_32FC1);
  EXPECT_EQ(back->size(), m.size());
  for (int y = 0; y < 5; ++y) {
    for (int x = 0; x < 7; ++x) {
      if (y == 2 && x == 3) {
        EXPECT_TRUE(std::isinf(back->at<float>(y, x)));
      } else {
        EXPECT_EQ(back->at<float>(y, x), m.at<float>(y, x));
      }
    }
  }
}

TEST(Pfm, RowsAreStoredBottomToTop) {
  cv::Mat m = Ramp(3, 2);
  Result<std::string> bytes = EncodePfm(m);
  ASSERT_TRUE(bytes);
  const size_t header = std::string("Pf\n3 2\n-1.0\n").size();
  float first;
  std::memcpy(&first, bytes->data() + header, 4);
  EXPECT_EQ(first, m.at<float>(1, 0));  // the bottom row comes first
}

TEST(Pfm, ReadsBigEndianAndColour) {
  // Hand-made big-endian 2x1 grey PFM: values 1.0 and -2.5.
  std::string be = "Pf\n2 1\n1.0\n";
  for (float v : {1.0f, -2.5f}) {
    uint32_t u;
    std::memcpy(&u, &v, 4);
    for (int shift = 24; shift >= 0; shift -= 8)
      be.push_back(static_cast<char>((u >> shift) & 0xff));
  }
  Result<cv::Mat> m = DecodePfm(be, "be");
  ASSERT_TRUE(m) << m.error().message;
  EXPECT_EQ(m->at<float>(0, 0), 1.0f);
  EXPECT_EQ(m->at<float>(0, 1), -2.5f);

  cv::Mat colour(2, 2, CV_32FC3, cv::Scalar(1, 2, 3));  // B G R
  Result<std::string> bytes = EncodePfm(colour);
  ASSERT_TRUE(bytes);
  EXPECT_EQ(bytes->rfind("PF\n", 0), 0u);
  float rgb[3];
  std::memcpy(rgb, bytes->data() + std::string("PF\n2 2\n-1.0\n").size(), sizeof rgb);
  EXPECT_EQ(rgb[0], 3.0f);  // red first in the file
  Result<cv::Mat> back = DecodePfm(*bytes, "colour");
  ASSERT_TRUE(back);
  EXPECT_EQ(back->at<cv::Vec3f>(1, 1), cv::Vec3f(1, 2, 3));
}

TEST(Pfm, CorruptFilesAreErrorsNamingTheFile) {
  for (const std::string& bad :
       {std::string("P6\n2 2\n255\n"), std::string("Pf\n2"), std::string("Pf\n2 2\n-1.0\nabc"),
        std::string("Pf\n-2 2\n-1.0\n"), std::string("Pf\n2 2\n0\n" + std::string(16, '\0'))}) {
    Result<cv::Mat> m = DecodePfm(bad, "x.pfm");
    ASSERT_FALSE(m) << bad;
    EXPECT_EQ(m.error().code, ErrorCode::kCorrupt);
    EXPECT_NE(m.error().message.find("x.pfm"), std::string::npos);
  }
  EXPECT_FALSE(ReadPfm("/nonexistent/x.pfm"));
}

TEST(DepthPng, MillimetresWithZeroForInvalid) {
  cv::Mat z = (cv::Mat_<float>(1, 5) << 1.2344f, 0.0006f, kInf, 70.0f, 2.0f);
  Result<std::string> png = EncodeDepthPng16(z);
  ASSERT_TRUE(png);
  std::vector<uchar> bytes(png->begin(), png->end());
  cv::Mat mm = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
  ASSERT_EQ(mm.type(), CV_16UC1);
  EXPECT_EQ(mm.at<uint16_t>(0, 0), 1234);
  EXPECT_EQ(mm.at<uint16_t>(0, 1), 1);
  EXPECT_EQ(mm.at<uint16_t>(0, 2), 0);  // invalid
  EXPECT_EQ(mm.at<uint16_t>(0, 3), 0);  // beyond 65.535 m
  EXPECT_EQ(mm.at<uint16_t>(0, 4), 2000);
}

TEST(ColorizeDepth, InvalidIsBlackNearIsRedAndTheScaleBarIsAdded) {
  cv::Mat z(100, 200, CV_32F, cv::Scalar(3.0f));
  z(cv::Rect(0, 0, 50, 100)).setTo(1.0f);
  z(cv::Rect(100, 0, 20, 100)).setTo(kInf);
  cv::Mat c = ColorizeDepth(z, 1.0, 3.0);
  ASSERT_EQ(c.type(), CV_8UC3);
  EXPECT_EQ(c.rows, 100);
  EXPECT_GT(c.cols, 200);  // the scale bar strip
  EXPECT_EQ(c.at<cv::Vec3b>(50, 110), cv::Vec3b(0, 0, 0));
  cv::Vec3b near = c.at<cv::Vec3b>(50, 10), far = c.at<cv::Vec3b>(50, 150);
  EXPECT_GT(near[2], near[0]);  // red over blue
  EXPECT_GT(far[0], far[2]);    // blue over red
  // The strip holds the colour ramp and dark label pixels.
  cv::Mat strip = c(cv::Rect(200, 0, c.cols - 200, 100));
  int dark = 0;
  for (auto it = strip.begin<cv::Vec3b>(); it != strip.end<cv::Vec3b>(); ++it) {
    dark += (*it)[0] < 60 && (*it)[1] < 60 && (*it)[2] < 60;
  }
  EXPECT_GT(dark, 20);
}

TEST(Ply, BinaryRoundTrip) {
  PointCloud c;
  c.xyz_m = {{0.1f, -0.2f, 1.5f}, {1, 2, 3}};
  c.rgb = {{255, 0, 10}, {1, 2, 3}};
  c.comments = {"stereodist geometry: focal_px 600", "two\nlines"};
  std::string bytes = EncodePly(c);
  EXPECT_NE(bytes.find("\ncomment stereodist geometry: focal_px 600\n"), std::string::npos);
  EXPECT_NE(bytes.find("\ncomment two lines\n"), std::string::npos) << "one header line each";
  EXPECT_EQ(bytes.rfind("ply\nformat binary_little_endian 1.0\n", 0), 0u);
  EXPECT_NE(bytes.find("element vertex 2\n"), std::string::npos);
  Result<PointCloud> back = DecodePly(bytes, "t.ply");
  ASSERT_TRUE(back) << back.error().message;
  ASSERT_EQ(back->xyz_m.size(), 2u);
  EXPECT_EQ(back->xyz_m[0], c.xyz_m[0]);
  EXPECT_EQ(back->xyz_m[1], c.xyz_m[1]);
  EXPECT_EQ(back->rgb[0], c.rgb[0]);
  EXPECT_EQ(back->rgb[1], c.rgb[1]);
  EXPECT_EQ(back->comments,
            (std::vector<std::string>{"stereodist geometry: focal_px 600", "two lines"}));
}

TEST(Ply, ReadsAsciiAndRejectsWhatItCannotRead) {
  std::string ascii =
      "ply\nformat ascii 1.0\nelement vertex 2\nproperty double x\nproperty double y\n"
      "property double z\nend_header\n1 2 3\n4 5 6\n";
  Result<PointCloud> c = DecodePly(ascii, "a.ply");
  ASSERT_TRUE(c) << c.error().message;
  ASSERT_EQ(c->xyz_m.size(), 2u);
  EXPECT_EQ(c->xyz_m[1], cv::Point3f(4, 5, 6));
  EXPECT_TRUE(c->rgb.empty());
  EXPECT_FALSE(
      DecodePly("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                "property float y\nproperty float z\nend_header\n1 2 3\n",
                "short.ply"));
  EXPECT_FALSE(DecodePly("hello", "not.ply"));
  Result<PointCloud> be = DecodePly(
      "ply\nformat binary_big_endian 1.0\nelement vertex 0\nproperty float x\nend_header\n",
      "be.ply");
  ASSERT_FALSE(be);
  EXPECT_NE(be.error().message.find("be.ply"), std::string::npos);
}

// A colour outside 0..255 (ascii 355, a signed char -5) is an error naming the vertex and the
// channel: converting it to a byte would be undefined (tools/fuzz.sh found the ascii case).
TEST(Ply, ColourOutsideAByteIsAnError) {
  const std::string header = "property float x\nproperty float y\nproperty float z\n";
  Result<PointCloud> ascii =
      DecodePly("ply\nformat ascii 1.0\nelement vertex 2\n" + header +
                    "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
                    "0.1 0.2 0.8 255 0 0\n0.1 0.2 0.8 355 0 0\n",
                "colour.ply");
  ASSERT_FALSE(ascii);
  EXPECT_EQ(ascii.error().code, ErrorCode::kCorrupt);
  EXPECT_EQ(ascii.error().message, "colour.ply: vertex 1: red 355 is outside 0..255");
  std::string binary = "ply\nformat binary_little_endian 1.0\nelement vertex 1\n" + header +
                       "property uchar red\nproperty char green\nproperty uchar blue\n"
                       "end_header\n";
  const float xyz[3] = {0.f, 0.f, 1.f};
  binary.append(reinterpret_cast<const char*>(xyz), sizeof xyz);
  binary += std::string{'\x10', '\xfb', '\x20'};  // green is -5
  Result<PointCloud> negative = DecodePly(binary, "signed.ply");
  ASSERT_FALSE(negative);
  EXPECT_EQ(negative.error().message, "signed.ply: vertex 0: green -5 is outside 0..255");
}

// A vertex count larger than the data (here one whose stride * count wraps
// to 0 on 64 bits) is an error naming the file, not a huge reserve() that throws.
TEST(Ply, VertexCountBeyondTheDataIsAnError) {
  const std::string header =
      "ply\nformat binary_little_endian 1.0\nelement vertex 4611686018427387904\n"
      "property float x\nproperty float y\nproperty float z\nend_header\n";
  Result<PointCloud> wrap = DecodePly(header + std::string(12, '\0'), "wrap.ply");
  ASSERT_FALSE(wrap);
  EXPECT_EQ(wrap.error().code, ErrorCode::kCorrupt);
  EXPECT_NE(wrap.error().message.find("wrap.ply"), std::string::npos) << wrap.error().message;
  EXPECT_NE(wrap.error().message.find("4611686018427387904"), std::string::npos);
  Result<PointCloud> ascii = DecodePly(
      "ply\nformat ascii 1.0\nelement vertex 1000000000000\nproperty float x\n"
      "property float y\nproperty float z\nend_header\n1 2 3\n",
      "big.ply");
  ASSERT_FALSE(ascii);
  EXPECT_NE(ascii.error().message.find("big.ply"), std::string::npos);
  // Exactly enough data still reads, with or without the last newline.
  Result<PointCloud> exact = DecodePly(
      "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
      "property float z\nend_header\n1 2 3\n4 5 6",
      "exact.ply");
  ASSERT_TRUE(exact) << exact.error().message;
  EXPECT_EQ(exact->xyz_m.size(), 2u);
}

TEST(Outputs, WritesEverythingAndRefusesToOverwrite) {
  // A tiny depth map by hand: 4x3, one invalid pixel.
  DepthMap m;
  m.focal_px = 100;
  m.baseline_m = 0.1;
  m.cx_px = 1.5;
  m.cy_px = 1.0;
  m.disparity_px = cv::Mat(3, 4, CV_32F, cv::Scalar(5.0f));
  m.disparity_px.at<float>(0, 0) = kInf;
  m.depth_m = DisparityToDepth(m.disparity_px, 100, 0.1, 0.0);
  m.left_rect = cv::Mat(3, 4, CV_8UC3, cv::Scalar(10, 20, 30));
  fs::path dir = testing::TempDir("depthmap_outputs") / "sub";
  DepthMapOutputPaths paths = OutputPathsFor((dir / "scene").string());
  EXPECT_EQ(paths.disparity_pfm.filename(), "scene_disparity.pfm");
  EXPECT_EQ(paths.ply.filename(), "scene.ply");
  ASSERT_TRUE(WriteDepthMapOutputs(m, paths, true, false));
  Result<cv::Mat> pfm = ReadPfm(paths.disparity_pfm);
  ASSERT_TRUE(pfm);
  EXPECT_TRUE(std::isinf(pfm->at<float>(0, 0)));
  EXPECT_EQ(pfm->at<float>(2, 3), 5.0f);
  Result<PointCloud> ply = ReadPly(paths.ply);
  ASSERT_TRUE(ply);
  ASSERT_EQ(ply->xyz_m.size(), 11u);
  EXPECT_NEAR(ply->xyz_m[0].z, 2.0, 1e-6);                    // f B / d
  EXPECT_NEAR(ply->xyz_m[0].x, (1 - 1.5) * 2.0 / 100, 1e-6);  // pixel (1, 0)
  EXPECT_EQ(ply->rgb[0], cv::Vec3b(30, 20, 10));
  cv::Mat depth = cv::imread(paths.depth_png.string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(depth.type(), CV_16UC1);
  EXPECT_EQ(depth.at<uint16_t>(1, 1), 2000);
  EXPECT_FALSE(cv::imread(paths.color_png.string()).empty());

  Status again = WriteDepthMapOutputs(m, paths, true, false);
  ASSERT_FALSE(again);
  EXPECT_EQ(again.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(again.error().message.find("--force"), std::string::npos);
  EXPECT_TRUE(WriteDepthMapOutputs(m, paths, true, true));
  fs::remove_all(dir.parent_path());
}

}  // namespace
}  // namespace stereodist
