// Capture benchmark: CPU cost per frame pair of what the capture threads do (copy or decode out
// of the driver buffer, keep the bytes to store, pair by timestamp), on synthetic 640x480
// buffers; with --left/--right, the same measured on real cameras (CPU per pair, pairing skew,
// latency from capture timestamp to delivery); with --vivid-results, the numbers the vivid VM
// tests recorded. Prints numbers; asserts nothing.
#include <sys/resource.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>
#include <vector>

#include "bench_util.h"
#include "stereodist/base/files.h"
#include "stereodist/base/logging.h"
#include "stereodist/base/quantiles.h"
#include "stereodist/capture/frame_decoder.h"
#include "stereodist/capture/live_source.h"
#include "stereodist/capture/pairer.h"

namespace sd = stereodist;

namespace {

using sd::bench::ThreadCpuMs;

double ProcessCpuMs() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return (ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) * 1e3 +
         (ru.ru_utime.tv_usec + ru.ru_stime.tv_usec) / 1e3;
}

void PrintDist(const char* what, const std::vector<double>& v) {
  std::printf("%-44s n=%zu min %.2f p50 %.2f p90 %.2f p99 %.2f max %.2f\n", what, v.size(),
              sd::Quantile(v, 0), sd::Quantile(v, 0.5), sd::Quantile(v, 0.9), sd::Quantile(v, 0.99),
              sd::Quantile(v, 1));
}

// A camera-like test image: gradients, texture and edges (JPEG size realistic).
cv::Mat SceneImage(int w, int h, uint32_t seed) {
  cv::Mat img(h, w, CV_8UC1);
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0, 4);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      double v = 90 + 60 * std::sin(x * 0.05) * std::cos(y * 0.03) + ((x / 40 + y / 40) % 2) * 40;
      img.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(v + noise(rng));
    }
  }
  return img;
}

// Capture-thread work per pair on synthetic buffers, single thread (both cameras' share).
void SyntheticBench(int pairs) {
  const int w = 640, h = 480;
  cv::Mat gray = SceneImage(w, h, 1);
  std::vector<uint8_t> yuyv(static_cast<size_t>(w) * h * 2);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      yuyv[(y * w + x) * 2] = gray.at<uint8_t>(y, x);
      yuyv[(y * w + x) * 2 + 1] = 128;
    }
  }
  std::vector<uint8_t> jpeg;
  cv::Mat bgr;
  cv::cvtColor(gray, bgr, cv::COLOR_GRAY2BGR);
  cv::imencode(".jpg", bgr, jpeg, {cv::IMWRITE_JPEG_QUALITY, 85});
  sd::V4l2DeviceFormat fy;
  fy.pixel_format.fourcc = V4L2_PIX_FMT_YUYV;
  fy.width = w;
  fy.height = h;
  fy.bytes_per_line = w * 2;
  sd::V4l2DeviceFormat fm = fy;
  fm.pixel_format.fourcc = V4L2_PIX_FMT_MJPEG;
  fm.bytes_per_line = 0;

  struct Case {
    const char* name;
    const sd::V4l2DeviceFormat* fmt;
    const std::vector<uint8_t>* data;
    bool keep_stored;
  };
  const Case cases[] = {{"YUYV 640x480 -> gray", &fy, &yuyv, false},
                        {"YUYV 640x480 -> gray + PNG to record", &fy, &yuyv, true},
                        {"MJPEG 640x480 (q85) -> gray", &fm, &jpeg, false},
                        {"MJPEG 640x480 (q85) -> gray + kept bytes", &fm, &jpeg, true}};
  std::printf("capture work per pair (2 frames), one thread, synthetic 640x480 buffers:\n");
  std::printf("  MJPEG frame size %zu bytes\n", jpeg.size());
  for (const Case& c : cases) {
    sd::PairerOptions po;
    po.nominal_period_ms = 1000.0 / 30;
    po.tolerance_ms = po.nominal_period_ms / 2;
    sd::Pairer pairer(po);
    std::vector<sd::StereoFrame> out;
    std::mt19937 rng(2);
    std::uniform_real_distribution<double> jitter(-1.5, 1.5);
    sd::DecodeOptions d;
    d.keep_stored = c.keep_stored;
    std::vector<double> per_pair;
    for (int i = 0; i < pairs; ++i) {
      const double t0 = ThreadCpuMs();
      for (int side = 0; side < 2; ++side) {
        auto f = sd::DecodeFrame(*c.fmt, c.data->data(), c.data->size(), d);
        if (!f) {
          std::fprintf(stderr, "decode failed: %s\n", f.error().message.c_str());
          return;
        }
        f->timestamp_ns = std::llround((i * po.nominal_period_ms + side * 3.0 + jitter(rng)) * 1e6);
        pairer.Push(static_cast<sd::Pairer::Side>(side), std::move(*f), &out);
      }
      out.clear();
      per_pair.push_back(ThreadCpuMs() - t0);
    }
    std::printf("  %-42s CPU %.3f ms/pair (median of %d; p90 %.3f)\n", c.name,
                sd::Quantile(per_pair, 0.5), pairs, sd::Quantile(per_pair, 0.9));
  }
  // The pairer alone.
  sd::PairerOptions po;
  sd::Pairer pairer(po);
  std::vector<sd::StereoFrame> out;
  const int n = 200000;
  const double t0 = ThreadCpuMs();
  for (int i = 0; i < n; ++i) {
    sd::Frame l, r;
    l.timestamp_ns = i * 33'333'333LL;
    r.timestamp_ns = l.timestamp_ns + 2'000'000;
    pairer.Push(sd::Pairer::kLeft, std::move(l), &out);
    pairer.Push(sd::Pairer::kRight, std::move(r), &out);
    out.clear();
  }
  std::printf("  %-42s CPU %.2f us/pair\n", "pairing only (Pairer::Push x2)",
              (ThreadCpuMs() - t0) * 1e3 / n);
}

int LiveBench(const std::string& left, const std::string& right, const std::string& format,
              int pairs) {
  sd::LiveOptions o;
  o.left_device = left;
  o.right_device = right;
  o.pixel_format = format;
  auto src = sd::OpenLiveSource(o);
  if (!src) {
    std::fprintf(stderr, "capture_bench: %s\n", src.error().message.c_str());
    return 2;
  }
  if (auto s = (*src)->Start(); !s) {
    std::fprintf(stderr, "capture_bench: %s\n", s.error().message.c_str());
    return 1;
  }
  std::vector<double> skew, latency;
  const double cpu0 = ProcessCpuMs();
  for (int i = 0; i < pairs;) {
    auto p = (*src)->Next(2000);
    if (!p) {
      if (p.error().code == sd::ErrorCode::kTimeout) continue;
      break;
    }
    latency.push_back(
        (sd::MonotonicNowNs() - std::max(p->left.timestamp_ns, p->right.timestamp_ns)) / 1e6);
    skew.push_back(p->skew_ms);
    ++i;
  }
  const double cpu = ProcessCpuMs() - cpu0;
  auto st = (*src)->LiveDetails();
  (*src)->Stop();
  std::printf("live %s + %s (%s):\n", left.c_str(), right.c_str(),
              (*src)->Cameras()[0].pixel_format.c_str());
  std::printf("  CPU (process, all threads) %.3f ms/pair over %zu pairs\n", cpu / skew.size(),
              skew.size());
  PrintDist("  pairing skew, ms", skew);
  PrintDist("  latency capture timestamp -> delivery, ms", latency);
  if (st) {
    std::printf("  sequence gaps %llu/%llu, unpartnered %llu/%llu, tolerance %.1f ms\n",
                (unsigned long long)st->cameras[0].sequence_gaps,
                (unsigned long long)st->cameras[1].sequence_gaps,
                (unsigned long long)st->cameras[0].unpartnered,
                (unsigned long long)st->cameras[1].unpartnered, st->tolerance_ms);
  }
  return 0;
}

int VividResults(const std::string& dir) {
  std::ifstream in(dir + "/vivid_bench.json");
  if (!in) {
    std::fprintf(stderr, "capture_bench: no %s/vivid_bench.json (run ctest -L vivid)\n",
                 dir.c_str());
    return 2;
  }
  nlohmann::json j;
  in >> j;
  std::printf("vivid under qemu (TCG), from %s/vivid_bench.json:\n", dir.c_str());
  for (auto it = j.begin(); it != j.end(); ++it) {
    std::printf("  %-42s %s\n", it.key().c_str(), it.value().dump().c_str());
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  sd::InitLogging("warn");
  CLI::App app{"stereodist capture benchmark"};
  int pairs = 300;
  std::string left, right, format = "auto", vivid;
  app.add_option("--pairs", pairs, "pairs to measure");
  app.add_option("--left", left, "left camera (measure live capture)");
  app.add_option("--right", right, "right camera");
  app.add_option("--pixel-format", format, "auto|MJPG|YUYV|GREY (live)");
  app.add_option("--vivid-results", vivid, "print the numbers of a vivid VM run (results dir)");
  CLI11_PARSE(app, argc, argv);
  if (!vivid.empty()) return VividResults(vivid);
  if (!left.empty() || !right.empty()) return LiveBench(left, right, format, pairs);
  SyntheticBench(pairs);
  return 0;
}
