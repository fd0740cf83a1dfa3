// Pipeline benchmark: median time per pair of the face pipeline on replayed frames (decoded
// up front, so only the pipeline is timed; with --defer handed on undecoded as `run` does, so
// the pipeline's own decoding is timed too), per stage, beside the naive approach on the same
// frames (full-resolution detectMultiScale with scale 1.1 + full-frame StereoSGBM + median
// disparity in the face box). Prints numbers; asserts nothing.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>
#include <string>
#include <vector>

#include "bench_util.h"
#include "stereodist/base/files.h"
#include "stereodist/base/logging.h"
#include "stereodist/base/quantiles.h"
#include "stereodist/capture/replay_source.h"
#include "stereodist/io/calibration.h"
#include "stereodist/io/session.h"
#include "stereodist/pipeline/face_pipeline.h"

namespace sd = stereodist;
namespace fs = std::filesystem;

namespace {

using sd::Quantile;
using sd::bench::ThreadCpuMs;

// CPU time of this thread (ms): on a shared machine it is what one core spends, where wall
// time also counts waiting for the core.

double Mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? 0.0 : s / v.size();
}

// Relative depth error of the face matching ground truth face `gt` (its box centre inside).
struct Errors {
  std::vector<double> rel;
  int within_2sigma = 0;  // errors within twice the reported sigma (when sigmas are given)
  bool has_sigma = false;
  int expected = 0, found = 0;
  void Add(const sd::Session& s, uint64_t pair,
           const std::vector<std::pair<cv::Rect2d, double>>& faces,
           const std::vector<double>& sigmas = {}) {
    has_sigma |= !sigmas.empty();
    auto it = s.ground_truth.find(pair);
    if (it == s.ground_truth.end()) return;
    for (const auto& gt : it->second) {
      ++expected;
      const cv::Point2d c(gt.box_px[0] + gt.box_px[2] / 2, gt.box_px[1] + gt.box_px[3] / 2);
      for (size_t i = 0; i < faces.size(); ++i) {
        const auto& [box, z] = faces[i];
        if (box.contains(c) && z > 0) {
          ++found;
          rel.push_back(std::abs(z - gt.depth_m) / gt.depth_m);
          if (i < sigmas.size()) within_2sigma += std::abs(z - gt.depth_m) <= 2 * sigmas[i];
          break;
        }
      }
    }
  }
  void Print(const char* what) const {
    if (expected == 0) return;
    std::printf("  %-9s found %d/%d; |dZ|/Z median %.3f%%, p95 %.3f%%", what, found, expected,
                100 * Quantile(rel, 0.5), 100 * Quantile(rel, 0.95));
    if (has_sigma && found > 0) {
      std::printf("; within 2 sigma %.1f%%", 100.0 * within_2sigma / found);
    }
    std::printf("\n");
  }
};

}  // namespace

int main(int argc, char** argv) {
  sd::InitLogging("warn");
  CLI::App app{"stereodist pipeline benchmark"};
  std::string replay, calib_path;
  int threads = 1, repeat = 1;
  bool skip_naive = false, defer = false;
  sd::PipelineOptions po;
  po.detect.min_face_px = 0;  // from the depth range, as `stereodist run` does
  po.detect.max_face_px = 0;
  app.add_option("--replay", replay, "Session to replay (e.g. from stereodist-synth faces)")
      ->required();
  app.add_option("--calib", calib_path, "Calibration (default: the session's calibration.yaml)");
  app.add_option("--threads", threads, "cv::setNumThreads (1 = one core)");
  app.add_option("--repeat", repeat, "Passes over the sequence for the pipeline");
  app.add_flag("--skip-naive", skip_naive, "Do not time the naive approach");
  app.add_flag("--defer", defer,
               "Frames handed on undecoded, as `run` does: the pipeline decodes the left one in "
               "full, the right one where it reads it (implies --skip-naive)");
  app.add_option("--cascade", po.detect.cascade_path, "Haar cascade file");
  app.add_option("--search-frames", po.detect.search_frames_tracking,
                 "Frames one full search is spread over while tracking");
  app.add_option("--track-window", po.detect.track_window_px,
                 "px, tracked face size for the cascade");
  app.add_option("--track-scale-factor", po.detect.track_scale_factor, "Pyramid step near a face");
  app.add_option("--search-scale-factor", po.detect.search_scale_factor,
                 "Pyramid step of the full search");
  app.add_option("--max-depth", po.depth.max_m, "m, farthest face");
  std::string sync_mode = sd::SyncModeName(po.sync.mode);
  app.add_option("--sync", sync_mode,
                 "sync.mode: off, extrapolate or interpolate (default: the pipeline's; Process: a "
                 "pair never waits)");
  CLI11_PARSE(app, argc, argv);
  if (auto m = sd::ParseSyncMode(sync_mode)) {
    po.sync.mode = *m;
  } else {
    std::fprintf(stderr, "--sync: %s\n", m.error().message.c_str());
    return 2;
  }
  cv::setNumThreads(threads);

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
  auto source = sd::OpenSessionReplay(replay, sd::ReplayOptions{});
  if (source && defer) {
    skip_naive = true;  // it reads the decoded frames
    if (!(*source)->DeferRightDecoding() || !(*source)->DeferLeftDecoding()) {
      std::fprintf(stderr, "%s: the replay cannot defer decoding\n", replay.c_str());
      return 2;
    }
  }
  if (!source || !(*source)->Start()) {
    std::fprintf(stderr, "cannot replay %s\n", replay.c_str());
    return 2;
  }
  std::vector<sd::StereoFrame> pairs;
  while (true) {
    auto p = (*source)->Next(1000);
    if (!p) break;
    pairs.push_back(std::move(*p));
  }
  std::printf("%zu pairs of %dx%d from %s, %d OpenCV thread(s)%s\n", pairs.size(),
              calib->image_size.width, calib->image_size.height, replay.c_str(), threads,
              defer ? ", frames decoded by the pipeline" : "");

  // --- The pipeline.
  std::vector<double> total, cpu, rect, det, disp, other, rect_cpu, det_cpu, disp_cpu;
  std::vector<double> sync_cpu_per_face;  // ms, pairs with faces: sync CPU / faces
  Errors ours;
  for (int pass = 0; pass < repeat; ++pass) {
    auto pipeline = sd::FacePipeline::Create(*calib, po);
    if (!pipeline) {
      std::fprintf(stderr, "%s\n", pipeline.error().message.c_str());
      return 2;
    }
    // Each stage's CPU time (its clock is a system call: about 30 a pair, counted in `cpu`).
    (*pipeline)->set_stage_cpu_times(true);
    for (const auto& p : pairs) {
      const double c0 = ThreadCpuMs();
      auto r = (*pipeline)->Process(p);
      cpu.push_back(ThreadCpuMs() - c0);
      if (!r) {
        std::fprintf(stderr, "%s\n", r.error().message.c_str());
        return 1;
      }
      total.push_back(r->times.total_ns * 1e-6);
      rect.push_back(r->times.rectify_ns * 1e-6);
      det.push_back(r->times.detect_ns * 1e-6);
      disp.push_back(r->times.disparity_ns * 1e-6);
      other.push_back(r->times.other_ns * 1e-6);
      rect_cpu.push_back(r->times.rectify_cpu_ns * 1e-6);
      det_cpu.push_back(r->times.detect_cpu_ns * 1e-6);
      disp_cpu.push_back(r->times.disparity_cpu_ns * 1e-6);
      if (!r->faces.empty()) {
        sync_cpu_per_face.push_back(r->times.sync_cpu_ns * 1e-6 / r->faces.size());
      }
      if (pass == 0) {
        std::vector<std::pair<cv::Rect2d, double>> faces;
        std::vector<double> sigmas;
        for (const auto& f : r->faces) {
          faces.emplace_back(f.box, f.depth_m);
          sigmas.push_back(f.sigma_m);
        }
        ours.Add(*session, p.pair_id, faces, sigmas);
      }
    }
  }
  std::printf(
      "pipeline: median %.2f ms per pair wall (mean %.2f, p95 %.2f); CPU median %.2f "
      "ms (mean %.2f, p95 %.2f)\n",
      Quantile(total, 0.5), Mean(total), Quantile(total, 0.95), Quantile(cpu, 0.5), Mean(cpu),
      Quantile(cpu, 0.95));
  std::printf(
      "  stages (median / mean ms): rectify %.2f / %.2f, detect %.2f / %.2f, disparity "
      "%.2f / %.2f, other %.3f / %.3f\n",
      Quantile(rect, 0.5), Mean(rect), Quantile(det, 0.5), Mean(det), Quantile(disp, 0.5),
      Mean(disp), Quantile(other, 0.5), Mean(other));
  std::printf(
      "  stages CPU (median / mean ms): rectify %.2f / %.2f, detect %.2f / %.2f, "
      "disparity %.2f / %.2f\n",
      Quantile(rect_cpu, 0.5), Mean(rect_cpu), Quantile(det_cpu, 0.5), Mean(det_cpu),
      Quantile(disp_cpu, 0.5), Mean(disp_cpu));
  if (po.sync.mode != sd::SyncMode::kOff && !sync_cpu_per_face.empty()) {
    std::printf(
        "  sync (%s) CPU per face pair: median %.3f ms, mean %.3f, p95 %.3f (%zu pairs with "
        "faces)\n",
        sd::SyncModeName(po.sync.mode), Quantile(sync_cpu_per_face, 0.5), Mean(sync_cpu_per_face),
        Quantile(sync_cpu_per_face, 0.95), sync_cpu_per_face.size());
  }
  ours.Print("pipeline");
  if (skip_naive) return 0;

  // --- The naive approach on the same frames.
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
  std::vector<double> naive_total, naive_cpu, naive_det, naive_sgbm;
  Errors naive;
  const size_t n_naive = std::min<size_t>(pairs.size(), 40);
  for (size_t i = 0; i < n_naive; ++i) {
    const auto& p = pairs[i];
    const int64_t t0 = sd::MonotonicNowNs();
    const double c0 = ThreadCpuMs();
    cv::Mat l, r;
    cv::remap(p.left.gray, l, m1[0], m2[0], cv::INTER_LINEAR);
    cv::remap(p.right.gray, r, m1[1], m2[1], cv::INTER_LINEAR);
    std::vector<cv::Rect> faces;
    cascade.detectMultiScale(l, faces, 1.1, 3);
    const int64_t t1 = sd::MonotonicNowNs();
    cv::Mat disp16;
    sgbm->compute(l, r, disp16);
    std::vector<std::pair<cv::Rect2d, double>> out;
    for (const cv::Rect& b : faces) {
      std::vector<float> d;
      for (int y = b.y; y < b.y + b.height; ++y) {
        for (int x = b.x; x < b.x + b.width; ++x) {
          const short v = disp16.at<short>(y, x);
          if (v > 0) d.push_back(v / 16.f);
        }
      }
      double z = 0;
      if (!d.empty()) {
        std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
        z = g.DepthFromDisparity(d[d.size() / 2]);
      }
      out.emplace_back(cv::Rect2d(b), z);
    }
    const int64_t t2 = sd::MonotonicNowNs();
    naive_total.push_back((t2 - t0) * 1e-6);
    naive_cpu.push_back(ThreadCpuMs() - c0);
    naive_det.push_back((t1 - t0) * 1e-6);
    naive_sgbm.push_back((t2 - t1) * 1e-6);
    naive.Add(*session, p.pair_id, out);
  }
  std::printf(
      "naive (first %zu pairs): median %.2f ms per pair wall (rectify+detect %.2f, "
      "SGBM+median %.2f); CPU median %.2f ms\n",
      n_naive, Quantile(naive_total, 0.5), Quantile(naive_det, 0.5), Quantile(naive_sgbm, 0.5),
      Quantile(naive_cpu, 0.5));
  naive.Print("naive");
  std::printf("speed-up (median): %.1fx wall, %.1fx CPU\n",
              Quantile(naive_total, 0.5) / std::max(Quantile(total, 0.5), 1e-9),
              Quantile(naive_cpu, 0.5) / std::max(Quantile(cpu, 0.5), 1e-9));
  return 0;
}
