#include "stereodist/capture/replay_source.h"

#include <gtest/gtest.h>

#include <chrono>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <thread>
#include <type_traits>

#include "session_builder.h"
#include "stereodist/base/files.h"
#include "stereodist/capture/frame_decoder.h"
#include "test_util.h"

namespace stereodist {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;

const fs::path kCalibData = fs::path(STEREODIST_TEST_DATA_DIR) / "opencv-stereo-calib";

// A copy would share (and close twice) the index descriptor.
static_assert(!std::is_copy_constructible_v<SessionWriter> &&
              !std::is_copy_assignable_v<SessionWriter>);

// A recorded MJPEG session of four pairs (OpenCV's calibration photos) in `dir`, closed.
void WriteFourPairSession(const fs::path& dir) {
  Manifest m = testing::TwoCameraManifest("MJPG", 640, 480);
  for (auto& c : m.cameras) c.fps = 30;
  testing::SessionBuilder session(dir, m, 33000000, 2000000);
  ASSERT_TRUE(session.ok()) << session.error();
  for (const char* i : {"01", "02", "03", "04"}) {
    ASSERT_TRUE(session.Add(testing::OpenCvSample("left", i), testing::OpenCvSample("right", i)))
        << session.error();
  }
}

std::vector<StereoFrame> Drain(FrameSource& src) {
  std::vector<StereoFrame> out;
  for (;;) {
    auto f = src.Next(1000);
    if (!f) {
      EXPECT_EQ(f.error().code, ErrorCode::kEndOfStream) << f.error().message;
      break;
    }
    out.push_back(std::move(*f));
  }
  return out;
}

// OpenCV's real stereo calibration images, through their own image list.
TEST(ReplaySource, OpenCvImageList) {
  auto src = OpenImageListReplay(kCalibData / "stereo_calib.xml", ReplayOptions{});
  ASSERT_TRUE(src) << src.error().message;
  ASSERT_TRUE((*src)->Start());
  auto frames = Drain(**src);
  ASSERT_EQ(frames.size(), 13u);
  EXPECT_EQ(frames[0].left.gray.size(), cv::Size(640, 480));
  EXPECT_EQ(frames[0].left.gray.type(), CV_8UC1);
  EXPECT_EQ(frames[0].captured_ns, 0) << "not paced: no capture instant, no latency";
  // Pair 9 is left11/right11 (the list skips 10).
  cv::Mat l11 = cv::imread((kCalibData / "left11.jpg").string(), cv::IMREAD_GRAYSCALE);
  EXPECT_EQ(cv::norm(frames[9].left.gray, l11, cv::NORM_INF), 0.0);
  EXPECT_EQ(frames[12].pair_id, 12u);
  EXPECT_EQ((*src)->Cameras()[0].width, 640);
}

TEST(ReplaySource, ImageGlobsNaturallySortedWithFpsTimestamps) {
  ReplayOptions opt;
  opt.fps = 25;
  auto src = OpenImageSequenceReplay((kCalibData / "left*.jpg").string(),
                                     (kCalibData / "right*.jpg").string(), opt);
  ASSERT_TRUE(src) << src.error().message;
  ASSERT_TRUE((*src)->Start());
  auto frames = Drain(**src);
  ASSERT_EQ(frames.size(), 13u);
  EXPECT_EQ(frames[3].left.timestamp_ns, 3 * 40000000);
  EXPECT_EQ(frames[3].skew_ms, 0.0);
  cv::Mat r14 = cv::imread((kCalibData / "right14.jpg").string(), cv::IMREAD_GRAYSCALE);
  EXPECT_EQ(cv::norm(frames[12].right.gray, r14, cv::NORM_INF), 0.0);
}

TEST(ReplaySource, MaxFramesLoopAndDeterminism) {
  ReplayOptions opt;
  opt.loop = true;
  opt.max_frames = 30;
  auto run = [&] {
    auto src = OpenImageListReplay(kCalibData / "stereo_calib.xml", opt);
    EXPECT_TRUE(src);
    EXPECT_TRUE((*src)->Start());
    return Drain(**src);
  };
  auto a = run();
  auto b = run();
  ASSERT_EQ(a.size(), 30u);
  ASSERT_EQ(b.size(), 30u);
  for (size_t i = 1; i < a.size(); ++i) {
    EXPECT_GT(a[i].timestamp_ns, a[i - 1].timestamp_ns) << i;  // loops keep time increasing
    EXPECT_GT(a[i].pair_id, a[i - 1].pair_id);
    EXPECT_EQ(a[i].timestamp_ns, b[i].timestamp_ns);
    EXPECT_EQ(cv::norm(a[i].left.gray, b[i].left.gray, cv::NORM_INF), 0.0);
  }
  EXPECT_EQ(cv::norm(a[13].left.gray, a[0].left.gray, cv::NORM_INF), 0.0);
}

TEST(ReplaySource, RealtimePacingHonoursTimestampsAndStops) {
  ReplayOptions opt;
  opt.pace = Pace::kRealtime;
  opt.fps = 50;
  opt.max_frames = 6;
  auto src = OpenImageListReplay(kCalibData / "stereo_calib.xml", opt);
  ASSERT_TRUE(src);
  ASSERT_TRUE((*src)->Start());
  const auto t0 = std::chrono::steady_clock::now();
  auto frames = Drain(**src);
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_EQ(frames.size(), 6u);
  EXPECT_GE(elapsed, 5 * 0.020 * 0.95);  // 5 intervals of 20 ms
  // Each pair's capture instant is its recorded time on this run's clock (latency is measured
  // from it), already past when it is handed on.
  for (size_t i = 0; i < frames.size(); ++i) {
    EXPECT_GT(frames[i].captured_ns, 0) << i;
    EXPECT_LE(frames[i].captured_ns, MonotonicNowNs()) << i;
    if (i > 0) {
      EXPECT_EQ(frames[i].captured_ns - frames[0].captured_ns,
                frames[i].timestamp_ns - frames[0].timestamp_ns)
          << i;
    }
  }
  // Stop() from another thread ends a paced wait promptly.
  opt.fps = 0.5;
  opt.max_frames = 0;
  auto slow = OpenImageListReplay(kCalibData / "stereo_calib.xml", opt);
  ASSERT_TRUE((*slow)->Start());
  ASSERT_TRUE((*slow)->Next(1000));
  std::thread stopper([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    (*slow)->Stop();
  });
  const auto t1 = std::chrono::steady_clock::now();
  auto next = (*slow)->Next(5000);
  stopper.join();
  ASSERT_FALSE(next);
  EXPECT_EQ(next.error().code, ErrorCode::kCancelled);
  EXPECT_LT(std::chrono::steady_clock::now() - t1, std::chrono::milliseconds(1000));
}

TEST(ReplaySource, SessionCutOffMidWriteReplaysCompleteFrames) {
  fs::path dir = TempDir("replay_cut");
  ASSERT_NO_FATAL_FAILURE(WriteFourPairSession(dir));
  // What a SIGKILL between the frame files and the end of the index line leaves behind.
  std::ofstream(dir / kIndexFile, std::ios::app) << "4,4,132000000,left_000004.jpg,4,13";
  ReplayOptions opt;
  opt.keep_stored = true;
  auto src = OpenSessionReplay(dir, opt);
  ASSERT_TRUE(src) << src.error().message;
  ASSERT_NE((*src)->ReplayedSession(), nullptr);
  ASSERT_TRUE((*src)->Start());
  auto frames = Drain(**src);
  ASSERT_EQ(frames.size(), 4u);
  EXPECT_DOUBLE_EQ(frames[2].skew_ms, 2.0);
  EXPECT_EQ(frames[2].left.stored_ext, "jpg");
  EXPECT_EQ(frames[2].left.stored, *ReadFileBytes(kCalibData / "left03.jpg"));  // bytes unchanged
}

TEST(ReplaySource, UndecodableFrameIsSkippedAndCounted) {
  fs::path dir = TempDir("replay_bad");
  fs::copy_file(kCalibData / "left01.jpg", dir / "left1.jpg");
  fs::copy_file(kCalibData / "right01.jpg", dir / "right1.jpg");
  std::ofstream(dir / "left2.jpg") << "not a jpeg";
  fs::copy_file(kCalibData / "right02.jpg", dir / "right2.jpg");
  fs::copy_file(kCalibData / "left03.jpg", dir / "left3.jpg");
  fs::copy_file(kCalibData / "right03.jpg", dir / "right3.jpg");
  auto src =
      OpenImageSequenceReplay((dir / "left*.jpg").string(), (dir / "right*.jpg").string(), {});
  ASSERT_TRUE(src);
  ASSERT_TRUE((*src)->Start());
  auto frames = Drain(**src);
  EXPECT_EQ(frames.size(), 2u);
  EXPECT_EQ((*src)->Stats().decode_failures, 1u);
}

TEST(ReplaySource, BadInputNamesWhatIsWrong) {
  fs::path dir = TempDir("replay_input");
  auto empty =
      OpenImageSequenceReplay((dir / "left*.png").string(), (dir / "right*.png").string(), {});
  ASSERT_FALSE(empty);
  EXPECT_NE(empty.error().message.find("--left-images"), std::string::npos);
  EXPECT_NE(empty.error().message.find("matches no file"), std::string::npos);

  // Left and right of different sizes.
  cv::imwrite((dir / "left1.png").string(), cv::Mat(480, 640, CV_8UC1, cv::Scalar(9)));
  cv::imwrite((dir / "right1.png").string(), cv::Mat(240, 320, CV_8UC1, cv::Scalar(9)));
  auto sizes =
      OpenImageSequenceReplay((dir / "left*.png").string(), (dir / "right*.png").string(), {});
  ASSERT_FALSE(sizes);
  EXPECT_NE(sizes.error().message.find("320x240"), std::string::npos) << sizes.error().message;

  // Different lengths: stop at the shorter.
  cv::imwrite((dir / "right1.png").string(), cv::Mat(480, 640, CV_8UC1, cv::Scalar(9)));
  cv::imwrite((dir / "left2.png").string(), cv::Mat(480, 640, CV_8UC1, cv::Scalar(9)));
  auto shorter =
      OpenImageSequenceReplay((dir / "left*.png").string(), (dir / "right*.png").string(), {});
  ASSERT_TRUE(shorter);
  ASSERT_TRUE((*shorter)->Start());
  EXPECT_EQ(Drain(**shorter).size(), 1u);

  auto missing = OpenSessionReplay(dir / "nope", {});
  ASSERT_FALSE(missing);
  EXPECT_NE(missing.error().message.find("nope"), std::string::npos);

  ReplayOptions bad;
  bad.fps = 0;
  auto badfps = OpenImageListReplay(kCalibData / "stereo_calib.xml", bad);
  ASSERT_FALSE(badfps);
  EXPECT_NE(badfps.error().message.find("fps"), std::string::npos);

  std::ofstream(dir / "list.xml")
      << "<?xml version=\"1.0\"?>\n<opencv_storage>\n<imagelist>\n"
         "\"left1.png\"\n\"missing.png\"\n</imagelist>\n</opencv_storage>\n";
  auto list = OpenImageListReplay(dir / "list.xml", {});
  ASSERT_FALSE(list);
  EXPECT_NE(list.error().message.find("missing.png"), std::string::npos) << list.error().message;
}

// A JPEG cut to 10 kB decoded to a grey-padded image and gave a wrong depth
// ("0 decode failures"); it is now skipped and counted.
TEST(ReplaySource, TruncatedJpegIsSkippedAndCounted) {
  fs::path dir = TempDir("replay_truncated");
  for (int i = 1; i <= 3; ++i) {
    fs::copy_file(kCalibData / cv::format("left0%d.jpg", i), dir / cv::format("left%d.jpg", i));
    fs::copy_file(kCalibData / cv::format("right0%d.jpg", i), dir / cv::format("right%d.jpg", i));
  }
  auto bytes = ReadFileBytes(dir / "right2.jpg");
  ASSERT_TRUE(bytes);
  ASSERT_GT(bytes->size(), 15000u);
  fs::resize_file(dir / "right2.jpg", 10000);
  auto src =
      OpenImageSequenceReplay((dir / "left*.jpg").string(), (dir / "right*.jpg").string(), {});
  ASSERT_TRUE(src);
  ASSERT_TRUE((*src)->Start());
  auto frames = Drain(**src);
  ASSERT_EQ(frames.size(), 2u);
  EXPECT_EQ(frames[1].pair_id, 2u);
  EXPECT_EQ((*src)->Stats().decode_failures, 1u);
}

// Asked before Start(), a replay hands each right frame on undecoded (the file's
// bytes); decoded, it is the frame a decoding replay gives. A truncated right frame's header is
// valid: the source delivers it and its failure is found where it is decoded.
TEST(ReplaySource, DeferredRightFramesCarryTheFileBytes) {
  fs::path dir = TempDir("replay_deferred");
  for (int i = 1; i <= 3; ++i) {
    fs::copy_file(kCalibData / cv::format("left0%d.jpg", i), dir / cv::format("left%d.jpg", i));
    fs::copy_file(kCalibData / cv::format("right0%d.jpg", i), dir / cv::format("right%d.jpg", i));
  }
  fs::resize_file(dir / "right2.jpg", 10000);
  const std::string lg = (dir / "left*.jpg").string(), rg = (dir / "right*.jpg").string();
  auto decoded = OpenImageSequenceReplay(lg, rg, {});
  auto deferred = OpenImageSequenceReplay(lg, rg, {});
  ASSERT_TRUE(decoded && deferred);
  ASSERT_TRUE((*deferred)->DeferRightDecoding());
  ASSERT_TRUE((*decoded)->Start());
  ASSERT_TRUE((*deferred)->Start());
  EXPECT_FALSE((*decoded)->DeferRightDecoding()) << "too late once started";
  const auto a = Drain(**decoded);
  const auto b = Drain(**deferred);
  ASSERT_EQ(a.size(), 2u);
  ASSERT_EQ(b.size(), 3u);
  EXPECT_EQ((*deferred)->Stats().decode_failures, 0u);
  for (size_t i = 0; i < b.size(); ++i) {
    EXPECT_FALSE(b[i].left.gray.empty());
    EXPECT_TRUE(b[i].right.gray.empty());
    EXPECT_EQ(b[i].right.deferred.bytes,
              *ReadFileBytes(dir / cv::format("right%d.jpg", static_cast<int>(i) + 1)));
    EXPECT_EQ(b[i].right.size(), b[i].left.size());
  }
  Frame right = b[2].right;
  ASSERT_TRUE(DecodeDeferredInPlace(&right));
  EXPECT_EQ(cv::norm(right.gray, a[1].right.gray, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(b[2].left.gray, a[1].left.gray, cv::NORM_INF), 0.0);
  right = b[1].right;
  Status s = DecodeDeferredInPlace(&right);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, ErrorCode::kCorrupt);
}

// Asked before Start(), a replay leaves the left frames undecoded too (the pipeline
// decodes them into its own buffer); decoded, they are the frames a decoding replay gives.
TEST(ReplaySource, DeferredLeftFramesCarryTheFileBytes) {
  fs::path dir = TempDir("replay_deferred_left");
  for (int i = 1; i <= 2; ++i) {
    fs::copy_file(kCalibData / cv::format("left0%d.jpg", i), dir / cv::format("left%d.jpg", i));
    fs::copy_file(kCalibData / cv::format("right0%d.jpg", i), dir / cv::format("right%d.jpg", i));
  }
  const std::string lg = (dir / "left*.jpg").string(), rg = (dir / "right*.jpg").string();
  auto decoded = OpenImageSequenceReplay(lg, rg, {});
  auto deferred = OpenImageSequenceReplay(lg, rg, {});
  ASSERT_TRUE(decoded && deferred);
  ASSERT_TRUE((*deferred)->DeferLeftDecoding());
  ASSERT_TRUE((*decoded)->Start());
  ASSERT_TRUE((*deferred)->Start());
  EXPECT_FALSE((*decoded)->DeferLeftDecoding()) << "too late once started";
  const auto a = Drain(**decoded);
  const auto b = Drain(**deferred);
  ASSERT_EQ(a.size(), 2u);
  ASSERT_EQ(b.size(), 2u);
  for (size_t i = 0; i < b.size(); ++i) {
    EXPECT_TRUE(b[i].left.gray.empty());
    EXPECT_FALSE(b[i].right.gray.empty()) << "only the left side was asked for";
    EXPECT_EQ(b[i].left.deferred.bytes,
              *ReadFileBytes(dir / cv::format("left%d.jpg", static_cast<int>(i) + 1)));
    EXPECT_EQ(b[i].left.size(), a[i].left.size());
    Frame left = b[i].left;
    ASSERT_TRUE(DecodeDeferredInPlace(&left));
    EXPECT_EQ(cv::norm(left.gray, a[i].left.gray, cv::NORM_INF), 0.0);
  }
}

// A pair given back with Recycle() lends its byte buffers to the next pairs read
// (no allocation per frame): each still holds exactly its own file's bytes, whether the file
// is larger or smaller than the one the buffer held.
TEST(ReplaySource, RecycledBuffersHoldTheNextFilesBytes) {
  fs::path dir = TempDir("replay_recycled");
  for (int i = 1; i <= 4; ++i) {
    fs::copy_file(kCalibData / cv::format("left0%d.jpg", i), dir / cv::format("left%d.jpg", i));
    fs::copy_file(kCalibData / cv::format("right0%d.jpg", i), dir / cv::format("right%d.jpg", i));
  }
  auto src =
      OpenImageSequenceReplay((dir / "left*.jpg").string(), (dir / "right*.jpg").string(), {});
  ASSERT_TRUE(src);
  ASSERT_TRUE((*src)->DeferLeftDecoding() && (*src)->DeferRightDecoding());
  ASSERT_TRUE((*src)->Start());
  std::set<const uint8_t*> recycled;
  for (int i = 1; i <= 4; ++i) {
    auto pair = (*src)->Next(1000);
    ASSERT_TRUE(pair) << pair.error().message;
    EXPECT_EQ(pair->left.deferred.bytes, *ReadFileBytes(dir / cv::format("left%d.jpg", i)));
    EXPECT_EQ(pair->right.deferred.bytes, *ReadFileBytes(dir / cv::format("right%d.jpg", i)));
    if (i > 1) {
      EXPECT_TRUE(recycled.count(pair->left.deferred.bytes.data()) &&
                  recycled.count(pair->right.deferred.bytes.data()))
          << "pair " << i << " was read into the buffers of pair " << i - 1;
    }
    recycled = {pair->left.deferred.bytes.data(), pair->right.deferred.bytes.data()};
    (*src)->Recycle(std::move(*pair));
  }
  EXPECT_EQ((*src)->Next(1000).error().code, ErrorCode::kEndOfStream);
}

// A frame file missing from the middle of a session (deleted, a disk error) is skipped with
// a warning and counted; the frames after it are replayed. (Only the index's last line is
// checked for its files up front: a recorder cut off may have left it without them.)
TEST(ReplaySource, SessionFrameFileMissingIsSkippedAndCounted) {
  fs::path dir = TempDir("replay_missing");
  ASSERT_NO_FATAL_FAILURE(WriteFourPairSession(dir));
  fs::remove(dir / "right_000001.jpg");
  auto src = OpenSessionReplay(dir, {});
  ASSERT_TRUE(src) << src.error().message;
  ASSERT_TRUE((*src)->Start());
  auto frames = Drain(**src);
  ASSERT_EQ(frames.size(), 3u);
  EXPECT_EQ(frames[1].pair_id, 2u);
  EXPECT_EQ((*src)->Stats().decode_failures, 1u);
  EXPECT_FALSE(frames[2].right.gray.empty());
}

// A frame of another size in a replay ended the run; it is skipped with a
// warning and counted, and the frames after it are replayed.
TEST(ReplaySource, FrameOfAnotherSizeIsSkippedNotTheEndOfTheRun) {
  fs::path dir = TempDir("replay_odd_size");
  const cv::Mat big(480, 640, CV_8UC1, cv::Scalar(100)), small(240, 320, CV_8UC1, cv::Scalar(9));
  for (int i = 1; i <= 4; ++i) {
    cv::imwrite((dir / cv::format("left%d.png", i)).string(), i == 2 ? small : big);
    cv::imwrite((dir / cv::format("right%d.png", i)).string(), i == 3 ? small : big);
  }
  auto src =
      OpenImageSequenceReplay((dir / "left*.png").string(), (dir / "right*.png").string(), {});
  ASSERT_TRUE(src) << src.error().message;
  ASSERT_TRUE((*src)->Start());
  auto frames = Drain(**src);
  ASSERT_EQ(frames.size(), 2u);
  EXPECT_EQ(frames[0].pair_id, 0u);
  EXPECT_EQ(frames[1].pair_id, 3u);
  EXPECT_EQ((*src)->Stats().wrong_size, 2u);
  EXPECT_EQ((*src)->Stats().decode_failures, 0u);
}

// A looped replay whose every frame is unusable ends with an error instead of spinning.
TEST(ReplaySource, LoopWithNoUsableFrameEnds) {
  fs::path dir = TempDir("replay_all_bad");
  const cv::Mat img(48, 64, CV_8UC1, cv::Scalar(100));
  cv::imwrite((dir / "left1.png").string(), img);
  cv::imwrite((dir / "right1.png").string(), img);
  std::ofstream(dir / "left2.png") << "not a png";
  std::ofstream(dir / "right2.png") << "not a png";
  ReplayOptions opt;
  opt.loop = true;
  auto src =
      OpenImageSequenceReplay((dir / "left*.png").string(), (dir / "right*.png").string(), opt);
  ASSERT_TRUE(src) << src.error().message;
  ASSERT_TRUE((*src)->Start());
  ASSERT_TRUE((*src)->Next(100));  // pair 0 is fine
  // Make pair 0 unusable too: every pair fails now.
  std::ofstream(dir / "left1.png") << "broken";
  auto next = (*src)->Next(100);
  ASSERT_FALSE(next);
  EXPECT_EQ(next.error().code, ErrorCode::kCorrupt);
  EXPECT_NE(next.error().message.find("no frame pair"), std::string::npos);
}

}  // namespace
}  // namespace stereodist
