// Depth map benchmark: scores `stereodist depthmap` on Middlebury 2014 scenes (calib.txt,
// im0.png, im1.png, disp0GT.pfm, mask0nocc.png) beside OpenCV's stereo_match sample SGBM
// with its defaults on the same images, in one run, and the CPU time per pair on one core.
// Prints numbers; asserts nothing (tests/depthmap/middlebury_test.cpp asserts them).
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "bench_util.h"
#include "stereodist/depthmap/depthmap.h"
#include "stereodist/depthmap/middlebury.h"
#include "stereodist/depthmap/score.h"
#include "stereodist/io/pfm.h"

namespace sd = stereodist;
namespace fs = std::filesystem;

namespace {

using sd::bench::ThreadCpuMs;

sd::DisparityScore Mean(const std::vector<sd::DisparityScore>& v) {
  sd::DisparityScore m;
  for (const sd::DisparityScore& s : v) {
    m.pixels += s.pixels;
    m.bad_0_5 += s.bad_0_5 / v.size();
    m.bad_1 += s.bad_1 / v.size();
    m.bad_2 += s.bad_2 / v.size();
    m.bad_4 += s.bad_4 / v.size();
    m.density += s.density / v.size();
    m.mean_abs_error_px += s.mean_abs_error_px / v.size();
    m.median_abs_error_px += s.median_abs_error_px / v.size();
  }
  return m;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Scores stereodist depthmap on Middlebury 2014 scenes beside OpenCV SGBM");
  std::vector<std::string> scenes;
  int repeats = 3;
  bool no_sgbm = false;
  app.add_option("scenes", scenes,
                 "scene folders (calib.txt im0.png im1.png disp0GT.pfm mask0nocc.png); default: "
                 "tests/data/middlebury/*");
  app.add_option("--repeats", repeats, "timed runs per scene (the fastest counts)")
      ->check(CLI::Range(1, 100));
  app.add_flag("--no-sgbm", no_sgbm, "skip the OpenCV sample SGBM rows");
  // Variations of the depthmap defaults, to see what each stage earns.
  std::string wls = "default", mode, refine = "default";
  int block = 0, fill = -1, lr = -1, uniqueness = -1, p1 = -1, p2 = -1;
  app.add_option("--wls", wls, "off, on or auto instead of the default");
  app.add_option("--block-size", block, "SGBM block size instead of the default");
  app.add_option("--sgbm-mode", mode, "sgbm, 3way or hh instead of the default");
  app.add_option("--refine", refine, "sub-pixel refinement: off, gn, or the default");
  app.add_option("--fill", fill, "hole filling: 0 off, 1 on");
  app.add_option("--lr-check", lr, "left-right check: 0 off, 1 on");
  app.add_option("--uniqueness", uniqueness, "SGBM uniqueness ratio, %");
  int color = -1;
  app.add_option("--color", color, "SGBM on colour: 0 grey, 1 colour");
  app.add_option("--p1", p1, "SGBM P1 per channel and block pixel");
  app.add_option("--p2", p2, "SGBM P2 per channel and block pixel");
  CLI11_PARSE(app, argc, argv);
  if (scenes.empty()) {
    const fs::path root = fs::path(STEREODIST_SOURCE_DIR) / "tests/data/middlebury";
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(root, ec)) {
      if (e.is_directory()) scenes.push_back(e.path().string());
    }
    std::sort(scenes.begin(), scenes.end());
  }
  if (scenes.empty()) {
    std::fprintf(stderr, "stereodist-bench-depthmap: no scenes given or found\n");
    return 2;
  }
  // One core: the CPU time per pair is what one core spends.
  cv::setNumThreads(1);
  std::vector<sd::DisparityScore> ours_all, sgbm_all;
  std::vector<double> cpu_all;
  std::printf("%s\n", sd::ScoreTableHeader().c_str());
  for (const std::string& dir : scenes) {
    const fs::path d(dir);
    sd::Result<sd::MiddleburyCalib> mc = sd::LoadMiddleburyCalib(d / "calib.txt");
    if (!mc) {
      std::fprintf(stderr, "stereodist-bench-depthmap: %s\n", mc.error().message.c_str());
      return 2;
    }
    const cv::Mat left = cv::imread((d / "im0.png").string(), cv::IMREAD_COLOR);
    const cv::Mat right = cv::imread((d / "im1.png").string(), cv::IMREAD_COLOR);
    sd::Result<cv::Mat> gt = sd::ReadPfm(d / "disp0GT.pfm");
    const cv::Mat mask = cv::imread((d / "mask0nocc.png").string(), cv::IMREAD_GRAYSCALE);
    if (left.empty() || right.empty() || !gt || mask.empty()) {
      std::fprintf(stderr, "stereodist-bench-depthmap: %s: missing or unreadable scene files\n",
                   dir.c_str());
      return 2;
    }
    sd::DepthMapOptions o = sd::MiddleburyDepthMapOptions(*mc);
    if (wls != "default") {
      sd::Result<sd::WlsMode> w = sd::ParseWlsMode(wls);
      if (!w) {
        std::fprintf(stderr, "stereodist-bench-depthmap: %s\n", w.error().message.c_str());
        return 2;
      }
      o.wls = *w;
    }
    if (block > 0) o.block_size_px = block;
    if (!mode.empty()) o.mode = mode;
    if (refine == "off") o.subpixel = sd::SubpixelMethod::kOff;
    if (refine == "gn") o.subpixel = sd::SubpixelMethod::kGaussNewton;
    if (fill >= 0) o.fill_holes = fill != 0;
    if (lr >= 0) o.lr_check = lr != 0;
    if (uniqueness >= 0) o.uniqueness_ratio_pct = uniqueness;
    if (p1 >= 0) o.p1_per_px = p1;
    if (color >= 0) o.match_color = color != 0;
    if (p2 >= 0) o.p2_per_px = p2;
    std::string error;
    if (!o.IsValid(&error)) {
      std::fprintf(stderr, "stereodist-bench-depthmap: %s\n", error.c_str());
      return 2;
    }
    double best_cpu = 1e30;
    sd::Result<sd::DepthMap> map = sd::MakeError(sd::ErrorCode::kInternal, "not run");
    for (int i = 0; i < repeats; ++i) {
      const double t0 = ThreadCpuMs();
      map = sd::ComputeDepthMap(mc->calib, left, right, o);
      best_cpu = std::min(best_cpu, ThreadCpuMs() - t0);
      if (!map) break;
    }
    if (!map) {
      std::fprintf(stderr, "stereodist-bench-depthmap: %s: %s\n", dir.c_str(),
                   map.error().message.c_str());
      return 1;
    }
    const std::string name = d.filename().string();
    const sd::DisparityScore ours = sd::ScoreDisparity(map->disparity_px, *gt, mask);
    ours_all.push_back(ours);
    cpu_all.push_back(best_cpu);
    std::printf("%s\n", sd::ScoreTableRow(name + " stereodist", ours).c_str());
    if (!no_sgbm) {
      const sd::DisparityScore sgbm =
          sd::ScoreDisparity(sd::SampleSgbmDisparity(left, right), *gt, mask);
      sgbm_all.push_back(sgbm);
      std::printf("%s\n", sd::ScoreTableRow(name + " OpenCV sample SGBM", sgbm).c_str());
    }
    std::fprintf(
        stderr,
        "%s: %dx%d, %.0f ms CPU on one core (rectify %.0f, match %.0f, filter %.0f ms wall)\n",
        name.c_str(), left.cols, left.rows, best_cpu, map->rectify_ms, map->match_ms,
        map->filter_ms);
  }
  std::printf("%s\n", sd::ScoreTableRow("mean stereodist", Mean(ours_all)).c_str());
  if (!no_sgbm)
    std::printf("%s\n", sd::ScoreTableRow("mean OpenCV sample SGBM", Mean(sgbm_all)).c_str());
  double cpu_max = *std::max_element(cpu_all.begin(), cpu_all.end());
  std::printf("CPU per pair on one core: max %.0f ms over %zu scenes\n", cpu_max, cpu_all.size());
  return 0;
}
