// JpegDecoder: damaged frames (truncated, corrupt bytes, hostile headers) are failures with
// libjpeg's warning, never a silently wrong image; full, scaled, row-range and cropped decodes
// give the same pixels as the references named in each test.
#include "stereodist/io/jpeg_decoder.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

// jpeglib.h needs FILE and size_t first.
#include <jpeglib.h>

namespace stereodist {
namespace {

// A real photograph (tests/data/faces/SOURCE.md) at a webcam size: texture everywhere.
cv::Mat Photo(int w = 640, int h = 480) {
  cv::Mat img =
      cv::imread(STEREODIST_TEST_DATA_DIR "/faces/astronaut_eileen_collins.png", cv::IMREAD_COLOR);
  if (img.empty()) return img;
  cv::resize(img, img, cv::Size(w, h), 0, 0, cv::INTER_AREA);
  return img;
}

// Encodes with libjpeg directly so the chroma subsampling (what UVC webcams send: 4:2:2, or
// 4:2:0), progressive mode and restart markers can be chosen. `img` is BGR or gray.
std::vector<uint8_t> Encode(const cv::Mat& img, int quality, int h_samp = 2, int v_samp = 2,
                            bool progressive = false, int restart_rows = 0) {
  jpeg_compress_struct c{};
  jpeg_error_mgr err{};
  c.err = jpeg_std_error(&err);
  jpeg_create_compress(&c);
  unsigned char* buf = nullptr;
  unsigned long size = 0;
  jpeg_mem_dest(&c, &buf, &size);
  c.image_width = static_cast<JDIMENSION>(img.cols);
  c.image_height = static_cast<JDIMENSION>(img.rows);
  c.input_components = img.channels();
  c.in_color_space = img.channels() == 3 ? JCS_EXT_BGR : JCS_GRAYSCALE;
  jpeg_set_defaults(&c);
  jpeg_set_quality(&c, quality, TRUE);
  if (img.channels() == 3) {
    c.comp_info[0].h_samp_factor = h_samp;
    c.comp_info[0].v_samp_factor = v_samp;
  }
  if (progressive) jpeg_simple_progression(&c);
  c.restart_in_rows = restart_rows;
  jpeg_start_compress(&c, TRUE);
  while (c.next_scanline < c.image_height) {
    JSAMPROW row = const_cast<JSAMPROW>(img.ptr<JSAMPLE>(static_cast<int>(c.next_scanline)));
    jpeg_write_scanlines(&c, &row, 1);
  }
  jpeg_finish_compress(&c);
  jpeg_destroy_compress(&c);
  std::vector<uint8_t> out(buf, buf + size);
  free(buf);  // NOLINT: jpeg_mem_dest allocates with malloc
  return out;
}

// Offset of the first byte of entropy-coded data (after the SOS header).
size_t ScanStart(const std::vector<uint8_t>& j) {
  for (size_t i = 2; i + 3 < j.size(); ++i) {
    if (j[i] == 0xFF && j[i + 1] == 0xDA) return i + 2 + ((j[i + 2] << 8) | j[i + 3]);
  }
  return 0;
}

double MaxDiff(const cv::Mat& a, const cv::Mat& b) { return cv::norm(a, b, cv::NORM_INF); }

class JpegDecoderTest : public ::testing::Test {
 protected:
  void SetUp() override {
    photo_ = Photo();
    if (photo_.empty()) GTEST_SKIP() << "tests/data/faces/astronaut_eileen_collins.png missing";
  }
  cv::Mat photo_;
  JpegDecoder dec_;
};

TEST_F(JpegDecoderTest, HeaderGivesSizeColourSpaceAndImcu) {
  auto j = Encode(photo_, 90, 2, 1);  // 4:2:2
  auto h = dec_.ReadHeader(j);
  ASSERT_TRUE(h) << h.error().message;
  EXPECT_EQ(h->width, 640);
  EXPECT_EQ(h->height, 480);
  EXPECT_EQ(h->components, 3);
  EXPECT_EQ(h->color_space, JpegColorSpace::kYCbCr);
  EXPECT_EQ(h->imcu_width, 16);
  EXPECT_EQ(h->imcu_height, 8);
  EXPECT_FALSE(h->progressive);
  cv::Mat gray;
  cv::cvtColor(photo_, gray, cv::COLOR_BGR2GRAY);
  h = dec_.ReadHeader(Encode(gray, 90));
  ASSERT_TRUE(h);
  EXPECT_EQ(h->color_space, JpegColorSpace::kGray);
  EXPECT_EQ(h->imcu_width, 8);
  EXPECT_STREQ(JpegColorSpaceName(h->color_space), "gray");
}

// The reference is cv::imdecode, which also runs libjpeg (ISLOW IDCT): the switch must not
// change a single pixel of what was measured before.
TEST_F(JpegDecoderTest, FullDecodesAreIdenticalToOpenCv) {
  std::vector<std::vector<uint8_t>> files = {Encode(photo_, 90, 2, 2), Encode(photo_, 85, 2, 1),
                                             Encode(photo_, 95, 1, 1),
                                             Encode(photo_, 80, 2, 2, /*progressive=*/true)};
  std::vector<uint8_t> hopper;
  {
    FILE* f = std::fopen(STEREODIST_TEST_DATA_DIR "/faces/grace_hopper.jpg", "rb");
    ASSERT_NE(f, nullptr);
    int c;
    while ((c = std::fgetc(f)) != EOF) hopper.push_back(static_cast<uint8_t>(c));
    std::fclose(f);
  }
  files.push_back(hopper);
  for (size_t i = 0; i < files.size(); ++i) {
    SCOPED_TRACE("file " + std::to_string(i));
    cv::Mat gray, bgr;
    ASSERT_TRUE(dec_.DecodeGray(files[i], &gray));
    EXPECT_EQ(MaxDiff(gray, cv::imdecode(files[i], cv::IMREAD_GRAYSCALE)), 0.0);
    ASSERT_TRUE(dec_.DecodeColor(files[i], &bgr));
    ASSERT_EQ(bgr.type(), CV_8UC3);
    EXPECT_EQ(MaxDiff(bgr, cv::imdecode(files[i], cv::IMREAD_COLOR)), 0.0);
    EXPECT_EQ(dec_.last_warnings(), 0);
  }
  EXPECT_EQ(dec_.failures(), 0u);
}

// A frame cut to 10 kB decoded "successfully" (libjpeg fills the rest with
// grey and warns) and gave a wrong depth. Every cut point must now be a failure.
TEST_F(JpegDecoderTest, TruncatedFramesFailWithPrematureEnd) {
  const auto j = Encode(photo_, 90, 2, 1);
  ASSERT_GT(j.size(), 40000u);
  for (size_t cut : {size_t{10000}, j.size() / 2, j.size() - 200, j.size() - 2}) {
    SCOPED_TRACE("cut to " + std::to_string(cut) + " of " + std::to_string(j.size()));
    std::vector<uint8_t> t(j.begin(), j.begin() + static_cast<long>(cut));
    // What the old path (cv::imdecode) did with it: a full-size image, no error.
    if (cut == 10000) {
      EXPECT_FALSE(cv::imdecode(t, cv::IMREAD_GRAYSCALE).empty());
    }
    cv::Mat gray;
    Status s = dec_.DecodeGray(t, &gray);
    ASSERT_FALSE(s);
    EXPECT_EQ(s.error().code, ErrorCode::kCorrupt);
    EXPECT_NE(s.error().message.find("Premature end of JPEG file"), std::string::npos)
        << s.error().message;
    EXPECT_GE(dec_.last_warnings(), 1);
    cv::Mat bgr;
    EXPECT_FALSE(dec_.DecodeColor(t, &bgr));
    EXPECT_FALSE(dec_.DecodeGrayScaled(t, 4, &gray));
  }
  // The decoder is fine afterwards.
  cv::Mat gray;
  EXPECT_TRUE(dec_.DecodeGray(j, &gray));
  EXPECT_EQ(dec_.last_warnings(), 0);
  EXPECT_EQ(dec_.failures(), 12u);
}

TEST_F(JpegDecoderTest, CorruptEntropyDataFails) {
  // Restart markers every row, as many webcams write: a damaged marker is "Corrupt JPEG data".
  const auto j = Encode(photo_, 90, 2, 1, false, 1);
  const size_t scan = ScanStart(j);
  ASSERT_GT(scan, 0u);
  int tried = 0;
  for (size_t at = scan + 1000; at + 64 < j.size() - 2; at += j.size() / 9, ++tried) {
    // A marker inside the entropy-coded data (0xFF must be followed by 0x00 there): libjpeg
    // hits it early and warns "premature end of data segment" or fails on the marker.
    std::vector<uint8_t> bad = j;
    bad[at] = 0xFF;
    bad[at + 1] = 0x01;
    cv::Mat gray;
    Status s = dec_.DecodeGray(bad, &gray);
    ASSERT_FALSE(s) << "at byte " << at;
    EXPECT_EQ(s.error().code, ErrorCode::kCorrupt);
    EXPECT_EQ(s.error().message.rfind("JPEG: ", 0), 0u) << s.error().message;
  }
  EXPECT_GE(tried, 8);

  // A marker that is not the expected restart marker.
  std::vector<uint8_t> bad = j;
  size_t rst = 0;
  for (size_t i = scan + j.size() / 3; i + 1 < j.size(); ++i) {
    if (bad[i] == 0xFF && bad[i + 1] >= 0xD0 && bad[i + 1] <= 0xD7) {
      rst = i;
      break;
    }
  }
  ASSERT_GT(rst, 0u);
  bad[rst + 1] = static_cast<uint8_t>(0xD0 + ((bad[rst + 1] - 0xD0 + 3) % 8));
  cv::Mat gray;
  Status s = dec_.DecodeGray(bad, &gray);
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("Corrupt JPEG data"), std::string::npos) << s.error().message;
}

TEST_F(JpegDecoderTest, GarbageAndHostileHeadersFailWithoutAllocating) {
  cv::Mat out;
  std::vector<uint8_t> junk(1000, 0x55);
  Status s = dec_.DecodeGray(junk, &out);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, ErrorCode::kCorrupt);
  EXPECT_NE(s.error().message.find("Not a JPEG file"), std::string::npos) << s.error().message;
  EXPECT_FALSE(dec_.DecodeGray({}, &out));
  EXPECT_FALSE(dec_.ReadHeader(junk));

  // SOF claiming 65000 x 65000 (within libjpeg's 65500 limit): refused from the header
  // (max_pixels) before libjpeg allocates anything for it.
  auto j = Encode(photo_, 90);
  size_t sof = 0;
  for (size_t i = 2; i + 9 < j.size(); ++i) {
    if (j[i] == 0xFF && j[i + 1] == 0xC0) {
      sof = i;
      break;
    }
  }
  ASSERT_GT(sof, 0u);
  j[sof + 5] = j[sof + 7] = 0xFD;  // 0xFDE8 = 65000
  j[sof + 6] = j[sof + 8] = 0xE8;
  s = dec_.DecodeGray(j, &out);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, ErrorCode::kCorrupt);
  EXPECT_NE(s.error().message.find("65000x65000"), std::string::npos) << s.error().message;
  auto h = dec_.ReadHeader(j);
  ASSERT_TRUE(h);  // the header itself is well-formed
  EXPECT_EQ(h->width, 65000);
}

// Reference: the same pixels of DecodeGray on the same bytes, bit for bit, for rows and
// columns on and off the iMCU grid, in 4:2:0, 4:2:2, 4:4:4, gray and progressive files.
TEST_F(JpegDecoderTest, RowAndColumnRangesAreBitIdenticalToTheFullDecode) {
  cv::Mat gray_photo;
  cv::cvtColor(photo_, gray_photo, cv::COLOR_BGR2GRAY);
  const std::vector<std::vector<uint8_t>> files = {
      Encode(photo_, 90, 2, 2), Encode(photo_, 90, 2, 1),       Encode(photo_, 90, 1, 1),
      Encode(gray_photo, 90),   Encode(photo_, 85, 2, 2, true), Encode(photo_, 85, 2, 1, false, 1)};
  const cv::Rect rects[] = {{0, 0, 640, 480},   {0, 100, 640, 1}, {0, 37, 640, 174},
                            {45, 37, 255, 174}, {16, 16, 64, 64}, {600, 470, 40, 10},
                            {1, 479, 638, 1},   {300, 0, 1, 480}};
  for (size_t i = 0; i < files.size(); ++i) {
    cv::Mat full;
    ASSERT_TRUE(dec_.DecodeGray(files[i], &full));
    for (const cv::Rect& r : rects) {
      SCOPED_TRACE("file " + std::to_string(i) + " rows " + std::to_string(r.y) + "+" +
                   std::to_string(r.height) + " cols " + std::to_string(r.x) + "+" +
                   std::to_string(r.width));
      cv::Mat part;
      Status s = dec_.DecodeGrayRows(files[i], r.y, r.y + r.height, &part, r.x, r.x + r.width);
      ASSERT_TRUE(s) << s.error().message;
      ASSERT_EQ(part.size(), r.size());
      EXPECT_EQ(MaxDiff(part, full(r)), 0.0);
    }
  }
}

TEST_F(JpegDecoderTest, RowsBelowTheDamageStillFailButRowsAboveDecode) {
  const auto j = Encode(photo_, 90, 2, 1);
  std::vector<uint8_t> t(j.begin(), j.begin() + static_cast<long>(j.size() / 2));
  cv::Mat part, full;
  ASSERT_TRUE(dec_.DecodeGray(j, &full));
  // The top 64 rows are all inside the first half of the data.
  ASSERT_TRUE(dec_.DecodeGrayRows(t, 0, 64, &part));
  EXPECT_EQ(MaxDiff(part, full(cv::Rect(0, 0, 640, 64))), 0.0);
  Status s = dec_.DecodeGrayRows(t, 400, 480, &part);
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("Premature end"), std::string::npos);
}

// The pipeline decodes the right frame's face rows in one pass into a reused
// full-size buffer. Those rows are the full decode's bit for bit; the others keep what they held.
TEST_F(JpegDecoderTest, RowRangesInOnePassAreBitIdenticalAndLeaveTheOtherRows) {
  cv::Mat gray_photo;
  cv::cvtColor(photo_, gray_photo, cv::COLOR_BGR2GRAY);
  const std::vector<std::vector<uint8_t>> files = {
      Encode(photo_, 80, 2, 2), Encode(photo_, 80, 2, 1),       Encode(photo_, 80, 1, 1),
      Encode(gray_photo, 80),   Encode(photo_, 85, 2, 2, true), Encode(photo_, 85, 2, 2, false, 1)};
  const std::vector<std::vector<cv::Range>> sets = {
      {{0, 480}},           {{37, 80}, {81, 82}, {200, 333}},
      {{5, 6}, {470, 480}}, {{16, 32}, {32, 48}},
      {{479, 480}},         {}};
  for (size_t i = 0; i < files.size(); ++i) {
    cv::Mat full;
    ASSERT_TRUE(dec_.DecodeGray(files[i], &full));
    for (size_t k = 0; k < sets.size(); ++k) {
      SCOPED_TRACE("file " + std::to_string(i) + " set " + std::to_string(k));
      cv::Mat out(480, 640, CV_8UC1, cv::Scalar(77));
      const uint8_t* before = out.data;
      Status s = dec_.DecodeGrayRowRanges(files[i], sets[k], &out);
      ASSERT_TRUE(s) << s.error().message;
      EXPECT_EQ(out.data, before) << "the buffer is reused";
      std::vector<char> in_range(480, 0);
      for (const cv::Range& r : sets[k]) {
        for (int y = r.start; y < r.end; ++y) in_range[y] = 1;
      }
      for (int y = 0; y < 480; ++y) {
        const cv::Mat expected = in_range[y] ? full.row(y) : cv::Mat(1, 640, CV_8UC1, 77);
        ASSERT_EQ(MaxDiff(out.row(y), expected), 0.0) << "row " << y;
      }
    }
  }
  // An empty buffer is made full-size.
  cv::Mat fresh;
  const std::vector<cv::Range> one = {{100, 116}};
  ASSERT_TRUE(dec_.DecodeGrayRowRanges(files[0], one, &fresh));
  ASSERT_EQ(fresh.size(), cv::Size(640, 480));
  cv::Mat full;
  ASSERT_TRUE(dec_.DecodeGray(files[0], &full));
  EXPECT_EQ(MaxDiff(fresh.rowRange(100, 116), full.rowRange(100, 116)), 0.0);
}

TEST_F(JpegDecoderTest, RowRangesFailOnlyForDamageUpToTheirLastRow) {
  const auto j = Encode(photo_, 90, 2, 2);
  std::vector<uint8_t> t(j.begin(), j.begin() + static_cast<long>(j.size() / 2));
  cv::Mat full, out;
  ASSERT_TRUE(dec_.DecodeGray(j, &full));
  const std::vector<cv::Range> top = {{0, 16}, {40, 64}};
  ASSERT_TRUE(dec_.DecodeGrayRowRanges(t, top, &out));
  EXPECT_EQ(MaxDiff(out.rowRange(40, 64), full.rowRange(40, 64)), 0.0);
  const std::vector<cv::Range> low = {{0, 16}, {400, 480}};
  Status s = dec_.DecodeGrayRowRanges(t, low, &out);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, ErrorCode::kCorrupt);
  EXPECT_NE(s.error().message.find("Premature end"), std::string::npos) << s.error().message;
  for (const std::vector<cv::Range>& bad : std::vector<std::vector<cv::Range>>{
           {{10, 5}}, {{0, 0}}, {{0, 481}}, {{-1, 5}}, {{20, 30}, {10, 15}}, {{0, 20}, {10, 30}}}) {
    s = dec_.DecodeGrayRowRanges(j, bad, &out);
    ASSERT_FALSE(s);
    EXPECT_EQ(s.error().code, ErrorCode::kInvalidArgument);
  }
  EXPECT_TRUE(dec_.DecodeGrayRowRanges(j, top, &out)) << "the decoder still works";
}

TEST_F(JpegDecoderTest, BadRangesAreInvalidArguments) {
  const auto j = Encode(photo_, 90);
  cv::Mat out;
  for (auto [r0, r1, c0, c1] : std::vector<std::array<int, 4>>{{0, 0, 0, -1},
                                                               {10, 5, 0, -1},
                                                               {0, 481, 0, -1},
                                                               {-1, 5, 0, -1},
                                                               {0, 5, 10, 10},
                                                               {0, 5, 0, 641}}) {
    Status s = dec_.DecodeGrayRows(j, r0, r1, &out, c0, c1);
    ASSERT_FALSE(s);
    EXPECT_EQ(s.error().code, ErrorCode::kInvalidArgument);
  }
  EXPECT_EQ(dec_.DecodeGrayScaled(j, 3, &out).error().code, ErrorCode::kInvalidArgument);
  // And the decoder still works.
  EXPECT_TRUE(dec_.DecodeGrayRows(j, 0, 8, &out));
}

// Two references: libjpeg's own scaled IDCT reached through OpenCV (IMREAD_REDUCED_GRAYSCALE_N
// sets the same scale_denom: bit-identical), and cv::resize INTER_AREA of the full decode
// (a box filter, not the DCT: mean |difference| within 1 DN, measured 0.2 to 0.6 DN).
TEST_F(JpegDecoderTest, ScaledDecodeMatchesLibjpegAndIsCloseToAreaResize) {
  const std::pair<int, int> modes[] = {{2, cv::IMREAD_REDUCED_GRAYSCALE_2},
                                       {4, cv::IMREAD_REDUCED_GRAYSCALE_4},
                                       {8, cv::IMREAD_REDUCED_GRAYSCALE_8}};
  for (const auto& j : {Encode(photo_, 90, 2, 2), Encode(photo_, 90, 2, 1)}) {
    cv::Mat full;
    ASSERT_TRUE(dec_.DecodeGray(j, &full));
    for (auto [denom, flag] : modes) {
      SCOPED_TRACE("1/" + std::to_string(denom));
      cv::Mat scaled;
      ASSERT_TRUE(dec_.DecodeGrayScaled(j, denom, &scaled));
      ASSERT_EQ(scaled.size(), cv::Size(640 / denom, 480 / denom));
      EXPECT_EQ(MaxDiff(scaled, cv::imdecode(j, flag)), 0.0);
      cv::Mat area;
      cv::resize(full, area, scaled.size(), 0, 0, cv::INTER_AREA);
      cv::Mat diff;
      cv::absdiff(scaled, area, diff);
      EXPECT_LE(cv::mean(diff)[0], 1.0);
    }
  }
  // Sizes that do not divide: ceil, as libjpeg's jdiv_round_up.
  cv::Mat odd = photo_(cv::Rect(0, 0, 637, 301)).clone(), out;
  ASSERT_TRUE(dec_.DecodeGrayScaled(Encode(odd, 90), 8, &out));
  EXPECT_EQ(out.size(), cv::Size(80, 38));
  ASSERT_TRUE(dec_.DecodeGrayScaled(Encode(odd, 90), 1, &out));
  EXPECT_EQ(out.size(), cv::Size(637, 301));
}

TEST_F(JpegDecoderTest, OutputBuffersAreReusedAndRoiViewsWrittenInPlace) {
  const auto j = Encode(photo_, 90, 2, 1);
  cv::Mat gray;
  ASSERT_TRUE(dec_.DecodeGray(j, &gray));
  const uint8_t* data = gray.data;
  for (int i = 0; i < 5; ++i) {
    ASSERT_TRUE(dec_.DecodeGray(j, &gray));
    EXPECT_EQ(gray.data, data) << "re-allocated on decode " << i;
  }
  // Rows into their place in a full-size image.
  cv::Mat canvas(480, 640, CV_8UC1, cv::Scalar(7));
  const cv::Rect r(45, 37, 255, 174);
  cv::Mat view = canvas(r);
  ASSERT_TRUE(dec_.DecodeGrayRows(j, r.y, r.y + r.height, &view, r.x, r.x + r.width));
  EXPECT_EQ(view.data, canvas(r).data);
  EXPECT_EQ(MaxDiff(canvas(r), gray(r)), 0.0);
  EXPECT_EQ(canvas.at<uint8_t>(0, 0), 7);
  EXPECT_EQ(canvas.at<uint8_t>(r.y + r.height, r.x), 7);
  // Moving the decoder keeps it working.
  JpegDecoder moved = std::move(dec_);
  EXPECT_TRUE(moved.DecodeGray(j, &gray));
  EXPECT_EQ(moved.decodes(), 8u);
}

}  // namespace
}  // namespace stereodist
