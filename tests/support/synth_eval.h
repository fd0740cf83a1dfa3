// Runs the face pipeline over a synthetic session and compares it with the ground truth.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "stereodist/base/quantiles.h"
#include "stereodist/capture/replay_source.h"
#include "stereodist/io/calibration.h"
#include "stereodist/io/session.h"
#include "stereodist/pipeline/face_pipeline.h"

// Skips the test (with the reason) when a fixture's session was not rendered.
#define REQUIRE_SESSION(dir)                                                          \
  if (!std::filesystem::exists((dir) / "index.csv")) {                                \
    GTEST_SKIP() << (dir) << " was not rendered (run ctest: its fixture renders it)"; \
  }

namespace stereodist::testing {

// The session the fixture generated (see tests/pipeline/CMakeLists.txt).
// STEREODIST_SYNTH_DIR overrides the folder (to evaluate other renderings by hand).
inline std::filesystem::path SynthSession(const std::string& name) {
  if (const char* dir = std::getenv("STEREODIST_SYNTH_DIR"))
    return std::filesystem::path(dir) / name;
  return std::filesystem::path(STEREODIST_BINARY_DIR) / "tests" / "pipeline" / "synth" / name;
}

// The pipeline's options as `stereodist run` sets them up: face sizes derived from the depth
// range.
inline PipelineOptions RunDefaults() {
  PipelineOptions o;
  o.detect.min_face_px = 0;
  o.detect.max_face_px = 0;
  return o;
}

struct FaceError {
  uint64_t frame = 0;
  double true_depth_m = 0.0;
  double depth_m = 0.0;
  double sigma_m = 0.0;
  double rel_error() const { return std::abs(depth_m - true_depth_m) / true_depth_m; }
};

struct EvalResult {
  int frames = 0;
  int faces_expected = 0;
  int faces_found = 0;  // ground-truth faces matched by a reported face
  int false_faces = 0;  // reported faces matching no ground truth face
  std::vector<FaceError> errors;
  std::vector<FrameResult> results;

  double FoundFraction() const { return faces_expected ? 1.0 * faces_found / faces_expected : 0.0; }
  double RelErrorQuantile(double q) const {
    std::vector<double> e;
    for (const auto& x : errors) e.push_back(x.rel_error());
    return e.empty() ? 1e9 : Quantile(e, q);
  }
  double WithinTwoSigma() const {
    int n = 0;
    for (const auto& x : errors) n += std::abs(x.depth_m - x.true_depth_m) <= 2 * x.sigma_m;
    return errors.empty() ? 0.0 : 1.0 * n / errors.size();
  }
  void Print(const char* what) const {
    std::printf(
        "%s: %d frames, found %d/%d faces (%.1f%%), %d false; |dZ|/Z median %.3f%% "
        "p95 %.3f%% max %.3f%%; within 2 sigma %.1f%%\n",
        what, frames, faces_found, faces_expected, 100 * FoundFraction(), false_faces,
        100 * RelErrorQuantile(0.5), 100 * RelErrorQuantile(0.95), 100 * RelErrorQuantile(1.0),
        100 * WithinTwoSigma());
  }
};

// What a test does to each replayed pair before the pipeline sees it (stamps it differently,
// say); false: the pair never arrives.
using PairTweak = std::function<bool(StereoFrame*)>;

// A reported face matches a ground-truth face when the ground-truth box centre lies inside
// the reported box. `tweak`: applied to each pair first; `calibration`: the file the pipeline
// uses (default: the session's own).
inline EvalResult EvaluateSession(const std::filesystem::path& dir, const PipelineOptions& options,
                                  bool verbose = false, const PairTweak& tweak = nullptr,
                                  const std::filesystem::path& calibration = {}) {
  EvalResult ev;
  auto session = ReadSession(dir);
  if (!session) return ev;
  auto calib = LoadCalibration(calibration.empty() ? dir / "calibration.yaml" : calibration);
  if (!calib) return ev;
  auto pipeline = FacePipeline::Create(*calib, options);
  if (!pipeline) return ev;
  auto source = OpenSessionReplay(dir, ReplayOptions{});
  if (!source || !(*source)->Start()) return ev;
  std::vector<FrameResult> done;
  bool end = false;
  while (!end) {
    auto pair = (*source)->Next(1000);
    if (pair && tweak && !tweak(&*pair)) continue;
    if (pair) {
      auto res = (*pipeline)->Push(*pair);
      if (!res) break;
      done = std::move(*res);
    } else {
      done = (*pipeline)->Flush();
      end = true;
    }
    for (FrameResult& r : done) {
      ++ev.frames;
      const auto gt_it = session->ground_truth.find(r.frame);
      std::vector<char> used(r.faces.size(), 0);
      if (gt_it != session->ground_truth.end()) {
        for (const GroundTruthFace& gt : gt_it->second) {
          ++ev.faces_expected;
          const double cx = gt.box_px[0] + gt.box_px[2] / 2, cy = gt.box_px[1] + gt.box_px[3] / 2;
          for (size_t i = 0; i < r.faces.size(); ++i) {
            if (used[i] || !r.faces[i].box.contains(cv::Point2d(cx, cy))) continue;
            used[i] = 1;
            ++ev.faces_found;
            FaceError e{r.frame, gt.depth_m, r.faces[i].depth_m, r.faces[i].sigma_m};
            ev.errors.push_back(e);
            if (verbose) {
              const auto& f = r.faces[i];
              std::printf(
                  "frame %3llu id %d Z %.4f true %.4f err %+.3f%% sig %.3f%% | d %.3f sd %.4f "
                  "noise %.4f lvl %d zncc %.3f det %d | skew %.2f corr %+.3f ssig %.4f v %.1f "
                  "comp %d delayed %d off %.2f+-%.2f\n",
                  static_cast<unsigned long long>(r.frame), f.id, f.depth_m, gt.depth_m,
                  100 * (f.depth_m - gt.depth_m) / gt.depth_m, 100 * f.sigma_m / gt.depth_m,
                  f.disparity_px, f.disparity_sigma_px, f.detail.noise_sigma_px, f.detail.level,
                  f.detail.zncc, f.detected ? 1 : 0, r.sync_skew_ms, f.sync_correction_px,
                  f.sync_sigma_px, f.right_velocity_px_s, f.compensated ? 1 : 0, r.delayed ? 1 : 0,
                  r.time_offset.offset_ms, r.time_offset.sigma_ms);
            }
            break;
          }
        }
      }
      for (char u : used) ev.false_faces += !u;
      ev.results.push_back(std::move(r));
    }
  }
  return ev;
}

}  // namespace stereodist::testing
