#include "stereodist/io/image_codec.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "stereodist/base/files.h"

namespace stereodist {
namespace {

namespace fs = std::filesystem;

const fs::path kData = STEREODIST_TEST_DATA_DIR;

bool Same(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::norm(a, b, cv::NORM_INF) == 0;
}

// Real photographs and Middlebury's PNGs read as OpenCV's imread reads them (the program used
// imread before, and what it measures must not change): grey, colour and as stored, pixel for
// pixel.
TEST(ImageCodec, ReadsRealFilesAsOpenCvDoes) {
  const fs::path files[] = {kData / "faces/grace_hopper.jpg",
                            kData / "faces/obama_2012_official_400x500.jpg",
                            kData / "faces/astronaut_eileen_collins.png",
                            kData / "middlebury/Pipes/im0.png",
                            kData / "middlebury/Pipes/mask0nocc.png",
                            kData / "opencv-stereo-calib/left01.jpg"};
  const std::pair<ImageRead, int> modes[] = {{ImageRead::kGray, cv::IMREAD_GRAYSCALE},
                                             {ImageRead::kColor, cv::IMREAD_COLOR},
                                             {ImageRead::kUnchanged, cv::IMREAD_UNCHANGED}};
  int compared = 0;
  for (const fs::path& f : files) {
    if (!fs::exists(f)) continue;
    for (const auto& [mode, flag] : modes) {
      const cv::Mat want = cv::imread(f.string(), flag | cv::IMREAD_IGNORE_ORIENTATION);
      ASSERT_FALSE(want.empty()) << f;
      auto got = ReadImage(f, mode);
      ASSERT_TRUE(got.has_value()) << f << ": " << got.error().message;
      EXPECT_TRUE(Same(*got, want)) << f << " mode " << flag;
      ++compared;
    }
  }
  EXPECT_GE(compared, 15) << "the test data must be there";
}

// PNG written by EncodePng decodes (by OpenCV) to the same pixels, for every type written:
// grey, BGR, BGRA, 8 and 16 bit (the 16-bit depth PNG), at the fast and the default level.
TEST(ImageCodec, PngRoundTripsEveryTypeItWrites) {
  cv::RNG rng(3);
  for (const int type : {CV_8UC1, CV_8UC3, CV_8UC4, CV_16UC1, CV_16UC3}) {
    cv::Mat img(37, 53, type);
    rng.fill(img, cv::RNG::UNIFORM, 0, CV_MAT_DEPTH(type) == CV_8U ? 256 : 65536);
    for (const int level : {1, 3, 9}) {
      std::vector<uint8_t> png;
      ASSERT_TRUE(EncodePng(img, &png, level)) << "type " << type;
      EXPECT_TRUE(Same(cv::imdecode(png, cv::IMREAD_UNCHANGED), img)) << "type " << type;
      auto ours = DecodeImage(png, ImageRead::kUnchanged);
      ASSERT_TRUE(ours.has_value());
      EXPECT_TRUE(Same(*ours, img)) << "type " << type;
    }
  }
  std::vector<uint8_t> png;
  EXPECT_FALSE(EncodePng(cv::Mat(4, 4, CV_32FC1, cv::Scalar(1)), &png));
  EXPECT_FALSE(EncodePng(cv::Mat(4, 4, CV_8UC2, cv::Scalar(1)), &png));
  EXPECT_FALSE(EncodePng(cv::Mat(), &png));
}

// JPEG written by EncodeJpeg is what OpenCV's imencode writes at the same quality: the same
// pixels once decoded (same library, same settings), grey and colour.
TEST(ImageCodec, JpegIsWhatOpenCvWrites) {
  const cv::Mat photo = cv::imread((kData / "faces/grace_hopper.jpg").string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(photo.empty());
  cv::Mat gray;
  cv::cvtColor(photo, gray, cv::COLOR_BGR2GRAY);
  for (const cv::Mat& img : {photo, gray}) {
    for (const int q : {50, 85, 95}) {
      std::vector<uint8_t> ours, theirs;
      ASSERT_TRUE(EncodeJpeg(img, q, &ours));
      ASSERT_TRUE(cv::imencode(".jpg", img, theirs, {cv::IMWRITE_JPEG_QUALITY, q}));
      EXPECT_TRUE(Same(cv::imdecode(ours, cv::IMREAD_UNCHANGED),
                       cv::imdecode(theirs, cv::IMREAD_UNCHANGED)))
          << "channels " << img.channels() << " quality " << q;
    }
  }
  std::vector<uint8_t> out;
  EXPECT_FALSE(EncodeJpeg(photo, 0, &out));
  EXPECT_FALSE(EncodeJpeg(cv::Mat(4, 4, CV_16UC1, cv::Scalar(1)), 90, &out));
}

// Broken input is an error with a reason, never a crash or a partly decoded image.
TEST(ImageCodec, BrokenInputIsAnError) {
  std::vector<uint8_t> png;
  ASSERT_TRUE(EncodePng(cv::Mat(64, 64, CV_8UC3, cv::Scalar(10, 20, 30)), &png));
  for (const size_t keep : {size_t{8}, size_t{30}, png.size() / 2, png.size() - 13}) {
    const std::vector<uint8_t> cut(png.begin(), png.begin() + static_cast<std::ptrdiff_t>(keep));
    auto r = DecodeImage(cut, ImageRead::kColor);
    ASSERT_FALSE(r.has_value()) << "cut at " << keep;
    EXPECT_EQ(r.error().code, ErrorCode::kCorrupt);
    EXPECT_NE(r.error().message.find("PNG"), std::string::npos) << r.error().message;
  }
  std::vector<uint8_t> jpeg;
  ASSERT_TRUE(EncodeJpeg(cv::Mat(64, 64, CV_8UC1, cv::Scalar(77)), 90, &jpeg));
  jpeg.resize(jpeg.size() / 2);
  EXPECT_FALSE(DecodeImage(jpeg, ImageRead::kGray).has_value());
  const std::vector<uint8_t> text = {'h', 'e', 'l', 'l', 'o'};
  auto r = DecodeImage(text, ImageRead::kGray);
  ASSERT_FALSE(r.has_value());
  EXPECT_EQ(r.error().code, ErrorCode::kCorrupt);
  EXPECT_FALSE(DecodeImage({}, ImageRead::kGray).has_value());

  const fs::path dir = fs::temp_directory_path() / "stereodist_image_codec_test";
  fs::create_directories(dir);
  ASSERT_TRUE(WriteFileAtomic(dir / "not_an_image.png", "definitely not a PNG", true));
  auto f = ReadImage(dir / "not_an_image.png", ImageRead::kGray);
  ASSERT_FALSE(f.has_value());
  EXPECT_NE(f.error().message.find("not_an_image.png"), std::string::npos) << f.error().message;
  auto missing = ReadImage(dir / "missing.png", ImageRead::kGray);
  ASSERT_FALSE(missing.has_value());
  EXPECT_NE(missing.error().message.find("missing.png"), std::string::npos);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace stereodist
