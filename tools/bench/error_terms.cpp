// Error terms: runs the face pipeline over rendered sessions (stereodist-synth faces) and splits
// each face's disparity error against the ground truth into the terms its sigma models, so that
// each term's calibration can be checked on sequences other than the test fixtures (README,
// sync: why the default sync.mode stays off). Prints numbers; asserts nothing.
//
//   stereodist-error-terms --sync interpolate SESSION... [--per-face] [--filter]
//
// Per session: faces found, median / 95th pct of |dZ|/Z and the share within 2 sigma (as the
// accuracy tests compute them, unrounded, from the depth and its sigma: filtered with --filter),
// median and rms of |error| / sigma (0.67 and 1 for a calibrated Gaussian sigma), and per term:
//  - centre: the face centre point's offset from the truth's (the box's offset, px, in box
//    widths) times the disparity slopes, against sigma_centre = center_sigma_frac * box width *
//    |slope|;
//  - noise: the rest of the error against hypot(noise_sigma, sigma_floor) (the block sandwich
//    and the floor; with sync on, also the compensation's sigma in quadrature);
//  - sync: the compensation's sigma's share of the variance.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "stereodist/base/quantiles.h"
#include "stereodist/capture/replay_source.h"
#include "stereodist/io/calibration.h"
#include "stereodist/io/session.h"
#include "stereodist/pipeline/face_pipeline.h"
#include "stereodist/stereo/depth.h"

namespace sd = stereodist;
namespace fs = std::filesystem;

namespace {

using sd::Quantile;

double Rms(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x * x;
  return v.empty() ? 0.0 : std::sqrt(s / v.size());
}

// One face matched to its ground truth (box centre inside the reported box).
struct Face {
  uint64_t frame = 0;
  double true_depth_m = 0, depth_m = 0, sigma_m = 0;
  double error_px = 0, sigma_px = 0;          // disparity minus the truth's, and its sigma
  double centre_px = 0, centre_sigma_px = 0;  // the centre point's offset times the slopes
  double rest_sigma_px = 0;                   // hypot(noise, floor, sync)
  double sync_sigma_px = 0;
  double du_frac = 0, dv_frac = 0;  // centre point minus the truth's, in box widths
  double velocity_px_s = 0;
};

// Runs the pipeline over `dir`; false (with a message) if the session cannot be read.
bool Evaluate(const fs::path& dir, const sd::PipelineOptions& options, std::vector<Face>* faces,
              int* expected) {
  auto session = sd::ReadSession(dir);
  auto found = session ? sd::ResolveCalibration("", "", &*session) : session.error();
  auto calib = found ? sd::LoadCalibration(*found) : found.error();
  if (!calib) {
    std::fprintf(stderr, "%s: not a rendered session\n", dir.c_str());
    return false;
  }
  auto pipeline = sd::FacePipeline::Create(*calib, options);
  if (!pipeline) {
    std::fprintf(stderr, "%s\n", pipeline.error().message.c_str());
    return false;
  }
  const sd::StereoGeometry g = sd::StereoGeometry::FromCalibration(*calib);
  const sd::RoiDisparityOptions& ro = options.disparity;
  auto source = sd::OpenSessionReplay(dir, sd::ReplayOptions{});
  if (!source || !(*source)->Start()) {
    std::fprintf(stderr, "%s: cannot replay\n", dir.c_str());
    return false;
  }
  *expected = 0;
  for (bool end = false; !end;) {
    std::vector<sd::FrameResult> done;
    auto pair = (*source)->Next(1000);
    if (pair) {
      auto r = (*pipeline)->Push(*pair);
      if (!r) return false;
      done = std::move(*r);
    } else {
      done = (*pipeline)->Flush();
      end = true;
    }
    for (const sd::FrameResult& r : done) {
      const auto it = session->ground_truth.find(r.frame);
      if (it == session->ground_truth.end()) continue;
      for (const sd::GroundTruthFace& gt : it->second) {
        ++*expected;
        const cv::Point2d c(gt.box_px[0] + gt.box_px[2] / 2, gt.box_px[1] + gt.box_px[3] / 2);
        for (const sd::FaceMeasurement& m : r.faces) {
          if (!m.box.contains(c)) continue;
          const sd::FaceDisparity& d = m.detail;
          // The truth's face centre point projected into the rectified left view.
          const double gu = g.focal_px * gt.xyz_m[0] / gt.xyz_m[2] + g.cx_left_px;
          const double gv = g.focal_y_px * gt.xyz_m[1] / gt.xyz_m[2] + g.cy_px;
          Face f;
          f.frame = r.frame;
          f.true_depth_m = gt.depth_m;
          f.depth_m = m.depth_m;
          f.sigma_m = m.sigma_m;
          f.error_px = m.disparity_px - g.DisparityFromDepth(gt.depth_m);
          f.sigma_px = m.disparity_sigma_px;
          f.centre_px = d.slope_x * (d.center_px.x - gu) + d.slope_y * (d.center_px.y - gv);
          f.centre_sigma_px = ro.center_sigma_frac * m.box.width * std::hypot(d.slope_x, d.slope_y);
          f.sync_sigma_px = m.sync_sigma_px;
          f.rest_sigma_px =
              std::sqrt(d.noise_sigma_px * d.noise_sigma_px +
                        ro.sigma_floor_px * ro.sigma_floor_px + m.sync_sigma_px * m.sync_sigma_px);
          f.du_frac = (d.center_px.x - gu) / m.box.width;
          f.dv_frac = (d.center_px.y - gv) / m.box.width;
          f.velocity_px_s = m.right_velocity_px_s;
          faces->push_back(f);
          break;
        }
      }
    }
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"stereodist error terms: disparity error split into what its sigma models"};
  std::vector<std::string> sessions;
  std::string sync_mode = "off";
  bool per_face = false;
  bool filter = false;
  app.add_option("sessions", sessions, "Rendered sessions (stereodist-synth faces)")->required();
  app.add_option("--sync", sync_mode, "sync.mode: off, extrapolate or interpolate");
  app.add_flag("--per-face", per_face, "Print every face's terms too");
  app.add_flag("--filter", filter, "Temporal depth filter on (depth and sigma filtered)");
  CLI11_PARSE(app, argc, argv);
  sd::PipelineOptions po;
  po.detect.min_face_px = 0;  // as `stereodist run` and the accuracy tests: from the depth range
  po.detect.max_face_px = 0;
  po.filter.enabled = filter;
  if (auto m = sd::ParseSyncMode(sync_mode)) {
    po.sync.mode = *m;
  } else {
    std::fprintf(stderr, "--sync: %s\n", m.error().message.c_str());
    return 2;
  }
  std::printf(
      "session: found | |dZ|/Z median p95 | within 2 sigma | |e|/sigma median rms | centre: rms "
      "e/sigma, box offset rms u v (box widths) | rest: rms e/sigma | sync share of variance\n");
  for (const std::string& s : sessions) {
    std::vector<Face> faces;
    int expected = 0;
    if (!Evaluate(s, po, &faces, &expected)) return 1;
    std::vector<double> rel, ratio, centre, rest, du, dv, sync_share;
    int within = 0;
    for (const Face& f : faces) {
      rel.push_back(std::abs(f.depth_m - f.true_depth_m) / f.true_depth_m);
      within += std::abs(f.depth_m - f.true_depth_m) <= 2 * f.sigma_m;
      ratio.push_back(std::abs(f.error_px) / f.sigma_px);
      if (f.centre_sigma_px > 0) centre.push_back(f.centre_px / f.centre_sigma_px);
      rest.push_back((f.error_px - f.centre_px) / f.rest_sigma_px);
      du.push_back(f.du_frac);
      dv.push_back(f.dv_frac);
      sync_share.push_back(f.sync_sigma_px * f.sync_sigma_px / (f.sigma_px * f.sigma_px));
      if (per_face) {
        std::printf(
            "  frame %4llu Z %.4f true %.4f | e %+.4f px sigma %.4f (%.2f) | centre %+.4f sigma "
            "%.4f | rest %+.4f sigma %.4f (sync %.4f) | offset %+.4f %+.4f | v %.0f px/s\n",
            static_cast<unsigned long long>(f.frame), f.depth_m, f.true_depth_m, f.error_px,
            f.sigma_px, std::abs(f.error_px) / f.sigma_px, f.centre_px, f.centre_sigma_px,
            f.error_px - f.centre_px, f.rest_sigma_px, f.sync_sigma_px, f.du_frac, f.dv_frac,
            f.velocity_px_s);
      }
    }
    const double n = std::max<double>(faces.size(), 1);
    std::printf(
        "%s: %zu/%d | %.3f %% %.3f %% | %.1f %% | %.2f %.2f | %.2f, %.2f %% %.2f %% | %.2f | "
        "%.2f\n",
        fs::path(s).filename().c_str(), faces.size(), expected, 100 * Quantile(rel, 0.5),
        100 * Quantile(rel, 0.95), 100.0 * within / n, Quantile(ratio, 0.5), Rms(ratio),
        Rms(centre), 100 * Rms(du), 100 * Rms(dv), Rms(rest), sync_share.empty() ? 0.0 : [&] {
          double a = 0;
          for (double x : sync_share) a += x;
          return a / n;
        }());
  }
  return 0;
}
