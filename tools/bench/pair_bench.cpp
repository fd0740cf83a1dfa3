// Per-pair benchmark, from the MJPEG bytes of both cameras to the output line: thread CPU time
// per pair (median and p95) of each approach, measured side by side in one run on the same
// bytes, passes interleaved so that a loaded machine weighs on each alike:
//   today:  OpenCV imdecode of both full frames (grey), the whole left frame rectified, the
//           face pipeline, the JSON line;
//   stereodist: the current pipeline as `run` uses it, decode included: the left frame decoded
//           in full, the right one deferred and decoded by the pipeline in the face rows only;
//   naive:  imdecode, both full frames rectified, full-resolution detectMultiScale (1.1) and
//           full-frame StereoSGBM, median disparity in the face box.
// Also counts heap allocations per pair (malloc family, interposed in this program) and checks
// the depths against the session's ground truth. Prints numbers; asserts nothing.
#include <dlfcn.h>
#include <malloc.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <functional>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>
#include <string>
#include <vector>

#include "bench_util.h"
#include "counting_allocator.h"
#include "stereodist/base/files.h"
#include "stereodist/base/logging.h"
#include "stereodist/base/quantiles.h"
#include "stereodist/io/calibration.h"
#include "stereodist/io/jpeg_decoder.h"
#include "stereodist/io/session.h"
#include "stereodist/pipeline/face_pipeline.h"
#include "stereodist/pipeline/output.h"

namespace sd = stereodist;
namespace fs = std::filesystem;

namespace {

// CPU time of this thread (ms): on a shared machine it is what one core spends, where wall
// time also counts waiting for the core.
using sd::Quantile;
using sd::bench::ThreadCpuMs;
// Every malloc-family call of the process (OpenCV's cv::fastMalloc and operator new both end
// there) counts once.
using sd::testing::ProcessAllocations;

// Faces of one pair as (box in rectified left px, depth m).
using Faces = std::vector<std::pair<cv::Rect2d, double>>;

// Relative depth errors against the ground truth (a face matches when the true box centre is
// inside its box).
struct Errors {
  std::vector<double> rel;
  int expected = 0, found = 0;
  void Add(const sd::Session& s, uint64_t pair, const Faces& faces) {
    auto it = s.ground_truth.find(pair);
    if (it == s.ground_truth.end()) return;
    for (const auto& gt : it->second) {
      ++expected;
      const cv::Point2d c(gt.box_px[0] + gt.box_px[2] / 2, gt.box_px[1] + gt.box_px[3] / 2);
      for (const auto& [box, z] : faces) {
        if (box.contains(c) && z > 0) {
          ++found;
          rel.push_back(std::abs(z - gt.depth_m) / gt.depth_m);
          break;
        }
      }
    }
  }
};

// One approach: its per-pair figures over every pass.
struct Variant {
  std::string name;
  std::vector<double> cpu_ms, decode_ms, rectify_ms, detect_ms, disparity_ms;
  // Parts of detect: following by matching, Haar near tracked faces, full-search slice, motion.
  std::vector<double> follow_ms, near_ms, search_ms, motion_ms;
  std::vector<double> sync_ms;  // the right view's motion and the compensation (sync on)
  // Fraction of the left frame rectified at full resolution; its 1/4 scale rectification.
  std::vector<double> left_rectified, quarter_ms;
  // Fraction of the left frame's rows that hold rectified pixels (what a decode of only the
  // rows read would need, before the rectification's reach into the raw frame).
  std::vector<double> left_rows;
  void AddTimes(const sd::StageTimes& t) {
    left_rectified.push_back(t.left_rectified_frac);
    quarter_ms.push_back(t.rectify_quarter_cpu_ns * 1e-6);
    rectify_ms.push_back(t.rectify_cpu_ns * 1e-6);
    detect_ms.push_back(t.detect_cpu_ns * 1e-6);
    disparity_ms.push_back(t.disparity_cpu_ns * 1e-6);
    follow_ms.push_back(t.follow_cpu_ns * 1e-6);
    near_ms.push_back(t.detect_track_cpu_ns * 1e-6);
    search_ms.push_back(t.detect_search_cpu_ns * 1e-6);
    motion_ms.push_back(t.detect_motion_cpu_ns * 1e-6);
    sync_ms.push_back(t.sync_cpu_ns * 1e-6);
  }
  std::vector<double> allocations;
  Errors errors;
  size_t pairs_per_pass = 0;  // 0 = all
};

struct Encoded {
  uint64_t pair_id = 0;
  int64_t timestamp_ns[2] = {0, 0};
  std::vector<uint8_t> bytes[2];
};

// One row of the README's table: | label | approach | median | p95 | decode | faces | median err |.
void PrintMarkdown(const std::string& label, const Variant& v) {
  std::printf("| %s | %s | %.2f | %.2f | %.2f | %d/%d | %.3f %% | %.0f |\n", label.c_str(),
              v.name.c_str(), Quantile(v.cpu_ms, 0.5), Quantile(v.cpu_ms, 0.95),
              Quantile(v.decode_ms, 0.5), v.errors.found, v.errors.expected,
              100 * Quantile(v.errors.rel, 0.5), Quantile(v.allocations, 0.5));
}

void PrintVariant(const Variant& v) {
  std::printf(
      "%-11s CPU per pair median %7.2f ms  p95 %7.2f ms  (decode %.2f, rectify %.2f, detect "
      "%.2f, disparity %.2f; allocations per pair median %.0f)\n",
      v.name.c_str(), Quantile(v.cpu_ms, 0.5), Quantile(v.cpu_ms, 0.95), Quantile(v.decode_ms, 0.5),
      Quantile(v.rectify_ms, 0.5), Quantile(v.detect_ms, 0.5), Quantile(v.disparity_ms, 0.5),
      Quantile(v.allocations, 0.5));
  if (!v.follow_ms.empty()) {
    auto mean = [](const std::vector<double>& x) {
      double s = 0;
      for (double e : x) s += e;
      return x.empty() ? 0.0 : s / static_cast<double>(x.size());
    };
    std::printf(
        "%-11s detect means: follow %.2f, Haar near faces %.2f, full-search slice %.2f (median "
        "%.2f, first pair's complete search %.1f), motion %.2f ms\n",
        "", mean(v.follow_ms), mean(v.near_ms), mean(v.search_ms), Quantile(v.search_ms, 0.5),
        v.search_ms.front(), mean(v.motion_ms));
    std::printf(
        "%-11s left view: rectify mean %.2f ms (on demand, inside follow, detect and disparity; "
        "1/4 scale view %.2f ms), %.1f %% of its pixels rectified (mean; median %.1f %%)\n",
        "", mean(v.rectify_ms), mean(v.quarter_ms), 100 * mean(v.left_rectified),
        100 * Quantile(v.left_rectified, 0.5));
    std::printf("%-11s sync (right-view motion, alignment, compensation): mean %.2f ms\n", "",
                mean(v.sync_ms));
    if (!v.left_rows.empty()) {
      std::printf("%-11s left rows holding rectified pixels: mean %.1f %%, median %.1f %%\n", "",
                  100 * mean(v.left_rows), 100 * Quantile(v.left_rows, 0.5));
    }
  }
  if (v.errors.expected > 0) {
    std::printf("%-11s faces found %d/%d, |dZ|/Z median %.3f%%, p95 %.3f%%\n", "", v.errors.found,
                v.errors.expected, 100 * Quantile(v.errors.rel, 0.5),
                100 * Quantile(v.errors.rel, 0.95));
  }
}

}  // namespace

int main(int argc, char** argv) {
  sd::InitLogging("warn");
  CLI::App app{"stereodist per-pair benchmark: MJPEG bytes to the output line"};
  std::string replay, calib_path, only, markdown;
  int repeat = 3, naive_pairs = 30, follow_frames = -1, search_frames = -1;
  app.add_option("--replay", replay, "Session of MJPEG frames (e.g. from stereodist-synth faces)")
      ->required();
  app.add_option("--calib", calib_path, "Calibration (default: the session's calibration.yaml)");
  app.add_option("--repeat", repeat, "Passes over the sequence per approach");
  app.add_option("--naive-pairs", naive_pairs,
                 "Pairs the naive approach is timed on, once (0: skip)");
  app.add_option("--only", only, "Time only this approach (today, stereodist, naive)");
  app.add_option("--markdown", markdown,
                 "Also print one markdown table row per approach with this label");
  app.add_option("--follow-frames", follow_frames,
                 "stereodist: tracker.follow_frames (default: the pipeline's)");
  app.add_option("--search-frames", search_frames,
                 "stereodist: detect.search_frames_tracking (default: the pipeline's)");
  std::string sync_mode = sd::SyncModeName(sd::PipelineOptions().sync.mode);
  app.add_option("--sync", sync_mode,
                 "stereodist: sync.mode (default: the pipeline's); today's is always off");
  CLI11_PARSE(app, argc, argv);
  auto sync = sd::ParseSyncMode(sync_mode);
  if (!sync) {
    std::fprintf(stderr, "--sync: %s\n", sync.error().message.c_str());
    return 2;
  }
  cv::setNumThreads(1);  // one core: the figure is CPU per pair

  auto session = sd::ReadSession(replay);
  if (!session) {
    std::fprintf(stderr, "%s\n", session.error().message.c_str());
    return 2;
  }
  auto found = sd::ResolveCalibration(calib_path, "", &*session);
  if (!found) {
    std::fprintf(stderr, "%s\n", found.error().message.c_str());
    return 2;
  }
  auto calib = sd::LoadCalibration(*found);
  if (!calib) {
    std::fprintf(stderr, "%s\n", calib.error().message.c_str());
    return 2;
  }
  std::vector<Encoded> frames;
  for (const sd::IndexEntry& e : session->entries) {
    Encoded enc;
    enc.pair_id = e.pair_id;
    for (int i = 0; i < 2; ++i) {
      enc.timestamp_ns[i] = e.cams[i].timestamp_ns;
      auto bytes = sd::ReadFileBytes(session->dir / e.cams[i].file);
      if (!bytes) {
        std::fprintf(stderr, "%s\n", bytes.error().message.c_str());
        return 2;
      }
      enc.bytes[i] = std::move(*bytes);
    }
    if (enc.bytes[0].size() < 2 || enc.bytes[0][0] != 0xFF || enc.bytes[0][1] != 0xD8) {
      std::fprintf(stderr, "%s: frames are not JPEG\n", replay.c_str());
      return 2;
    }
    frames.push_back(std::move(enc));
  }
  double mean_bytes = 0;
  for (const Encoded& e : frames) mean_bytes += (e.bytes[0].size() + e.bytes[1].size()) / 2.0;
  mean_bytes /= std::max<size_t>(1, frames.size());
  std::printf("%zu pairs of %dx%d MJPEG (mean %.0f bytes a frame) from %s; one thread, CPU time\n",
              frames.size(), calib->image_size.width, calib->image_size.height, mean_bytes,
              replay.c_str());

  sd::PipelineOptions po;
  po.detect.min_face_px = 0;  // from the depth range, as `stereodist run` does
  po.detect.max_face_px = 0;
  if (follow_frames >= 0) po.tracker.follow_frames = follow_frames;
  if (search_frames > 0) po.detect.search_frames_tracking = search_frames;
  po.sync.mode = *sync;

  auto make_pair = [](const Encoded& e) {
    sd::StereoFrame p;
    p.pair_id = e.pair_id;
    p.left.timestamp_ns = e.timestamp_ns[0];
    p.right.timestamp_ns = e.timestamp_ns[1];
    p.left.pixel_format = p.right.pixel_format = "MJPG";
    p.timestamp_ns = e.timestamp_ns[0];
    p.skew_ms = (e.timestamp_ns[1] - e.timestamp_ns[0]) * 1e-6;
    return p;
  };
  auto decode_gray = [](const std::vector<uint8_t>& bytes) {
    return cv::imdecode(
        cv::Mat(1, static_cast<int>(bytes.size()), CV_8UC1, const_cast<uint8_t*>(bytes.data())),
        cv::IMREAD_GRAYSCALE);
  };
  size_t line_bytes = 0;  // keeps the output lines from being optimised away

  // --- today: full imdecode of both frames, then the pipeline before its speed work (the
  // whole left frame rectified).
  Variant today, ours, naive;
  today.name = "today";
  ours.name = "stereodist";
  naive.name = "naive";
  naive.pairs_per_pass = static_cast<size_t>(std::max(0, naive_pairs));
  // Today's approach ran Haar near every tracked face in every frame.
  sd::PipelineOptions po_today;
  po_today.detect.min_face_px = 0;
  po_today.detect.max_face_px = 0;
  po_today.tracker.follow_frames = 0;
  po_today.detect.search_frames_tracking = 45;
  po_today.sync.mode = sd::SyncMode::kOff;   // before sync compensation
  po_today.detect.search_downscale = false;  // every level at full resolution
  po_today.detect.search_skip_unchanged = false;
  // The first pass measures each stage's CPU time (the decode column, the breakdown), the
  // others the CPU per pair and the allocations without the ~30 thread-clock system calls a
  // pair the breakdown costs (0.05 ms on a VM), as `run` has it. With one pass, both at once.
  auto breakdown_pass = [&](bool first_pass) { return first_pass || repeat == 1; };
  auto timed_pass = [&](bool first_pass) { return !first_pass || repeat == 1; };
  auto run_today = [&](bool first_pass) -> bool {
    auto pipeline = sd::FacePipeline::Create(*calib, po_today);
    if (!pipeline) {
      std::fprintf(stderr, "%s\n", pipeline.error().message.c_str());
      return false;
    }
    // Keeping the rectified left frame is the pipeline's whole-frame path: the whole left
    // frame rectified and faces found on it (plus one copy of it, about 0.05 ms).
    (*pipeline)->set_keep_rectified(true);
    (*pipeline)->set_stage_cpu_times(breakdown_pass(first_pass));
    for (const Encoded& e : frames) {
      const uint64_t a0 = ProcessAllocations();
      const double c0 = ThreadCpuMs();
      sd::StereoFrame p = make_pair(e);
      p.left.gray = decode_gray(e.bytes[0]);
      p.right.gray = decode_gray(e.bytes[1]);
      const double c1 = ThreadCpuMs();
      auto r = (*pipeline)->Process(p);
      if (!r) {
        std::fprintf(stderr, "%s\n", r.error().message.c_str());
        return false;
      }
      line_bytes += sd::FormatJsonl(*r).size();
      if (timed_pass(first_pass)) {
        today.cpu_ms.push_back(ThreadCpuMs() - c0);
        today.allocations.push_back(static_cast<double>(ProcessAllocations() - a0));
      }
      if (breakdown_pass(first_pass)) {
        today.decode_ms.push_back(c1 - c0);
        today.AddTimes(r->times);
      }
      if (first_pass) {
        Faces faces;
        for (const auto& f : r->faces) faces.emplace_back(f.box, f.depth_m);
        today.errors.Add(*session, e.pair_id, faces);
      }
    }
    return true;
  };

  // --- stereodist: as `run` does it: the left frame decoded in full (libjpeg-turbo grey into
  // a reused buffer), the right frame handed on undecoded (Frame::deferred, as a source does
  // after DeferRightDecoding: header read, bytes kept) and decoded by the pipeline only in the
  // rows its face regions read.
  sd::JpegDecoder decoder;
  cv::Mat gray;
  auto run_ours = [&](bool first_pass) -> bool {
    auto pipeline = sd::FacePipeline::Create(*calib, po);
    if (!pipeline) {
      std::fprintf(stderr, "%s\n", pipeline.error().message.c_str());
      return false;
    }
    (*pipeline)->set_stage_cpu_times(breakdown_pass(first_pass));
    for (Encoded& e : frames) {
      const uint64_t a0 = ProcessAllocations();
      const double c0 = ThreadCpuMs();
      sd::StereoFrame p = make_pair(e);
      if (sd::Status st = decoder.DecodeGray(e.bytes[0], &gray); !st) {
        std::fprintf(stderr, "%s\n", st.error().message.c_str());
        return false;
      }
      p.left.gray = gray;
      auto header = decoder.ReadHeader(e.bytes[1]);
      if (!header) {
        std::fprintf(stderr, "%s\n", header.error().message.c_str());
        return false;
      }
      p.right.deferred.kind = sd::EncodedImage::Kind::kJpeg;
      p.right.deferred.width = header->width;
      p.right.deferred.height = header->height;
      p.right.deferred.bytes.swap(e.bytes[1]);  // handed on without a copy, given back below
      const double c1 = ThreadCpuMs();
      // As `run`: Push, so that in sync mode interpolate a pair may wait for the next one (its
      // completion is then timed with the pair that completes it).
      auto results = (*pipeline)->Push(p);
      p.right.deferred.bytes.swap(e.bytes[1]);
      if (!results) {
        std::fprintf(stderr, "%s\n", results.error().message.c_str());
        return false;
      }
      double decode_ms = c1 - c0;
      for (const sd::FrameResult& r : *results) line_bytes += sd::FormatJsonl(r).size();
      if (timed_pass(first_pass)) {
        ours.cpu_ms.push_back(ThreadCpuMs() - c0);
        ours.allocations.push_back(static_cast<double>(ProcessAllocations() - a0));
      }
      if (breakdown_pass(first_pass)) {
        for (const sd::FrameResult& r : *results) {
          decode_ms += r.times.decode_cpu_ns * 1e-6;
          ours.AddTimes(r.times);
        }
        ours.decode_ms.push_back(decode_ms);
      }
      {
        std::vector<char> row(static_cast<size_t>(calib->image_size.height), 0);
        for (const cv::Rect& rr : (*pipeline)->left_rectified()) {
          for (int y = rr.y; y < rr.br().y; ++y) row[static_cast<size_t>(y)] = 1;
        }
        ours.left_rows.push_back(std::count(row.begin(), row.end(), 1) /
                                 static_cast<double>(row.size()));
      }
      if (first_pass) {
        for (const sd::FrameResult& r : *results) {
          Faces faces;
          for (const auto& f : r.faces) faces.emplace_back(f.box, f.depth_m);
          ours.errors.Add(*session, r.frame, faces);
        }
      }
    }
    for (const sd::FrameResult& r : (*pipeline)->Flush()) {
      line_bytes += sd::FormatJsonl(r).size();
      if (first_pass) {
        Faces faces;
        for (const auto& f : r.faces) faces.emplace_back(f.box, f.depth_m);
        ours.errors.Add(*session, r.frame, faces);
      }
    }
    return true;
  };

  // --- naive: everything at full resolution.
  const sd::StereoGeometry g = sd::StereoGeometry::FromCalibration(*calib);
  cv::Mat m1[2], m2[2];
  cv::initUndistortRectifyMap(calib->M1, calib->D1, calib->R1, calib->P1, calib->image_size,
                              CV_16SC2, m1[0], m2[0]);
  cv::initUndistortRectifyMap(calib->M2, calib->D2, calib->R2, calib->P2, calib->image_size,
                              CV_16SC2, m1[1], m2[1]);
  cv::CascadeClassifier cascade(sd::DefaultCascadePath());
  const int max_disp = static_cast<int>(std::ceil(g.DisparityFromDepth(0.3) / 16.0)) * 16;
  auto sgbm = cv::StereoSGBM::create(0, max_disp, 5, 8 * 25, 32 * 25, 1, 0, 10, 100, 2,
                                     cv::StereoSGBM::MODE_SGBM);
  auto run_naive = [&](bool first_pass) {
    const size_t n = std::min(frames.size(), naive.pairs_per_pass);
    for (size_t i = 0; i < n; ++i) {
      const Encoded& e = frames[i];
      const uint64_t a0 = ProcessAllocations();
      const double c0 = ThreadCpuMs();
      const cv::Mat raw_l = decode_gray(e.bytes[0]), raw_r = decode_gray(e.bytes[1]);
      const double c1 = ThreadCpuMs();
      cv::Mat l, r;
      cv::remap(raw_l, l, m1[0], m2[0], cv::INTER_LINEAR);
      cv::remap(raw_r, r, m1[1], m2[1], cv::INTER_LINEAR);
      const double c2 = ThreadCpuMs();
      std::vector<cv::Rect> boxes;
      cascade.detectMultiScale(l, boxes, 1.1, 3);
      const double c3 = ThreadCpuMs();
      cv::Mat disp16;
      sgbm->compute(l, r, disp16);
      sd::FrameResult res;
      res.frame = e.pair_id;
      Faces faces;
      for (const cv::Rect& b : boxes) {
        std::vector<float> d;
        for (int y = b.y; y < b.y + b.height; ++y) {
          for (int x = b.x; x < b.x + b.width; ++x) {
            const short v = disp16.at<short>(y, x);
            if (v > 0) d.push_back(v / 16.f);
          }
        }
        double z = 0;
        if (!d.empty()) {
          std::nth_element(d.begin(), d.begin() + static_cast<long>(d.size() / 2), d.end());
          z = g.DepthFromDisparity(d[d.size() / 2]);
        }
        faces.emplace_back(cv::Rect2d(b), z);
        sd::FaceMeasurement m;
        m.box = cv::Rect2d(b);
        m.depth_m = z;
        res.faces.push_back(m);
      }
      line_bytes += sd::FormatJsonl(res).size();
      const double c4 = ThreadCpuMs();
      naive.cpu_ms.push_back(c4 - c0);
      naive.allocations.push_back(static_cast<double>(ProcessAllocations() - a0));
      naive.decode_ms.push_back(c1 - c0);
      naive.rectify_ms.push_back(c2 - c1);
      naive.detect_ms.push_back(c3 - c2);
      naive.disparity_ms.push_back(c4 - c3);
      if (first_pass) naive.errors.Add(*session, e.pair_id, faces);
    }
  };

  for (int pass = 0; pass < repeat; ++pass) {
    if (only.empty() || only == "today") {
      if (!run_today(pass == 0)) return 1;
    }
    if (only.empty() || only == "stereodist") {
      if (!run_ours(pass == 0)) return 1;
    }
    // The naive approach is ~100x slower: its first pass is enough.
    if ((only.empty() || only == "naive") && naive.pairs_per_pass > 0 && pass == 0) {
      run_naive(true);
    }
  }
  std::printf("(%d passes; %zu output bytes)\n", repeat, line_bytes);
  if (!today.cpu_ms.empty()) PrintVariant(today);
  if (!ours.cpu_ms.empty()) PrintVariant(ours);
  if (!naive.cpu_ms.empty()) PrintVariant(naive);
  if (!markdown.empty()) {
    for (const Variant* v : {&today, &ours, &naive}) {
      if (!v->cpu_ms.empty()) PrintMarkdown(markdown, *v);
    }
  }
  return 0;
}
