// Real-driver tests: the project's capture code against the kernel's vivid driver, inside a
// qemu VM booted from Debian's own kernel (tools/vivid/run_vivid_tests.sh).
//
// The same binary runs in two places. Inside the VM (STEREODIST_IN_VM set) the tests talk to
// /dev/video0 and /dev/video1 (two vivid webcams) and /dev/video2..5 (two vivid HDMI
// loopbacks, capture + output). On the host each test reports the result its twin had in the
// VM batch (the ctest fixture `vivid_vm_batch` boots the VM once for all of them): passed,
// failed with the VM's failure text, or skipped with the reason (no qemu, no kernel package).
#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <numeric>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <sstream>
#include <thread>

#include "stereodist/base/files.h"
#include "stereodist/base/logging.h"
#include "stereodist/capture/frame_decoder.h"
#include "stereodist/capture/live_source.h"
#include "stereodist/capture/v4l2_camera.h"
#include "stereodist/capture/v4l2_capture.h"
#include "stereodist/capture/v4l2_device.h"
#include "stereodist/io/session.h"
#include "test_process.h"
#include "test_util.h"

namespace stereodist {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

bool InVm() { return std::getenv("STEREODIST_IN_VM") != nullptr; }

fs::path ResultsDir() {
  if (const char* d = std::getenv("STEREODIST_VM_RESULTS")) return d;
  return fs::path(STEREODIST_BINARY_DIR) / "vivid" / "results";
}

std::string CurrentTestName() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  return std::string(info->test_suite_name()) + "." + info->name();
}

// What the VM batch said about one test.
struct HostReport {
  enum Kind { kPassed, kFailed, kSkipped } kind = kFailed;
  std::string message;
};

HostReport ReportFromVm(const std::string& test) {
  HostReport r;
  const fs::path dir = ResultsDir();
  std::error_code ec;
  if (fs::exists(dir / "skip_reason", ec)) {
    std::ifstream in(dir / "skip_reason");
    std::getline(in, r.message);
    r.kind = HostReport::kSkipped;
    r.message = "vivid VM not available here: " + r.message;
    return r;
  }
  const fs::path file = dir / "vivid_test.json";
  std::ifstream in(file);
  if (!in) {
    r.message = "no VM results at " + file.string() +
                " (run through ctest, whose fixture vivid_vm_batch boots the VM, or "
                "tools/vivid/run_vivid_tests.sh BUILD_DIR); see " +
                (dir / "console.log").string();
    return r;
  }
  json j;
  try {
    in >> j;
  } catch (const std::exception& e) {
    r.message = file.string() + ": unreadable: " + e.what();
    return r;
  }
  const auto dot = test.find('.');
  const std::string suite = test.substr(0, dot), name = test.substr(dot + 1);
  for (const auto& s : j["testsuites"]) {
    if (s["name"] != suite) continue;
    for (const auto& t : s["testsuite"]) {
      if (t["name"] != name) continue;
      if (t.contains("failures")) {
        for (const auto& f : t["failures"]) r.message += f["failure"].get<std::string>() + "\n";
        r.message += "(see " + (dir / "guest_output.log").string() + ")";
        return r;
      }
      if (t["result"] == "SKIPPED") {
        r.kind = HostReport::kSkipped;
        std::ifstream skips(dir / "skip_reasons.tsv");
        std::string line;
        while (std::getline(skips, line)) {
          if (line.rfind(test + "\t", 0) == 0) r.message = line.substr(test.size() + 1);
        }
        if (r.message.empty()) r.message = "skipped in the VM";
        return r;
      }
      r.kind = HostReport::kPassed;
      r.message = "passed in the vivid VM in " + t["time"].get<std::string>();
      return r;
    }
  }
  r.message = test + " did not run in the VM (crash or timeout?); see " +
              (dir / "guest_output.log").string();
  return r;
}

// First statement of every test: on the host, report the VM's verdict and return.
#define VIVID_TEST_BODY_IN_VM()                                      \
  do {                                                               \
    if (!InVm()) {                                                   \
      HostReport r = ReportFromVm(CurrentTestName());                \
      if (r.kind == HostReport::kSkipped) GTEST_SKIP() << r.message; \
      if (r.kind == HostReport::kFailed) FAIL() << r.message;        \
      SUCCEED() << r.message;                                        \
      return;                                                        \
    }                                                                \
  } while (0)

// A skip inside the VM, with its reason kept for the host report.
#define VIVID_SKIP(reason)                                          \
  do {                                                              \
    std::ofstream(ResultsDir() / "skip_reasons.tsv", std::ios::app) \
        << CurrentTestName() << "\t" << (reason) << "\n";           \
    GTEST_SKIP() << (reason);                                       \
  } while (0)

constexpr const char* kLeft = "/dev/video0";
constexpr const char* kRight = "/dev/video1";
constexpr double kVividFps = 25.0;  // fastest vivid rate at 640x480

// Appends one measurement to RESULTS/vivid_bench.json (read by tools/bench for the README).
void RecordBench(const std::string& key, const json& value) {
  const fs::path file = ResultsDir() / "vivid_bench.json";
  json all = json::object();
  if (std::ifstream in(file); in) {
    try {
      in >> all;
    } catch (...) {
      all = json::object();
    }
  }
  all[key] = value;
  std::ofstream(file) << all.dump(2) << "\n";
}

std::unique_ptr<V4l2Device> OpenControlHandle(const std::string& path) {
  auto d = V4l2Device::Open(path);
  EXPECT_TRUE(d) << d.error().message;
  return d ? std::move(*d) : nullptr;
}

// Sets a vivid control by its name through a handle of its own (controls belong to the
// device, not the file handle).
void SetVividControl(const std::string& path, const std::string& name, int64_t value) {
  auto dev = OpenControlHandle(path);
  ASSERT_TRUE(dev);
  auto ctl = dev->FindControl(name);
  ASSERT_TRUE(ctl) << path << " has no control " << name;
  Status s = dev->SetControl(ctl->id, value);
  ASSERT_TRUE(s) << s.error().message;
}

LiveOptions VividOptions() {
  LiveOptions o;
  o.left_device = kLeft;
  o.right_device = kRight;
  o.pixel_format = "auto";
  o.width = 640;
  o.height = 480;
  o.fps = kVividFps;
  o.frame_timeout_ms = 1000;
  o.reopen_backoff_min_ms = 100;
  o.reopen_backoff_max_ms = 800;
  o.controls.exposure = "leave";
  o.controls.white_balance = "leave";
  return o;
}

struct PairMeta {
  uint64_t pair_id;
  double skew_ms;
  int64_t left_ns, right_ns;
  uint64_t left_seq, right_seq;
  double latency_ms;  // CLOCK_MONOTONIC now minus the pair's later timestamp, at Next()
  double mean_gray;
};

// Takes pairs for `duration_ms` (or until `max_pairs`).
std::vector<PairMeta> Collect(FrameSource* src, int duration_ms, size_t max_pairs = 1u << 30,
                              const std::function<void(int64_t elapsed_ms)>& tick = {}) {
  std::vector<PairMeta> out;
  const auto t0 = std::chrono::steady_clock::now();
  for (;;) {
    const auto elapsed =
        std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::steady_clock::now() - t0)
            .count();
    if (elapsed >= duration_ms || out.size() >= max_pairs) break;
    if (tick) tick(elapsed);
    auto p = src->Next(100);
    if (!p) {
      EXPECT_EQ(p.error().code, ErrorCode::kTimeout) << p.error().message;
      if (p.error().code != ErrorCode::kTimeout) break;
      continue;
    }
    const int64_t now = MonotonicNowNs();
    PairMeta m{p->pair_id,
               p->skew_ms,
               p->left.timestamp_ns,
               p->right.timestamp_ns,
               p->left.sequence,
               p->right.sequence,
               (now - std::max(p->left.timestamp_ns, p->right.timestamp_ns)) / 1e6,
               cv::mean(p->left.gray)[0]};
    out.push_back(m);
  }
  return out;
}

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  return v[static_cast<size_t>(
      std::min<double>(v.size() - 1, std::floor(q * (v.size() - 1) + 0.5)))];
}

json Distribution(const std::vector<double>& v) {
  return {{"n", v.size()},
          {"min", Percentile(v, 0)},
          {"p50", Percentile(v, 0.5)},
          {"p90", Percentile(v, 0.9)},
          {"p99", Percentile(v, 0.99)},
          {"max", Percentile(v, 1)}};
}

double CpuSeconds() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_utime.tv_sec + ru.ru_stime.tv_sec +
         (ru.ru_utime.tv_usec + ru.ru_stime.tv_usec) / 1e6;
}

void ExpectAllWithinTolerance(const std::vector<PairMeta>& pairs, double tolerance_ms) {
  for (const auto& p : pairs) {
    ASSERT_LE(std::abs(p.skew_ms), tolerance_ms + 1e-9)
        << "pair " << p.pair_id << " mixes frames " << p.skew_ms << " ms apart";
    ASSERT_NEAR(p.skew_ms, (p.right_ns - p.left_ns) / 1e6, 1e-6);
  }
}

// ---------------------------------------------------------------------------------------------

TEST(Vivid, DevicesCommandListsTheCaptureNodes) {
  VIVID_TEST_BODY_IN_VM();
  auto r = testing::RunCommand(testing::StereodistBinary() + " devices --format json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  json j = json::parse(r.out);
  std::map<std::string, json> by_node;
  for (const auto& d : j) by_node[d["node"]] = d;
  ASSERT_TRUE(by_node.count(kLeft) && by_node.count(kRight)) << r.out.substr(0, 2000);
  EXPECT_EQ(by_node.count("/dev/video3"), 0u) << "an output node is not a capture device";
  const json& d = by_node[kLeft];
  EXPECT_EQ(d["driver"], "vivid");
  EXPECT_EQ(d["bus"], "platform:vivid-000");
  bool yuyv_640x480_25 = false;
  for (const auto& f : d["formats"]) {
    EXPECT_NE(f["fourcc"], "MJPG") << "vivid has no MJPEG";
    if (f["fourcc"] != "YUYV") continue;
    for (const auto& s : f["sizes"]) {
      if (s["width"] == 640 && s["height"] == 480) {
        for (double fps : s["fps"]) yuyv_640x480_25 |= std::abs(fps - 25.0) < 1e-6;
      }
    }
  }
  EXPECT_TRUE(yuyv_640x480_25);
  auto text = testing::RunCommand(testing::StereodistBinary() + " devices");
  ASSERT_EQ(text.exit_code, 0) << text.err;
  EXPECT_NE(text.out.find("/dev/video0: vivid (driver vivid, bus platform:vivid-000)"),
            std::string::npos)
      << text.out;
  EXPECT_NE(text.out.find("640x480 @ "), std::string::npos);
}

TEST(Vivid, OpenNegotiatesFormatAndRateAndReadsThemBack) {
  VIVID_TEST_BODY_IN_VM();
  CameraRequest req;
  req.device = kLeft;
  req.pixel_format = V4l2PixelFormat{V4L2_PIX_FMT_YUYV};
  req.width = 640;
  req.height = 480;
  req.fps = 30;  // more than vivid gives at this size
  auto cam = OpenCamera(req);
  ASSERT_TRUE(cam) << cam.error().message;
  EXPECT_EQ(cam->format.width, 640u);
  EXPECT_EQ(cam->format.height, 480u);
  EXPECT_EQ(cam->format.bytes_per_line, 1280u);
  EXPECT_GT(cam->fps, 0);
  EXPECT_LE(cam->fps, 30.0);
  EXPECT_EQ(cam->info.name, "vivid");
  EXPECT_EQ(cam->info.pixel_format, "YUYV");
  EXPECT_EQ(cam->info.fps, cam->fps);
  EXPECT_TRUE(cam->capture->monotonic());
  EXPECT_GE(cam->capture->buffer_count(), 3);
  cam->capture.reset();

  // S_PARM after S_FMT: vivid falls back to 5 fps on every S_FMT; the rate asked must stick.
  req.fps = 25;
  cam = OpenCamera(req);
  ASSERT_TRUE(cam) << cam.error().message;
  EXPECT_DOUBLE_EQ(cam->fps, 25.0);
  cam->capture.reset();

  // A size vivid does not have: the driver picks one, and we report what it gave.
  req.width = 800;
  req.height = 600;
  req.pixel_format = V4l2PixelFormat{V4L2_PIX_FMT_GREY};
  cam = OpenCamera(req);
  ASSERT_TRUE(cam) << cam.error().message;
  EXPECT_EQ(cam->info.pixel_format, "GREY");
  EXPECT_NE(cam->format.width * 1000 + cam->format.height, 800u * 1000 + 600u);
  EXPECT_EQ(cam->info.width, static_cast<int>(cam->format.width));
  cam->capture.reset();

  // The format missing: one line naming the device.
  req.pixel_format = V4l2PixelFormat{V4L2_PIX_FMT_MJPEG};
  cam = OpenCamera(req);
  ASSERT_FALSE(cam);
  EXPECT_EQ(cam.error().code, ErrorCode::kUnsupported);
  EXPECT_EQ(cam.error().message.rfind("/dev/video0: does not offer pixel format MJPG", 0), 0u)
      << cam.error().message;

  // pixel_format auto on two vivid cameras: no MJPEG, so YUYV.
  LiveOptions o = VividOptions();
  auto src = OpenLiveSource(o);
  ASSERT_TRUE(src) << src.error().message;
  EXPECT_EQ((*src)->Cameras()[0].pixel_format, "YUYV");
  EXPECT_EQ((*src)->Cameras()[1].pixel_format, "YUYV");
  EXPECT_EQ((*src)->Cameras()[1].bus, "platform:vivid-001");
  EXPECT_EQ((*src)->TimestampSource(), "end-of-frame");
  src->reset();

  o.pixel_format = "MJPG";
  src = OpenLiveSource(o);
  ASSERT_FALSE(src);
  EXPECT_EQ(src.error().code, ErrorCode::kUnsupported);
}

TEST(Vivid, NotACaptureDeviceAndBusyAreOneLineErrors) {
  VIVID_TEST_BODY_IN_VM();
  // /dev/video3 is the output node of the first loopback instance.
  LiveOptions o = VividOptions();
  o.right_device = "/dev/video3";
  auto src = OpenLiveSource(o);
  ASSERT_FALSE(src);
  EXPECT_EQ(src.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(src.error().message.find("/dev/video3"), std::string::npos);
  EXPECT_NE(src.error().message.find("not a capture device"), std::string::npos)
      << src.error().message;
  EXPECT_EQ(src.error().message.find('\n'), std::string::npos);

  // Another program streams from the left camera: S_FMT answers EBUSY.
  CameraRequest req;
  req.device = kLeft;
  req.pixel_format = V4l2PixelFormat{V4L2_PIX_FMT_YUYV};
  req.fps = 25;
  auto holder = OpenCamera(req);
  ASSERT_TRUE(holder) << holder.error().message;
  ASSERT_TRUE(holder->capture->Start());
  src = OpenLiveSource(VividOptions());
  ASSERT_FALSE(src);
  EXPECT_EQ(src.error().code, ErrorCode::kBusy) << src.error().message;
  EXPECT_EQ(src.error().message.rfind("/dev/video0: ", 0), 0u) << src.error().message;
  EXPECT_NE(src.error().message.find("another program"), std::string::npos);

  // The same through the command: exit code 2, one line on stderr.
  auto r = testing::RunCommand(testing::StereodistBinary() +
                               " record --left /dev/video0 --right /dev/video1 --max-frames 3 "
                               "--out /tmp/busy_rec");
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("/dev/video0"), std::string::npos) << r.err;
}

TEST(Vivid, StreamsBothCamerasWithKernelTimestampsAndPairsThem) {
  VIVID_TEST_BODY_IN_VM();
  LiveOptions o = VividOptions();
  auto src = OpenLiveSource(o);
  ASSERT_TRUE(src) << src.error().message;
  const double cpu0 = CpuSeconds();
  ASSERT_TRUE((*src)->Start());
  auto pairs = Collect(src->get(), 4000);
  const double cpu = CpuSeconds() - cpu0;
  auto live = (*src)->LiveDetails();
  (*src)->Stop();
  ASSERT_TRUE(live);
  const double tol = live->tolerance_ms;
  EXPECT_DOUBLE_EQ(tol, 20.0);  // half of 40 ms
  ASSERT_GE(pairs.size(), 50u) << "4 s at 25 fps (100 pairs), with room for a loaded host";
  ExpectAllWithinTolerance(pairs, tol);
  // Real kernel timestamps: CLOCK_MONOTONIC, close to now (vivid stamps the theoretical end
  // of frame, up to a frame ahead of the dequeue), increasing, 40 ms apart.
  std::vector<double> intervals, skews, latencies;
  for (size_t i = 0; i < pairs.size(); ++i) {
    EXPECT_LT(std::abs(pairs[i].latency_ms), 1000.0);
    skews.push_back(pairs[i].skew_ms);
    latencies.push_back(pairs[i].latency_ms);
    if (i == 0) continue;
    ASSERT_GT(pairs[i].left_ns, pairs[i - 1].left_ns);
    ASSERT_GT(pairs[i].left_seq, pairs[i - 1].left_seq);
    const uint64_t steps = pairs[i].left_seq - pairs[i - 1].left_seq;
    intervals.push_back((pairs[i].left_ns - pairs[i - 1].left_ns) / 1e6 / steps);
  }
  EXPECT_NEAR(Percentile(intervals, 0.5), 40.0, 2.0);
  EXPECT_GT(pairs.back().mean_gray, 10.0) << "vivid's colour bars, not a black frame";
  // Sequence numbers are rebased at stream start.
  EXPECT_LT(pairs.front().left_seq, 10u);
  RecordBench("skew_ms_vivid_2x640x480_25fps", Distribution(skews));
  RecordBench("latency_ms_at_next_vivid_eof_timestamps", Distribution(latencies));
  RecordBench("cpu_ms_per_pair_vivid_tcg",
              {{"pairs", pairs.size()}, {"cpu_ms_per_pair", 1000.0 * cpu / pairs.size()}});
  RecordBench("pairs_stats", {{"made", live->pairs_made},
                              {"delivered", live->pairs_delivered},
                              {"skipped", live->pairs_skipped},
                              {"unpartnered_left", live->cameras[0].unpartnered},
                              {"unpartnered_right", live->cameras[1].unpartnered},
                              {"sequence_gaps_left", live->cameras[0].sequence_gaps},
                              {"sequence_gaps_right", live->cameras[1].sequence_gaps}});
}

// Asked before Start(), the live source hands each right frame on undecoded (the YUYV
// bytes as dequeued); the consumer's decode gives the Y plane. A recording source keeps
// decoding (it stores a PNG of each frame's grey).
TEST(Vivid, DeferredRightFramesCarryTheYuyvBytes) {
  VIVID_TEST_BODY_IN_VM();
  LiveOptions rec = VividOptions();
  rec.keep_stored = true;
  auto recording = OpenLiveSource(rec);
  ASSERT_TRUE(recording) << recording.error().message;
  EXPECT_FALSE((*recording)->DeferRightDecoding());
  recording->reset();
  auto src = OpenLiveSource(VividOptions());
  ASSERT_TRUE(src) << src.error().message;
  ASSERT_TRUE((*src)->DeferRightDecoding());
  ASSERT_TRUE((*src)->Start());
  EXPECT_FALSE((*src)->DeferRightDecoding()) << "too late once started";
  int checked = 0;
  for (int i = 0; i < 200 && checked < 5; ++i) {
    auto pair = (*src)->Next(1000);
    if (!pair) continue;
    ASSERT_FALSE(pair->left.gray.empty());
    ASSERT_TRUE(pair->right.gray.empty());
    ASSERT_EQ(pair->right.deferred.kind, EncodedImage::Kind::kYuyv);
    EXPECT_EQ(pair->right.size(), pair->left.size());
    Frame right = std::move(pair->right);
    ASSERT_TRUE(DecodeDeferredInPlace(&right));
    ASSERT_EQ(right.gray.size(), pair->left.size());
    EXPECT_GT(cv::mean(right.gray)[0], 10.0) << "vivid's colour bars, not a black frame";
    ++checked;
  }
  (*src)->Stop();
  EXPECT_EQ(checked, 5);
}

// An exception on a capture thread called std::terminate. It now stops the
// source, and Next() returns it as one line naming the camera and the frame.
TEST(Vivid, CaptureThreadExceptionIsTheSourcesError) {
  VIVID_TEST_BODY_IN_VM();
  std::atomic<int> right_frames{0};
  LiveOptions options = VividOptions();
  options.on_frame = [&](int side, const Frame&) {
    if (side == 1 && ++right_frames == 10) {
      cv::Mat a(2, 2, CV_8U), b(3, 3, CV_8U), c;
      cv::add(a, b, c);  // throws cv::Exception
    }
  };
  auto src = OpenLiveSource(options);
  ASSERT_TRUE(src) << src.error().message;
  ASSERT_TRUE((*src)->Start());
  std::optional<Error> error;
  int pairs = 0;
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (!error && std::chrono::steady_clock::now() < end) {
    auto p = (*src)->Next(200);
    if (p) {
      ++pairs;
    } else if (p.error().code != ErrorCode::kTimeout) {
      error = p.error();
    }
  }
  (*src)->Stop();
  ASSERT_TRUE(error.has_value()) << "no error after " << pairs << " pairs";
  EXPECT_EQ(error->code, ErrorCode::kInternal);
  EXPECT_EQ(error->message.rfind(std::string("right camera ") + kRight + ": at frame ", 0), 0u)
      << error->message;
  EXPECT_NE(error->message.find("OpenCV error"), std::string::npos) << error->message;
  EXPECT_EQ(error->message.find('\n'), std::string::npos);
}

// LiveDetails() from another thread (metrics, watchdog) while Start() runs and
// while streaming: race-free (this test is what TSan watches; without it, it checks the flags).
TEST(Vivid, LiveStatsCanBeReadFromAnyThreadWhileStarting) {
  VIVID_TEST_BODY_IN_VM();
  auto src = OpenLiveSource(VividOptions());
  ASSERT_TRUE(src) << src.error().message;
  std::atomic<bool> done{false};
  std::atomic<int> reads{0};
  std::thread poller([&] {
    while (!done) {
      auto s = (*src)->LiveDetails();
      if (s) ++reads;
    }
  });
  ASSERT_TRUE((*src)->Start());
  auto pairs = Collect(src->get(), 1000);
  auto live = (*src)->LiveDetails();
  done = true;
  poller.join();
  (*src)->Stop();
  ASSERT_TRUE(live);
  EXPECT_TRUE(live->cameras[0].streaming);
  EXPECT_TRUE(live->cameras[1].streaming);
  EXPECT_GT(reads.load(), 0);
  EXPECT_GT(pairs.size(), 5u);
}

TEST(Vivid, StartOfExposureTimestampsAreRecognised) {
  VIVID_TEST_BODY_IN_VM();
  SetVividControl(kLeft, "timestamp_source", 1);
  SetVividControl(kRight, "timestamp_source", 1);
  auto src = OpenLiveSource(VividOptions());
  ASSERT_TRUE(src) << src.error().message;
  EXPECT_EQ((*src)->TimestampSource(), "start-of-exposure");
  ASSERT_TRUE((*src)->Start());
  auto pairs = Collect(src->get(), 2000);
  auto live = (*src)->LiveDetails();
  (*src)->Stop();
  src->reset();
  SetVividControl(kLeft, "timestamp_source", 0);
  SetVividControl(kRight, "timestamp_source", 0);
  ASSERT_GE(pairs.size(), 10u) << "2 s at 25 fps";
  std::vector<double> latencies;
  for (const auto& p : pairs) latencies.push_back(p.latency_ms);
  // Start of exposure lies in the past, unlike vivid's end-of-frame stamps.
  EXPECT_GT(Percentile(latencies, 0.5), 0.0);
  ASSERT_TRUE(live);
  EXPECT_GT(live->delivery_latency_mean_ms, 0.0);
  EXPECT_GE(live->delivery_latency_max_ms, live->delivery_latency_mean_ms);
  EXPECT_LT(live->delivery_latency_mean_ms, 1000.0);
  RecordBench("latency_ms_at_next_vivid_soe_timestamps", Distribution(latencies));
}

TEST(Vivid, DroppedBuffersNeverMakeMixedPairs) {
  VIVID_TEST_BODY_IN_VM();
  SetVividControl(kRight, "percentage_of_dropped_buffers", 30);
  auto src = OpenLiveSource(VividOptions());
  ASSERT_TRUE(src) << src.error().message;
  ASSERT_TRUE((*src)->Start());
  auto pairs = Collect(src->get(), 4000);
  auto live = (*src)->LiveDetails();
  (*src)->Stop();
  src->reset();
  SetVividControl(kRight, "percentage_of_dropped_buffers", 0);
  ASSERT_TRUE(live);
  ASSERT_GE(pairs.size(), 30u);
  ExpectAllWithinTolerance(pairs, live->tolerance_ms);
  // vivid counts the dropped buffers in its sequence numbers: real gaps, counted, and the
  // left frames of those instants had no partner.
  EXPECT_GT(live->cameras[1].sequence_gaps, 10u);
  EXPECT_GT(live->cameras[0].unpartnered, 10u);
  // Under TCG vivid's thread sometimes runs late and skips a frame on its own: few gaps left.
  EXPECT_LT(live->cameras[0].sequence_gaps * 4, live->cameras[1].sequence_gaps);
  std::vector<double> skews;
  for (const auto& p : pairs) skews.push_back(p.skew_ms);
  RecordBench("skew_ms_vivid_30pct_dropped_right", Distribution(skews));
  RecordBench("dropped_30pct_counts", {{"pairs", pairs.size()},
                                       {"gaps_right", live->cameras[1].sequence_gaps},
                                       {"unpartnered_left", live->cameras[0].unpartnered}});
}

TEST(Vivid, StreamonErrorIsAOneLineErrorAndTheNextStartWorks) {
  VIVID_TEST_BODY_IN_VM();
  SetVividControl(kLeft, "inject_vidioc_streamon_error", 1);
  auto src = OpenLiveSource(VividOptions());
  ASSERT_TRUE(src) << src.error().message;
  Status s = (*src)->Start();
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().message.rfind("/dev/video0: VIDIOC_STREAMON failed", 0), 0u)
      << s.error().message;
  EXPECT_EQ(s.error().message.find('\n'), std::string::npos);
  src->reset();
  // The injection is one-shot: a new source streams.
  src = OpenLiveSource(VividOptions());
  ASSERT_TRUE(src) << src.error().message;
  ASSERT_TRUE((*src)->Start());
  auto pairs = Collect(src->get(), 1500);
  EXPECT_GE(pairs.size(), 15u);
}

// Runs a live source for `total_ms`, calling `inject` once at `at_ms`; returns the pairs.
struct FaultRun {
  std::vector<PairMeta> pairs;
  LiveStats stats;
  std::string log;
  bool log_captured = false;  // false with STEREODIST_VIVID_DEBUG (logs went to the console)
  int64_t inject_ns = 0;
};

FaultRun RunWithFault(int total_ms, int at_ms, const std::function<void()>& inject,
                      const LiveOptions& o = VividOptions()) {
  FaultRun run;
  auto src = OpenLiveSource(o);
  EXPECT_TRUE(src) << src.error().message;
  if (!src) return run;
  // STEREODIST_VIVID_DEBUG: leave stderr alone (debug logs reach the guest log as they come).
  const bool capture = std::getenv("STEREODIST_VIVID_DEBUG") == nullptr;
  if (capture) ::testing::internal::CaptureStderr();
  run.log_captured = capture;
  EXPECT_TRUE((*src)->Start());
  bool injected = false;
  run.pairs = Collect(src->get(), total_ms, 1u << 30, [&](int64_t elapsed) {
    if (!injected && elapsed >= at_ms) {
      injected = true;
      run.inject_ns = MonotonicNowNs();
      inject();
    }
  });
  run.stats = *(*src)->LiveDetails();
  (*src)->Stop();
  if (capture) run.log = ::testing::internal::GetCapturedStderr();
  return run;
}

// Checks how often `needle` was logged (when the log was captured).
// (The switch is gtest's own guard against a dangling else; more text may be streamed in.)
#define EXPECT_LOGGED(run, needle, times) \
  switch (0)                              \
  case 0:                                 \
  default:                                \
    if (!(run).log_captured) {            \
    } else                                \
      EXPECT_EQ(Count((run).log, needle), size_t{times}) << (run).log

size_t Count(const std::string& haystack, const std::string& needle) {
  size_t n = 0;
  for (size_t p = haystack.find(needle); p != std::string::npos; p = haystack.find(needle, p + 1)) {
    ++n;
  }
  return n;
}

// Pairs delivered at least `after_ms` after the injection.
size_t PairsAfter(const FaultRun& run, double after_ms) {
  size_t n = 0;
  for (const auto& p : run.pairs) n += (p.left_ns - run.inject_ns) / 1e6 > after_ms;
  return n;
}

TEST(Vivid, FatalStreamingErrorIsReportedOnceAndCaptureResumes) {
  VIVID_TEST_BODY_IN_VM();
  auto run =
      RunWithFault(6000, 1500, [] { SetVividControl(kLeft, "inject_fatal_streaming_error", 1); });
  ExpectAllWithinTolerance(run.pairs, run.stats.tolerance_ms);
  EXPECT_EQ(run.stats.cameras[0].faults, 1u) << run.log;
  EXPECT_EQ(run.stats.cameras[0].reopens, 1u) << run.log;
  EXPECT_EQ(run.stats.cameras[1].faults, 0u) << run.log;
  EXPECT_LOGGED(run, "measurement paused", 1);
  EXPECT_NE(run.log.find("/dev/video0"), std::string::npos);
  EXPECT_NE(run.log.find("streaming again"), std::string::npos) << run.log;
  // Pairs resume by themselves: >= 25 pairs in the last 3 s (75 at 25 fps; TCG on a busy host
  // delivers fewer).
  EXPECT_GE(PairsAfter(run, 1500), 25u) << run.log;
}

TEST(Vivid, DisconnectedCameraIsReopenedWhenItIsBack) {
  VIVID_TEST_BODY_IN_VM();
  // vivid's "disconnect" unregisters the node like an unplug (ioctls fail with ENODEV); it
  // comes back once every handle is closed, as a replugged USB camera does.
  auto run = RunWithFault(6000, 1500, [] { SetVividControl(kRight, "disconnect", 1); });
  ExpectAllWithinTolerance(run.pairs, run.stats.tolerance_ms);
  EXPECT_EQ(run.stats.cameras[1].faults, 1u) << run.log;
  EXPECT_GE(run.stats.cameras[1].reopens, 1u) << run.log;
  EXPECT_EQ(run.stats.cameras[0].faults, 0u) << run.log;
  EXPECT_LOGGED(run, "measurement paused", 1);
  EXPECT_GE(PairsAfter(run, 1500), 25u) << run.log;
}

TEST(Vivid, StalledCameraIsDetectedAndResumes) {
  VIVID_TEST_BODY_IN_VM();
  // 100 % dropped buffers: the right camera streams but delivers nothing for 2.5 s.
  std::thread restore;
  std::atomic<int64_t> stall_from_ns{0}, stall_until_ns{0};
  auto run = RunWithFault(7000, 1000, [&] {
    SetVividControl(kRight, "percentage_of_dropped_buffers", 100);
    stall_from_ns = MonotonicNowNs();
    restore = std::thread([&] {
      std::this_thread::sleep_for(std::chrono::milliseconds(2500));
      stall_until_ns = MonotonicNowNs();
      SetVividControl(kRight, "percentage_of_dropped_buffers", 0);
    });
  });
  if (restore.joinable()) restore.join();
  ExpectAllWithinTolerance(run.pairs, run.stats.tolerance_ms);
  EXPECT_GE(run.stats.cameras[1].faults, 1u) << run.log;
  EXPECT_LOGGED(run, "stalled", 1) << "reported once per episode\n";
  // No pair during the silent stretch: frames already filled when the control was set may
  // still come (vivid stamps them up to a frame ahead), nothing after that.
  const int64_t margin_ns = 200'000'000;
  for (const auto& p : run.pairs) {
    EXPECT_FALSE(p.left_ns > stall_from_ns + margin_ns && p.left_ns < stall_until_ns)
        << "pair at +" << (p.left_ns - stall_from_ns) / 1e6 << " ms into the stall";
  }
  EXPECT_GE(PairsAfter(run, 3500), 25u) << run.log;
}

TEST(Vivid, TimestampJumpOnOneCameraNeverMixesAndPairingRecovers) {
  VIVID_TEST_BODY_IN_VM();
  // vivid's wrap_timestamp "32 Bit" moves a stream's timestamps to just before the 32-bit
  // seconds wrap (decades ahead of CLOCK_MONOTONIC) from its next stream start. With it on the
  // right camera nothing may pair; the source says so once and restarts both streams until the
  // clocks agree again (here: once the control is cleared).
  SetVividControl(kRight, "wrap_timestamp", 2);
  FaultRun run = RunWithFault(7000, 2500, [] { SetVividControl(kRight, "wrap_timestamp", 0); });
  SetVividControl(kRight, "wrap_timestamp", 0);
  ExpectAllWithinTolerance(run.pairs, run.stats.tolerance_ms);
  for (const auto& p : run.pairs) {
    EXPECT_LT(std::abs(p.right_ns - MonotonicNowNs()) / 1e9, 60.0) << "a pair with a wrapped frame";
  }
  EXPECT_GE(run.stats.pairing_restarts, 1u) << run.log;
  EXPECT_LOGGED(run, "no pair within", 1) << "reported once\n";
  EXPECT_GT(run.stats.cameras[0].unpartnered + run.stats.cameras[1].unpartnered, 20u);
  EXPECT_GE(PairsAfter(run, 1500), 25u) << run.log;
  RecordBench("wrap_timestamp_run", {{"pairs", run.pairs.size()},
                                     {"pairing_restarts", run.stats.pairing_restarts},
                                     {"unpartnered_left", run.stats.cameras[0].unpartnered},
                                     {"unpartnered_right", run.stats.cameras[1].unpartnered}});
}

TEST(Vivid, BothCamerasRemovedAndRestoredRecover) {
  VIVID_TEST_BODY_IN_VM();
  // Unbinding the vivid platform device removes every vivid node (both cameras unplugged);
  // binding it again brings them back as new devices.
  const std::string drv = "/sys/bus/platform/drivers/vivid";
  if (!fs::exists(drv + "/vivid.0")) VIVID_SKIP("no " + drv + "/vivid.0 to unbind");
  std::thread rebind;
  auto run = RunWithFault(9000, 1500, [&] {
    std::ofstream(drv + "/unbind") << "vivid.0";
    rebind = std::thread([drv] {
      std::this_thread::sleep_for(std::chrono::milliseconds(1500));
      std::ofstream(drv + "/bind") << "vivid.0";
    });
  });
  if (rebind.joinable()) rebind.join();
  ExpectAllWithinTolerance(run.pairs, run.stats.tolerance_ms);
  EXPECT_EQ(run.stats.cameras[0].faults, 1u) << run.log;
  EXPECT_EQ(run.stats.cameras[1].faults, 1u) << run.log;
  EXPECT_GE(run.stats.cameras[0].reopens, 1u) << run.log;
  EXPECT_GE(run.stats.cameras[1].reopens, 1u) << run.log;
  EXPECT_LOGGED(run, "measurement paused", 2);
  EXPECT_GE(PairsAfter(run, 5000), 25u) << run.log;
  // The fresh devices have default controls: vivid's rate after S_FMT is 5 fps unless S_PARM
  // sets it, so 25 fps pairs after recovery show S_PARM was applied again.
  std::vector<double> intervals;
  for (size_t i = 1; i < run.pairs.size(); ++i) {
    if ((run.pairs[i - 1].left_ns - run.inject_ns) / 1e6 > 5000) {
      intervals.push_back((run.pairs[i].left_ns - run.pairs[i - 1].left_ns) / 1e6);
    }
  }
  EXPECT_NEAR(Percentile(intervals, 0.5), 40.0, 2.0);
}

TEST(Vivid, RecordCommandWritesASessionFromTheCameras) {
  VIVID_TEST_BODY_IN_VM();
  const fs::path out = "/tmp/vivid_record";
  fs::remove_all(out);
  auto r = testing::RunCommand(testing::StereodistBinary() +
                               " record --left /dev/video0 --right /dev/video1 --max-frames 20 "
                               "--out " +
                               out.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto session = ReadSession(out);
  ASSERT_TRUE(session) << session.error().message;
  const Manifest& m = session->manifest;
  EXPECT_EQ(m.timestamp_source, "end-of-frame");
  for (const auto& cam : m.cameras) {
    EXPECT_EQ(cam.name, "vivid");
    EXPECT_EQ(cam.pixel_format, "YUYV");
    EXPECT_EQ(cam.width, 640);
    EXPECT_EQ(cam.height, 480);
    EXPECT_GT(cam.fps, 0.0);
  }
  EXPECT_EQ(m.cameras[0].device, "/dev/video0");
  EXPECT_EQ(m.cameras[1].bus, "platform:vivid-001");
  ASSERT_EQ(session->entries.size(), 20u);
  for (const auto& e : session->entries) {
    const double skew_ms = (e.cams[1].timestamp_ns - e.cams[0].timestamp_ns) / 1e6;
    EXPECT_LE(std::abs(skew_ms), 1000.0 / m.cameras[0].fps / 2 + 1e-6);
    cv::Mat img = cv::imread((out / e.cams[0].file).string(), cv::IMREAD_UNCHANGED);
    ASSERT_FALSE(img.empty()) << e.cams[0].file;
    EXPECT_EQ(img.cols, 640);
  }
}

// Plays one fixed grey image into a vivid HDMI output node (mmap buffers re-queued as they come
// back), so the looped capture node of the same instance delivers it. Test-only helper.
class OutputPlayer {
 public:
  static std::unique_ptr<OutputPlayer> Start(const std::string& node, const cv::Mat& gray,
                                             std::string* error) {
    std::unique_ptr<OutputPlayer> p(new OutputPlayer);
    p->node_ = node;
    p->fd_ = ::open(node.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
    if (p->fd_ < 0) return Fail(error, node + ": open failed");
    if (!SetFirstDvTimings(p->fd_)) return Fail(error, node + ": cannot set DV timings");
    v4l2_format fmt{};
    fmt.type = V4L2_BUF_TYPE_VIDEO_OUTPUT;
    fmt.fmt.pix.width = gray.cols;
    fmt.fmt.pix.height = gray.rows;
    fmt.fmt.pix.pixelformat = V4L2_PIX_FMT_YUYV;
    fmt.fmt.pix.field = V4L2_FIELD_NONE;
    if (Xioctl(p->fd_, VIDIOC_S_FMT, &fmt) != 0) return Fail(error, node + ": S_FMT failed");
    if (static_cast<int>(fmt.fmt.pix.width) != gray.cols ||
        static_cast<int>(fmt.fmt.pix.height) != gray.rows) {
      return Fail(error, node + ": output is " + std::to_string(fmt.fmt.pix.width) + "x" +
                             std::to_string(fmt.fmt.pix.height));
    }
    v4l2_requestbuffers req{};
    req.count = 3;
    req.type = V4L2_BUF_TYPE_VIDEO_OUTPUT;
    req.memory = V4L2_MEMORY_MMAP;
    if (Xioctl(p->fd_, VIDIOC_REQBUFS, &req) != 0) return Fail(error, node + ": REQBUFS failed");
    for (uint32_t i = 0; i < req.count; ++i) {
      v4l2_buffer buf{};
      buf.index = i;
      buf.type = V4L2_BUF_TYPE_VIDEO_OUTPUT;
      buf.memory = V4L2_MEMORY_MMAP;
      if (Xioctl(p->fd_, VIDIOC_QUERYBUF, &buf) != 0) return Fail(error, node + ": QUERYBUF");
      void* m =
          ::mmap(nullptr, buf.length, PROT_READ | PROT_WRITE, MAP_SHARED, p->fd_, buf.m.offset);
      if (m == MAP_FAILED) return Fail(error, node + ": mmap failed");
      p->maps_.push_back({m, buf.length});
      auto* dst = static_cast<uint8_t*>(m);
      for (int y = 0; y < gray.rows; ++y) {
        uint8_t* row = dst + static_cast<size_t>(y) * fmt.fmt.pix.bytesperline;
        for (int x = 0; x < gray.cols; ++x) {
          row[2 * x] = gray.at<uint8_t>(y, x);
          row[2 * x + 1] = 128;  // neutral chroma
        }
      }
      buf.bytesused = fmt.fmt.pix.sizeimage;
      buf.field = V4L2_FIELD_NONE;
      if (Xioctl(p->fd_, VIDIOC_QBUF, &buf) != 0) return Fail(error, node + ": QBUF failed");
    }
    int type = V4L2_BUF_TYPE_VIDEO_OUTPUT;
    if (Xioctl(p->fd_, VIDIOC_STREAMON, &type) != 0) return Fail(error, node + ": STREAMON");
    p->thread_ = std::thread([raw = p.get()] { raw->Loop(); });
    return p;
  }

  ~OutputPlayer() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
    if (fd_ >= 0) {
      int type = V4L2_BUF_TYPE_VIDEO_OUTPUT;
      Xioctl(fd_, VIDIOC_STREAMOFF, &type);
    }
    for (auto& [m, len] : maps_) ::munmap(m, len);
    if (fd_ >= 0) ::close(fd_);
  }

  uint64_t frames_played() const { return played_; }

  // Sets the first DV timings the node offers (vivid: 640x480p59.94).
  static bool SetFirstDvTimings(int fd) {
    v4l2_enum_dv_timings e{};
    e.index = 0;
    if (Xioctl(fd, VIDIOC_ENUM_DV_TIMINGS, &e) != 0) return false;
    return Xioctl(fd, VIDIOC_S_DV_TIMINGS, &e.timings) == 0;
  }

 private:
  static int Xioctl(int fd, unsigned long req, void* arg) {
    int r;
    do {
      r = ::ioctl(fd, req, arg);
    } while (r < 0 && errno == EINTR);
    return r;
  }
  static std::unique_ptr<OutputPlayer> Fail(std::string* error, const std::string& what) {
    *error = what + " (" + std::strerror(errno) + ")";
    return nullptr;
  }
  void Loop() {
    while (!stop_) {
      pollfd pfd{fd_, POLLOUT, 0};
      if (::poll(&pfd, 1, 100) <= 0) continue;
      v4l2_buffer buf{};
      buf.type = V4L2_BUF_TYPE_VIDEO_OUTPUT;
      buf.memory = V4L2_MEMORY_MMAP;
      if (Xioctl(fd_, VIDIOC_DQBUF, &buf) != 0) continue;
      buf.bytesused = buf.length;
      buf.field = V4L2_FIELD_NONE;
      Xioctl(fd_, VIDIOC_QBUF, &buf);
      ++played_;
    }
  }
  OutputPlayer() = default;
  std::string node_;
  int fd_ = -1;
  std::vector<std::pair<void*, size_t>> maps_;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  std::atomic<uint64_t> played_{0};
};

// The faces of `stereodist run --format jsonl` lines: (skew_ms, depth_m of each face).
struct RunLine {
  double skew_ms = 0;
  std::vector<double> depths_m;
};
std::vector<RunLine> ParseRunLines(const std::string& out) {
  std::vector<RunLine> lines;
  std::istringstream in(out);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] != '{') continue;
    json j = json::parse(line, nullptr, false);
    if (j.is_discarded() || j.contains("event")) continue;  // sync's status lines are not pairs
    RunLine r;
    r.skew_ms = j.value("skew_ms", 0.0);
    for (const auto& f : j["faces"]) r.depths_m.push_back(f["depth_m"].get<double>());
    lines.push_back(r);
  }
  return lines;
}

TEST(Vivid, HdmiLoopbackFaceDistanceThroughTheFullPipeline) {
  VIVID_TEST_BODY_IN_VM();
  // A synthetic stereo pair (face at a known distance, exact calibration) rendered on the host
  // by run_vivid_tests.sh, played into the output nodes of two vivid HDMI loopback instances,
  // captured back through real V4L2 capture and measured by `stereodist run`.
  const fs::path session = ResultsDir() / "loopback_session";
  if (!fs::exists(session / "manifest.json")) {
    VIVID_SKIP("no synthetic session at " + session.string() +
               " (stereodist-synth was not built when the batch ran)");
  }
  auto gt = ReadSession(session);
  ASSERT_TRUE(gt) << gt.error().message;
  ASSERT_FALSE(gt->entries.empty());
  ASSERT_TRUE(gt->ground_truth.count(0));
  const double truth_m = gt->ground_truth.at(0).front().depth_m;
  cv::Mat left = cv::imread((session / gt->entries[0].cams[0].file).string(), cv::IMREAD_GRAYSCALE);
  cv::Mat right =
      cv::imread((session / gt->entries[0].cams[1].file).string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(left.empty());
  ASSERT_FALSE(right.empty());

  // Capture nodes /dev/video2 and /dev/video4, output nodes /dev/video3 and /dev/video5.
  for (const char* cap : {"/dev/video2", "/dev/video4"}) {
    int fd = ::open(cap, O_RDWR | O_NONBLOCK);
    ASSERT_GE(fd, 0) << cap;
    EXPECT_TRUE(OutputPlayer::SetFirstDvTimings(fd)) << cap;
    ::close(fd);
    SetVividControl(cap, "loop_video", 1);
    SetVividControl(cap, "osd_text_mode", 2);  // no text overlay on the looped frames
  }
  std::string err;
  auto play_left = OutputPlayer::Start("/dev/video3", left, &err);
  ASSERT_TRUE(play_left) << err;
  auto play_right = OutputPlayer::Start("/dev/video5", right, &err);
  ASSERT_TRUE(play_right) << err;
  std::this_thread::sleep_for(std::chrono::milliseconds(300));

  const std::string calib = (session / "calibration.yaml").string();
  auto live = testing::RunCommand(testing::StereodistBinary() +
                                  " run --left /dev/video2 --right /dev/video4 --calib " + calib +
                                  " --format jsonl --max-frames 4");
  EXPECT_GT(play_left->frames_played(), 10u);
  play_left.reset();
  play_right.reset();
  ASSERT_EQ(live.exit_code, 0) << live.err;
  auto replay = testing::RunCommand(testing::StereodistBinary() + " run --replay " +
                                    session.string() + " --format jsonl");
  ASSERT_EQ(replay.exit_code, 0) << replay.err;
  auto live_lines = ParseRunLines(live.out);
  auto replay_lines = ParseRunLines(replay.out);
  ASSERT_EQ(replay_lines.size(), 1u) << replay.out;
  ASSERT_EQ(replay_lines[0].depths_m.size(), 1u) << replay.out;
  // The pipeline takes the newest pair and skips what came while it was busy (about 1 s per
  // pair under TCG), so fewer than 4 lines may come out; each shows the face.
  ASSERT_GE(live_lines.size(), 2u) << live.out << live.err;
  ASSERT_LE(live_lines.size(), 4u) << live.out;
  size_t with_face = 0;
  for (const auto& l : live_lines) {
    // 59.94 fps HDMI timings: pairs within half a frame, 8.34 ms.
    EXPECT_LE(std::abs(l.skew_ms), 1000.0 / 59.94 / 2 + 1e-3);
    if (l.depths_m.empty()) continue;
    ++with_face;
    ASSERT_EQ(l.depths_m.size(), 1u) << live.out;
    // The ground truth within 2 %.
    EXPECT_NEAR(l.depths_m[0], truth_m, 0.02 * truth_m) << live.out;
  }
  EXPECT_EQ(with_face, live_lines.size()) << live.out << live.err;
  // Through the loopback the pixels are the replayed ones: the first line (no tracking history
  // yet, like the one-pair replay) gives the replay's distance to 0.5 mm.
  if (!live_lines.empty() && !live_lines[0].depths_m.empty()) {
    EXPECT_NEAR(live_lines[0].depths_m[0], replay_lines[0].depths_m[0], 0.0005) << live.out;
  }
  RecordBench("loopback_face_depth_m", {{"truth", truth_m},
                                        {"replay", replay_lines[0].depths_m[0]},
                                        {"live_lines", live_lines.size()},
                                        {"with_face", with_face}});
}

}  // namespace
}  // namespace stereodist

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  stereodist::InitLogging(std::getenv("STEREODIST_VIVID_DEBUG") ? "debug"
                          : std::getenv("STEREODIST_IN_VM")     ? "info"
                                                                : "warn");
  return RUN_ALL_TESTS();
}
