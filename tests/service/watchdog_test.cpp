// The systemd watchdog is fed by the pipeline thread: it stops when the pipeline is stalled on
// purpose (a sink that blocks) while STATUS= goes on, and goes on while the pipeline is merely
// idle (no pairs: a camera unplugged). Real RunPipeline, real datagram NOTIFY_SOCKET.
#include <gtest/gtest.h>
#include <stdlib.h>

#include <condition_variable>
#include <opencv2/imgproc.hpp>

#include "ideal_rig.h"
#include "service/service_test_util.h"
#include "stereodist/pipeline/runner.h"
#include "stereodist/service/service.h"
#include "test_process.h"
#include "test_util.h"

namespace stereodist::service {
namespace {

using std::chrono::milliseconds;
using stereodist::testing::NotifySocket;

StereoCalibration Calibration() { return stereodist::testing::IdealRig(cv::Size(320, 240), 300); }

// Textured pairs every 20 ms while `delivering`, nothing (timeouts) otherwise.
class PacedSource : public FrameSource {
 public:
  PacedSource() {
    img_.create(240, 320, CV_8U);
    cv::randu(img_, 0, 255);
  }
  Status Start() override { return OkStatus(); }
  Result<StereoFrame> Next(int timeout_ms) override {
    if (stopped_) return MakeError(ErrorCode::kCancelled, "stopped");
    std::this_thread::sleep_for(milliseconds(std::min(20, timeout_ms)));
    if (!delivering) return MakeError(ErrorCode::kTimeout, "no pair");
    StereoFrame f;
    f.pair_id = next_++;
    f.timestamp_ns = static_cast<int64_t>(f.pair_id) * 20'000'000;
    f.left.gray = img_;
    f.right.gray = img_;
    f.left.timestamp_ns = f.right.timestamp_ns = f.timestamp_ns;
    return f;
  }
  void Stop() override { stopped_ = true; }
  std::array<CameraInfo, 2> Cameras() const override { return {}; }
  SourceStats Stats() const override { return {}; }
  std::string Describe() const override { return "paced"; }
  std::atomic<bool> delivering{true};

 private:
  cv::Mat img_;
  uint64_t next_ = 0;
  std::atomic<bool> stopped_{false};
};

size_t CountIn(const std::vector<NotifySocket::Message>& ms,
               std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  size_t n = 0;
  for (const auto& m : ms) n += m.at >= a && m.at < b;
  return n;
}

TEST(Watchdog, FedByThePipelineThreadStopsWhenStalledGoesOnWhenIdle) {
  // Every interval of the test is this many times its native length: under an emulator a pair
  // takes longer than the native ping interval, so the pings would follow the pairs instead.
  const int f = stereodist::testing::TimeFactor();
  const auto ms = [f](int n) { return milliseconds(n * f); };
  const auto dir = stereodist::testing::TempDir("watchdog");
  NotifySocket sock(dir / "notify.sock");
  ASSERT_TRUE(sock.ok());
  ::setenv("NOTIFY_SOCKET", sock.path().c_str(), 1);
  const std::string watchdog_usec = std::to_string(200000 * f);
  ::setenv("WATCHDOG_USEC", watchdog_usec.c_str(), 1);  // ping at most every 100 ms (times f)
  ::unsetenv("WATCHDOG_PID");
  ServiceOptions so;
  so.status_interval_s = 0.2 * f;
  auto service = Service::Create(so);
  ASSERT_TRUE(service) << service.error().message;
  ASSERT_EQ((*service)->notifier().watchdog_usec(), 200000u * f);

  auto pipeline = FacePipeline::Create(Calibration(), PipelineOptions{});
  ASSERT_TRUE(pipeline) << pipeline.error().message;
  PacedSource source;
  std::mutex mutex;
  std::condition_variable cv;
  bool stall = false;
  RunOptions ro;
  ro.on_idle = [&] { (*service)->OnIdle(); };
  StopEvent stop;
  (*service)->Start(&source, stop.fd());
  std::thread run([&] {
    auto summary = RunPipeline(
        &source, pipeline->get(), ro,
        [&](const FrameResult& r) {
          (*service)->OnPair(r, "");
          std::unique_lock lock(mutex);
          cv.wait(lock, [&] { return !stall; });  // the stall, on the pipeline thread
        },
        &stop);
    EXPECT_TRUE(summary);
  });
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  std::this_thread::sleep_for(ms(800));  // processing
  const auto t1 = Clock::now();
  {
    std::lock_guard lock(mutex);
    stall = true;
  }
  std::this_thread::sleep_for(ms(1000));  // stalled
  const auto t2 = Clock::now();
  {
    std::lock_guard lock(mutex);
    stall = false;
  }
  cv.notify_all();
  source.delivering = false;  // idle: no pairs come
  std::this_thread::sleep_for(ms(800));
  const auto t3 = Clock::now();
  stop.Signal();
  run.join();
  (*service)->Stop();
  // sd_notify() reads NOTIFY_SOCKET at every call: only now may it go.
  ::unsetenv("NOTIFY_SOCKET");
  ::unsetenv("WATCHDOG_USEC");

  const auto pings = sock.With("WATCHDOG=1");
  const auto status = sock.With("STATUS=");
  // Processing: one ping per ~100 ms (half the watchdog interval), never faster.
  EXPECT_GE(CountIn(pings, t0, t1), 5u);
  EXPECT_LE(CountIn(pings, t0, t1), 9u);
  for (size_t i = 1; i < pings.size(); ++i) {
    // Sender-side limit 100 ms; the receiving thread stamps arrival with some jitter.
    EXPECT_GE(std::chrono::duration<double>(pings[i].at - pings[i - 1].at).count(), 0.08 * f);
  }
  // Stalled: silence after the pair in progress (allow 150 ms for it), STATUS= goes on.
  EXPECT_EQ(CountIn(pings, t1 + ms(150), t2), 0u);
  EXPECT_GE(CountIn(status, t1, t2), 3u);
  // Idle (no pairs, the thread alive): the watchdog is fed.
  EXPECT_GE(CountIn(pings, t2 + ms(150), t3), 4u);
  EXPECT_EQ(sock.With("STOPPING=1").size(), 1u);
}

}  // namespace
}  // namespace stereodist::service
