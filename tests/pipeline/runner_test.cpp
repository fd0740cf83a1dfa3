#include "stereodist/pipeline/runner.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <opencv2/imgproc.hpp>
#include <thread>
#include <type_traits>

#include "ideal_rig.h"
#include "stereodist/base/files.h"
#include "test_process.h"

namespace stereodist {
namespace {

StereoCalibration Calibration() { return testing::IdealRig(cv::Size(640, 480), 600); }

// Textured frames without faces; `count` < 0 never ends. Paced at `period_ms`.
class FakeSource : public FrameSource {
 public:
  FakeSource(int count, cv::Size size, int period_ms) : count_(count), period_ms_(period_ms) {
    img_.create(size, CV_8U);
    cv::randu(img_, 0, 255);
    cv::GaussianBlur(img_, img_, cv::Size(0, 0), 2.0);
  }
  Status Start() override { return OkStatus(); }
  Result<StereoFrame> Next(int timeout_ms) override {
    if (stopped_) return MakeError(ErrorCode::kCancelled, "stopped");
    if (count_ >= 0 && next_ >= static_cast<uint64_t>(count_)) {
      return MakeError(ErrorCode::kEndOfStream, "end");
    }
    if (period_ms_ > 0) {
      const int wait = std::min(period_ms_, timeout_ms);
      std::this_thread::sleep_for(std::chrono::milliseconds(wait));
      if (stopped_) return MakeError(ErrorCode::kCancelled, "stopped");
    }
    StereoFrame f;
    f.pair_id = next_++;
    f.timestamp_ns = static_cast<int64_t>(f.pair_id) * 33'333'333;
    f.left.gray = img_;
    f.right.gray = img_;
    return f;
  }
  void Stop() override { stopped_ = true; }
  std::array<CameraInfo, 2> Cameras() const override { return {}; }
  SourceStats Stats() const override { return stats_; }
  std::string Describe() const override { return "fake"; }

  SourceStats stats_;  // what Stats() reports

 protected:
  int count_;
  int period_ms_;
  cv::Mat img_;
  std::atomic<bool> stopped_{false};
  uint64_t next_ = 0;
};

// A FakeSource whose Next() throws `E` at pair `at`, or gives a pair without an image there.
template <typename E>
class ThrowingSource : public FakeSource {
 public:
  ThrowingSource(int count, uint64_t at) : FakeSource(count, cv::Size(640, 480), 0), at_(at) {}
  Result<StereoFrame> Next(int timeout_ms) override {
    if (next_ == at_) {
      ++next_;
      if constexpr (std::is_same_v<E, void>) {
        StereoFrame empty;
        empty.pair_id = at_;
        return empty;
      } else {
        throw E();
      }
    }
    return FakeSource::Next(timeout_ms);
  }

 private:
  uint64_t at_;
};

std::unique_ptr<FacePipeline> MakePipeline() {
  auto p = FacePipeline::Create(Calibration(), PipelineOptions{});
  EXPECT_TRUE(p.has_value()) << (p ? "" : p.error().message);
  return p ? std::move(*p) : nullptr;
}

TEST(RunPipeline, ProcessesEveryPairInOrderWhenNotDropping) {
  auto pipeline = MakePipeline();
  if (!pipeline) GTEST_SKIP() << "no cascade";
  FakeSource src(12, cv::Size(640, 480), 0);
  RunOptions o;
  o.newest_only = false;
  std::vector<uint64_t> frames;
  auto s = RunPipeline(
      &src, pipeline.get(), o, [&](const FrameResult& r) { frames.push_back(r.frame); }, nullptr);
  ASSERT_TRUE(s.has_value());
  EXPECT_FALSE(s->error.has_value());
  EXPECT_EQ(s->frames, 12u);
  EXPECT_EQ(s->frames_with_face, 0u);
  ASSERT_EQ(frames.size(), 12u);
  for (size_t i = 0; i < frames.size(); ++i) EXPECT_EQ(frames[i], i);
  EXPECT_NE(FormatSummary(*s).find("12 frames"), std::string::npos) << FormatSummary(*s);
}

// The summary's latency runs from each pair's capture instant (a live camera's kernel
// timestamp, a paced replay's release) to its line; a source without one reports none.
TEST(RunPipeline, LatencyFromTheCaptureInstantToTheLine) {
  auto pipeline = MakePipeline();
  if (!pipeline) GTEST_SKIP() << "no cascade";
  class Captured : public FakeSource {
   public:
    Captured() : FakeSource(8, cv::Size(640, 480), 0) {}
    Result<StereoFrame> Next(int timeout_ms) override {
      auto f = FakeSource::Next(timeout_ms);
      if (f) f->captured_ns = MonotonicNowNs() - 40'000'000;  // captured 40 ms ago
      return f;
    }
  } captured;
  RunOptions o;
  o.newest_only = false;
  auto s = RunPipeline(
      &captured, pipeline.get(), o, [](const FrameResult&) {}, nullptr);
  ASSERT_TRUE(s.has_value());
  ASSERT_TRUE(s->latency_median_ms.has_value());
  EXPECT_GE(*s->latency_median_ms, 40.0);
  EXPECT_GE(*s->latency_p95_ms, *s->latency_median_ms);
  EXPECT_NE(FormatSummary(*s).find("latency capture to output median"), std::string::npos);

  FakeSource uncaptured(8, cv::Size(640, 480), 0);
  auto u = RunPipeline(
      &uncaptured, pipeline.get(), o, [](const FrameResult&) {}, nullptr);
  ASSERT_TRUE(u.has_value());
  EXPECT_FALSE(u->latency_median_ms.has_value());
  EXPECT_EQ(FormatSummary(*u).find("latency"), std::string::npos);
}

TEST(RunPipeline, MaxFramesStops) {
  auto pipeline = MakePipeline();
  if (!pipeline) GTEST_SKIP() << "no cascade";
  FakeSource src(-1, cv::Size(640, 480), 0);
  RunOptions o;
  o.newest_only = false;
  o.max_frames = 5;
  int n = 0;
  auto s = RunPipeline(
      &src, pipeline.get(), o, [&](const FrameResult&) { ++n; }, nullptr);
  ASSERT_TRUE(s.has_value());
  EXPECT_EQ(s->frames, 5u);
  EXPECT_EQ(n, 5);
}

TEST(RunPipeline, StopEventEndsTheRunWithinHalfASecond) {
  auto pipeline = MakePipeline();
  if (!pipeline) GTEST_SKIP() << "no cascade";
  FakeSource src(-1, cv::Size(640, 480), 33);
  StopEvent stop;
  int64_t signalled_ns = 0;
  std::thread stopper([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    signalled_ns = MonotonicNowNs();
    stop.Signal();
  });
  auto s = RunPipeline(
      &src, pipeline.get(), RunOptions{}, [](const FrameResult&) {}, &stop);
  const int64_t returned_ns = MonotonicNowNs();
  stopper.join();
  ASSERT_TRUE(s.has_value());
  EXPECT_TRUE(s->interrupted);
  EXPECT_FALSE(s->error.has_value());
  // The source never ends: only the stop ends the run, after the pair in progress. Under an
  // emulator that pair takes several times as long (TimeFactor).
  EXPECT_LT(returned_ns - signalled_ns, 500'000'000LL * testing::TimeFactor())
      << "threads were not joined in time";
}

TEST(RunPipeline, FramesThatDoNotMatchTheCalibrationAreFatal) {
  auto pipeline = MakePipeline();
  if (!pipeline) GTEST_SKIP() << "no cascade";
  FakeSource src(5, cv::Size(320, 240), 0);
  auto s = RunPipeline(
      &src, pipeline.get(), RunOptions{}, [](const FrameResult&) {}, nullptr);
  ASSERT_TRUE(s.has_value());
  ASSERT_TRUE(s->error.has_value());
  EXPECT_EQ(s->error->code, ErrorCode::kInvalidArgument);
  EXPECT_NE(s->error->message.find("320x240 but the calibration is for 640x480"), std::string::npos)
      << s->error->message;
}

TEST(RunPipeline, NewestOnlyDropsWhenTheConsumerIsSlow) {
  auto pipeline = MakePipeline();
  if (!pipeline) GTEST_SKIP() << "no cascade";
  FakeSource src(40, cv::Size(640, 480), 1);
  RunOptions o;
  o.newest_only = true;
  std::vector<uint64_t> frames;
  auto s = RunPipeline(
      &src, pipeline.get(), o,
      [&](const FrameResult& r) {
        frames.push_back(r.frame);
        std::this_thread::sleep_for(std::chrono::milliseconds(15));
      },
      nullptr);
  ASSERT_TRUE(s.has_value());
  EXPECT_GT(s->dropped, 0u);
  EXPECT_EQ(s->frames + s->dropped, 40u);
  for (size_t i = 1; i < frames.size(); ++i) EXPECT_GT(frames[i], frames[i - 1]);
}

// An exception on the reader thread called std::terminate (this test binary
// died). It is now the run's error, naming the pair, and the run ends with its summary.
TEST(RunPipeline, ExceptionOnTheReaderThreadIsTheRunsError) {
  auto pipeline = MakePipeline();
  if (!pipeline) GTEST_SKIP() << "no cascade";
  ThrowingSource<std::bad_alloc> src(10, 3);
  RunOptions o;
  o.newest_only = false;
  auto s = RunPipeline(
      &src, pipeline.get(), o, [](const FrameResult&) {}, nullptr);
  ASSERT_TRUE(s.has_value());
  ASSERT_TRUE(s->error.has_value());
  EXPECT_EQ(s->error->code, ErrorCode::kInternal);
  EXPECT_EQ(s->error->message, "reading the pair after pair 2: out of memory");
  EXPECT_EQ(s->frames, 3u);  // the pairs read before it were processed
}

// ... and on the pipeline thread (here from the sink: cv::Exception from a bad OpenCV call).
TEST(RunPipeline, OpenCvExceptionOnThePipelineThreadIsTheRunsError) {
  auto pipeline = MakePipeline();
  if (!pipeline) GTEST_SKIP() << "no cascade";
  FakeSource src(10, cv::Size(640, 480), 0);
  RunOptions o;
  o.newest_only = false;
  auto s = RunPipeline(
      &src, pipeline.get(), o,
      [](const FrameResult& r) {
        if (r.frame == 2) {
          cv::Mat a(2, 2, CV_8U), b(3, 3, CV_8U), c;
          cv::add(a, b, c);  // sizes differ: throws cv::Exception
        }
      },
      nullptr);
  ASSERT_TRUE(s.has_value());
  ASSERT_TRUE(s->error.has_value());
  EXPECT_EQ(s->error->code, ErrorCode::kInternal);
  EXPECT_EQ(s->error->message.rfind("pair 2: OpenCV error: ", 0), 0u) << s->error->message;
  EXPECT_EQ(s->error->message.find('\n'), std::string::npos) << "one line";
  EXPECT_EQ(s->frames, 3u);
  EXPECT_NE(FormatSummary(*s).find("3 frames"), std::string::npos);
}

// A sink that fails (stdout closed) ends the run with its error.
TEST(RunPipeline, FailingSinkEndsTheRun) {
  auto pipeline = MakePipeline();
  if (!pipeline) GTEST_SKIP() << "no cascade";
  FakeSource src(-1, cv::Size(640, 480), 0);
  RunOptions o;
  o.newest_only = false;
  int calls = 0;
  auto s = RunPipeline(
      &src, pipeline.get(), o,
      [&](const FrameResult&) -> Status {
        if (++calls == 2) return MakeError(ErrorCode::kIo, "stdout: Broken pipe");
        return OkStatus();
      },
      nullptr);
  ASSERT_TRUE(s.has_value());
  ASSERT_TRUE(s->error.has_value());
  EXPECT_EQ(s->error->message, "stdout: Broken pipe");
  EXPECT_EQ(calls, 2);
}

// Pairs a live source skipped (pairs_skipped) never reached `dropped`. Every
// reason is counted now and shown in the summary.
TEST(RunPipeline, DroppedCountsEveryReason) {
  auto pipeline = MakePipeline();
  if (!pipeline) GTEST_SKIP() << "no cascade";
  ThrowingSource<void> src(6, 4);  // pair 4 has no image
  src.stats_.pairs_skipped = 5;
  src.stats_.frames_dropped = 3;
  src.stats_.decode_failures = 2;
  src.stats_.wrong_size = 1;
  RunOptions o;
  o.newest_only = false;  // the run's queue drops nothing
  auto s = RunPipeline(
      &src, pipeline.get(), o, [](const FrameResult&) {}, nullptr);
  ASSERT_TRUE(s.has_value());
  EXPECT_FALSE(s->error.has_value());
  EXPECT_EQ(s->frames, 5u);
  EXPECT_EQ(s->drops.superseded, 5u);
  EXPECT_EQ(s->drops.camera, 3u);
  EXPECT_EQ(s->drops.decode, 2u);
  EXPECT_EQ(s->drops.wrong_size, 1u);
  EXPECT_EQ(s->drops.no_image, 1u);
  EXPECT_EQ(s->dropped, 12u);
  EXPECT_NE(
      FormatSummary(*s).find("12 dropped (superseded 5, camera 3, decode 2, size 1, no image 1)"),
      std::string::npos)
      << FormatSummary(*s);
}

}  // namespace
}  // namespace stereodist
